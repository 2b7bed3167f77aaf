//! The l1 merit function, constraint violation and the scaled KKT residual.

use super::SqpSolver;

impl SqpSolver {
    /// Largest violation of the constraints at the current evaluation; infinite if a value is
    /// NaN (`f64::max` would drop it, and a NaN row must not count as satisfied).
    pub(super) fn violation(&self) -> f64 {
        let mut v: f64 = 0.0;
        for (i, c) in self.cons.iter().enumerate() {
            if c.is_nan() {
                return f64::INFINITY;
            }
            let e = if i < self.lay.n_eq {
                c.abs()
            } else {
                c.max(0.0)
            };
            v = v.max(e);
        }
        v
    }

    /// The l1 norm of the constraint violation `cons`; infinite if a value is NaN (as in
    /// [`SqpSolver::violation`]). The evaluation without derivatives sets g of (12) to
    /// infinity outside its domain, which makes its rows NaN wherever a normal of C has a zero
    /// or a negative component (`0 inf`, `inf - inf`): before this rule such a row read as
    /// satisfied (`max(NaN, 0) = 0`), so the merit of a trial point outside the domain could be
    /// finite.
    pub(super) fn l1_infeasibility(&self, cons: &[f64]) -> f64 {
        let mut s = 0.0;
        for (i, c) in cons.iter().enumerate() {
            if c.is_nan() {
                return f64::INFINITY;
            }
            s += if i < self.lay.n_eq {
                c.abs()
            } else {
                c.max(0.0)
            };
        }
        s
    }

    /// Scaled KKT residual with the current multipliers: stationarity of the Lagrangian and
    /// complementarity of the inequalities; infinite if the gradient, a constraint value or a
    /// multiplier is NaN (the maxima below would drop it).
    pub(super) fn kkt_residual(&mut self) -> f64 {
        if self
            .grad
            .iter()
            .chain(&self.cons)
            .chain(&self.z)
            .any(|v| v.is_nan())
        {
            return f64::INFINITY;
        }
        // r = ∇J + A^T z, using A from the stage derivatives (refresh the slots)
        self.fill_a_slots();
        self.w_trial.copy_from_slice(&self.grad);
        // accumulate A^T z into the scratch buffer w_trial
        let pat = &self.qp.a_pat;
        for s in 0..pat.rows.len() {
            let (row, col) = (pat.rows[s], pat.cols[s]);
            if col < self.lay.n && row < self.lay.rows() {
                self.w_trial[col] += self.qp.a_slots[s] * self.z[row];
            }
        }
        let gscale = self.grad.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        let stat = self.w_trial.iter().fold(0.0_f64, |m, v| m.max(v.abs())) / gscale;
        let zscale = self.z.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        let mut comp: f64 = 0.0;
        for i in self.lay.n_eq..self.lay.rows() {
            comp = comp.max((self.z[i] * self.cons[i]).abs());
            // dual feasibility: z >= 0 for inequalities
            comp = comp.max((-self.z[i]).max(0.0));
        }
        stat.max(comp / zscale)
    }

    /// `(∇J^T d, m(0), m(d))` with `m` the l1 infeasibility of the linearized constraints; the
    /// merit's directional derivative is `∇J^T d + rho (m(d) - m(0))`.
    pub(super) fn linearized_decrease(&mut self) -> (f64, f64, f64) {
        let lay = &self.lay;
        self.ad.iter_mut().for_each(|v| *v = 0.0);
        let pat = &self.qp.a_pat;
        for s in 0..pat.rows.len() {
            let (row, col) = (pat.rows[s], pat.cols[s]);
            if col < lay.n && row < lay.rows() {
                self.ad[row] += self.qp.a_slots[s] * self.d[col];
            }
        }
        let mut m0 = 0.0;
        let mut m1 = 0.0;
        for i in 0..lay.rows() {
            let c = self.cons[i];
            let c1 = c + self.ad[i];
            if i < lay.n_eq {
                m0 += c.abs();
                m1 += c1.abs();
            } else {
                m0 += c.max(0.0);
                m1 += c1.max(0.0);
            }
        }
        let gd: f64 = self.grad.iter().zip(&self.d).map(|(g, d)| g * d).sum();
        (gd, m0, m1)
    }

    /// Merit function at `w_trial` (evaluates values only; restores nothing).
    pub(super) fn merit_at_trial(&mut self) -> f64 {
        std::mem::swap(&mut self.w, &mut self.w_trial);
        // the evaluation overwrites cons; keep the current ones in `ad` temporarily
        let saved_cons = std::mem::take(&mut self.cons);
        self.cons = std::mem::take(&mut self.ad);
        let cost = self.evaluate(false, false);
        let phi = cost + self.rho * self.l1_infeasibility(&self.cons);
        self.ad = std::mem::replace(&mut self.cons, saved_cons);
        std::mem::swap(&mut self.w, &mut self.w_trial);
        phi
    }
}
