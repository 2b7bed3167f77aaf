//! The stage cost (8), integrated exactly, and the adapted stage cost
//! `l_phi = l + beta dt ||u||_R^2` of the four terminal steps (Section IV).
//!
//! The integral `∫_0^dt ||xi(t, x, u) - x*||_Q^2 dt` is computed by [`QUADRATURE_NODES`]-point
//! Gauss–Legendre quadrature. The integrand is a trigonometric polynomial in `t` of frequency at
//! most `2|u2|`; for `|dt u2| < pi` (every input of D) ten nodes reproduce it to rounding
//! (worst relative error seen ~1e-15 against 30-digit adaptive quadrature, see the tests).

use crate::error::{check_all_finite, check_positive, Error, Result};
use crate::model::{xi_derivatives, Input, State};
use nalgebra::{Matrix2, Matrix3, Matrix5, Vector5};

/// Number of Gauss–Legendre nodes of the stage-cost quadrature.
pub(crate) const QUADRATURE_NODES: usize = 10;

/// Gauss–Legendre nodes and weights on `[-1, 1]` (Newton's method on the Legendre polynomial).
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // P_n(x) and P_n'(x) by the three-term recurrence
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        nodes[i] = x;
        weights[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (nodes, weights)
}

/// Which stage cost: `l` of (8) (steps `k < N`) or `l_phi` (terminal steps `N <= k <= N+3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// `l(x, u)` of (8).
    Regular,
    /// `l_phi(x, u) = l(x, u) + beta dt ||u||_R^2`.
    Terminal,
}

/// Value and derivatives of a stage cost with respect to `z = (x1, x2, x3, u1, u2)`.
#[derive(Debug, Clone, Copy)]
pub struct CostEval {
    /// The cost.
    pub value: f64,
    /// Gradient.
    pub grad: Vector5<f64>,
    /// Gauss–Newton Hessian `sum_i 2 w_i J_i^T Q J_i + 2 c dt R` (positive semidefinite).
    pub gauss_newton: Matrix5<f64>,
    /// Exact Hessian (Gauss–Newton plus the curvature of xi); zero unless requested.
    pub hessian: Matrix5<f64>,
}

/// The stage costs `l` of (8) and `l_phi` for a target `x*`, weights `Q`, `R`, sampling period
/// `dt` and terminal weight `beta`.
#[derive(Debug, Clone, PartialEq)]
pub struct StageCost {
    q: Matrix3<f64>,
    r: Matrix2<f64>,
    dt: f64,
    beta: f64,
    target: State,
    t_nodes: [f64; QUADRATURE_NODES],
    w_nodes: [f64; QUADRATURE_NODES],
    /// Whether every computed stage value is `>= 0` (see [`StageCost::values_nonnegative`]).
    nonnegative: bool,
}

/// Smallest ratio of the extreme eigenvalues of `Q` and of `R` for which a computed quadratic
/// form is never negative: the rounding error of `e' Q e` (nine products of a 3x3 form) is at
/// most about `9 u e'|Q|e <= 3e-15 lambda_max |e|^2` (`u = 1.1e-16`), below `lambda_min |e|^2`.
const NONNEGATIVE_CONDITION: f64 = 1e-12;

/// Check that a square matrix is symmetric (to `1e-12` relative) and positive definite;
/// returns its smallest and largest eigenvalue.
pub(crate) fn check_spd<const D: usize>(
    name: &'static str,
    m: &nalgebra::SMatrix<f64, D, D>,
) -> Result<(f64, f64)> {
    check_all_finite(name, m.as_slice())?;
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(Error::InvalidArgument {
            name,
            reason: "must be symmetric".into(),
        });
    }
    let eig = nalgebra::DMatrix::from_column_slice(D, D, m.as_slice()).symmetric_eigenvalues();
    let (min_eig, max_eig) = (eig.min(), eig.max());
    if min_eig <= 0.0 || !min_eig.is_finite() {
        return Err(Error::InvalidArgument {
            name,
            reason: format!("must be positive definite (smallest eigenvalue {min_eig:.3e})"),
        });
    }
    Ok((min_eig, max_eig))
}

impl StageCost {
    /// Create the stage cost.
    ///
    /// # Errors
    /// `Q` or `R` not symmetric positive definite, `dt <= 0`, `beta <= 0`, non-finite data.
    pub fn new(
        q: Matrix3<f64>,
        r: Matrix2<f64>,
        dt: f64,
        beta: f64,
        target: State,
    ) -> Result<Self> {
        let q_eig = check_spd("Q", &q)?;
        let r_eig = check_spd("R", &r)?;
        check_positive("dt", dt)?;
        check_positive("beta", beta)?;
        check_all_finite("target", target.as_slice())?;
        let (x, w) = gauss_legendre(QUADRATURE_NODES);
        let mut t_nodes = [0.0; QUADRATURE_NODES];
        let mut w_nodes = [0.0; QUADRATURE_NODES];
        for i in 0..QUADRATURE_NODES {
            t_nodes[i] = 0.5 * dt * (x[i] + 1.0);
            w_nodes[i] = 0.5 * dt * w[i];
        }
        let well_conditioned = |(min, max): (f64, f64)| min >= NONNEGATIVE_CONDITION * max;
        let nonnegative =
            well_conditioned(q_eig) && well_conditioned(r_eig) && w_nodes.iter().all(|w| *w > 0.0);
        Ok(Self {
            q,
            r,
            dt,
            beta,
            target,
            t_nodes,
            w_nodes,
            nonnegative,
        })
    }

    /// Whether every stage value [`StageCost::value`] computes is `>= 0` in floating point, not
    /// only in exact arithmetic: true when the extreme eigenvalues of `Q` and of `R` are within
    /// a factor `1e12` (the quadrature weights are positive, so a stage value is a sum of
    /// non-negative products). Then a partial sum of stage costs is a lower bound of the whole
    /// sum as computed (floating-point addition of a non-negative term never decreases it),
    /// which lets a rollout stop once it is costlier than a bound (`Ocp::rollout_eval_below`).
    pub(crate) fn values_nonnegative(&self) -> bool {
        self.nonnegative
    }

    /// `Q`.
    pub fn q(&self) -> &Matrix3<f64> {
        &self.q
    }
    /// `R`.
    pub fn r(&self) -> &Matrix2<f64> {
        &self.r
    }
    /// `dt`.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// `beta`.
    pub fn beta(&self) -> f64 {
        self.beta
    }
    /// The target `x*`.
    pub fn target(&self) -> &State {
        &self.target
    }

    fn input_weight(&self, kind: StageKind) -> f64 {
        match kind {
            StageKind::Regular => self.dt,
            StageKind::Terminal => (1.0 + self.beta) * self.dt,
        }
    }

    /// (8): `l(x, u)`, or `l_phi(x, u)` for [`StageKind::Terminal`].
    pub fn value(&self, x: &State, u: &Input, kind: StageKind) -> f64 {
        let mut v = 0.0;
        if *u == Input::zeros() {
            // at rest xi(t, x, 0) = x at every node (bit for bit: every increment is a product
            // with a zero input), so the same sum without the nodes' model evaluations
            let e = x - self.target;
            let c = (e.transpose() * self.q * e)[0];
            for i in 0..QUADRATURE_NODES {
                v += self.w_nodes[i] * c;
            }
            return v;
        }
        for i in 0..QUADRATURE_NODES {
            let e = crate::model::xi(self.t_nodes[i], x, u) - self.target;
            v += self.w_nodes[i] * (e.transpose() * self.q * e)[0];
        }
        v + self.input_weight(kind) * (u.transpose() * self.r * u)[0]
    }

    /// `l(x, u)` of (8).
    pub fn l(&self, x: &State, u: &Input) -> f64 {
        self.value(x, u, StageKind::Regular)
    }

    /// `l_phi(x, u) = l(x, u) + beta dt ||u||_R^2`.
    pub fn l_phi(&self, x: &State, u: &Input) -> f64 {
        self.value(x, u, StageKind::Terminal)
    }

    /// Value, gradient, Gauss–Newton Hessian and (if `exact_hessian`) exact Hessian.
    pub fn eval(&self, x: &State, u: &Input, kind: StageKind, exact_hessian: bool) -> CostEval {
        let mut value = 0.0;
        let mut grad = Vector5::zeros();
        let mut gn = Matrix5::zeros();
        let mut hess = Matrix5::zeros();
        for i in 0..QUADRATURE_NODES {
            let d = xi_derivatives(self.t_nodes[i], x, u, exact_hessian);
            let w = self.w_nodes[i];
            let e = d.value - self.target;
            let qe = self.q * e;
            value += w * e.dot(&qe);
            grad += d.jac.transpose() * (2.0 * w * qe);
            let qj = self.q * d.jac;
            gn += d.jac.transpose() * qj * (2.0 * w);
            if exact_hessian {
                hess += d.hess[0] * (2.0 * w * qe[0]) + d.hess[1] * (2.0 * w * qe[1]);
            }
        }
        let c = self.input_weight(kind);
        let ru = self.r * u;
        value += c * u.dot(&ru);
        for a in 0..2 {
            grad[3 + a] += 2.0 * c * ru[a];
            for b in 0..2 {
                gn[(3 + a, 3 + b)] += 2.0 * c * self.r[(a, b)];
            }
        }
        if exact_hessian {
            hess += gn;
        }
        CostEval {
            value,
            grad,
            gauss_newton: gn,
            hessian: hess,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in [1usize, 2, 5, 10, 16] {
            let (x, w) = gauss_legendre(n);
            for deg in 0..(2 * n) {
                let q: f64 = x
                    .iter()
                    .zip(&w)
                    .map(|(xi, wi)| wi * xi.powi(deg as i32))
                    .sum();
                let exact = if deg % 2 == 1 {
                    0.0
                } else {
                    2.0 / (deg as f64 + 1.0)
                };
                assert!((q - exact).abs() < 1e-14, "n={n} deg={deg}: {q} vs {exact}");
            }
        }
    }
}
