//! Positions of the decision variables and constraint rows of OCP (18) in the multiple-shooting
//! vector `w = (x_0, u_0, ..., x_{M-1}, u_{M-1}, x_M)`: all indexing goes through [`Layout`].

use crate::model::{Input, State};
use crate::ocp::Ocp;

/// Positions of the decision variables and constraint rows.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub(super) m: usize,
    pub(super) horizon: usize,
    pub(super) nc: usize, // half-spaces of C
    pub(super) n: usize,
    pub(super) n_eq: usize,
    pub(super) n_in: usize,
    pub(super) in_off: Vec<usize>, // first inequality row of stage k (absolute row index)
}

impl Layout {
    pub(super) fn new(ocp: &Ocp) -> Self {
        let m = ocp.steps();
        let horizon = ocp.horizon();
        let nc = ocp.workspace().len();
        let n = 5 * m + 3;
        let n_eq = 3 + 3 * m + 3;
        let mut in_off = Vec::with_capacity(m + 1);
        let mut row = n_eq;
        for k in 0..m {
            in_off.push(row);
            row += if k < horizon { 4 } else { 0 } + 2 + nc;
            if k >= 1 {
                row += nc + 2;
            }
        }
        in_off.push(row);
        Self {
            m,
            horizon,
            nc,
            n,
            n_eq,
            n_in: row - n_eq,
            in_off,
        }
    }
    /// First variable of `x_k` (`k = 0 ..= M`).
    #[inline]
    pub(super) fn x(&self, k: usize) -> usize {
        5 * k
    }
    /// First variable of `u_k` (`k < M`).
    #[inline]
    pub(super) fn u(&self, k: usize) -> usize {
        5 * k + 3
    }
    /// First of the three dynamics rows `f(x_k, u_k) - x_{k+1} = 0` of step `k` (the start
    /// rows `x_0 = x0` are rows 0..3).
    #[inline]
    pub(super) fn dyn_row(&self, k: usize) -> usize {
        3 + 3 * k
    }
    /// First of the three rows of the terminal equality `x_M = x*`.
    #[inline]
    pub(super) fn terminal_row(&self) -> usize {
        self.dyn_row(self.m)
    }
    pub(super) fn rows(&self) -> usize {
        self.n_eq + self.n_in
    }
    /// `x_k` of the decision vector `w`.
    #[inline]
    pub(super) fn state(&self, w: &[f64], k: usize) -> State {
        let i = self.x(k);
        State::new(w[i], w[i + 1], w[i + 2])
    }
    /// `u_k` of the decision vector `w`.
    #[inline]
    pub(super) fn input(&self, w: &[f64], k: usize) -> Input {
        let i = self.u(k);
        Input::new(w[i], w[i + 1])
    }
    /// The first inequality row of each constraint of stage `k`: `(U (k < N only), D, g ∈ C,
    /// x_k ∈ X, x_k ∈ E)`; the X and E rows exist for `k >= 1` only (x_0 is fixed).
    pub(super) fn stage_rows(&self, k: usize) -> (Option<usize>, usize, usize, usize, usize) {
        let mut r = self.in_off[k];
        let u_row = if k < self.horizon {
            let s = Some(r);
            r += 4;
            s
        } else {
            None
        };
        let d_row = r;
        r += 2;
        let g_row = r;
        r += self.nc;
        let x_row = r;
        r += self.nc;
        (u_row, d_row, g_row, x_row, r)
    }
}
