//! The QP Hessian: exact Hessian of the Lagrangian per stage, the augmentation by the penalty of
//! the linearized dynamics and predicted-active rows (checked positive definite by a banded
//! Cholesky factorization), or, where no penalty makes it positive definite, the blockwise
//! projection onto the PSD cone, in warm runs after [`INERTIA_CORRECTION_AFTER`] such failures
//! the inertia correction `+ delta I` instead.

use super::qp::scatter;
use super::{HessianMode, SqpSolver, AUGMENTATION_ATTEMPTS};
use nalgebra::{Matrix5, SymmetricEigen};

/// Relative floor for the eigenvalues of the projected exact Hessian blocks.
pub(crate) const HESSIAN_EIG_FLOOR: f64 = 1e-8;

/// Augmentation failures (no penalty weight `mu` makes the penalized exact Hessian positive
/// definite: the reduced Hessian has negative curvature) that a warm run meets with the
/// blockwise projection; from the next one on it shifts the exact Hessian by `delta I` instead
/// (inertia correction, `delta` from 1e-6 of the Hessian scale, x10 while not above the scale;
/// if none makes it positive definite, the projection) and takes that iteration's step with the
/// merit line search.
///
/// The projection drops the coupling of the blocks through the large dynamics multipliers; where
/// the curvature stays negative for many iterations its steps crawl: a robot on a wall of the
/// edges study's hexagon `p3` (target `t1`, N = 3, measured offsets of 1e-5) stood still for 79
/// of 80 steps, every warm SQP at its cap of 10 iterations with the KKT residual at 5e-3 and the
/// cost falling by 2.5e-4 per iteration (`tests/disturbed_edges.rs::
/// a_robot_on_a_wall_under_offsets_of_1e_5_does_not_stand_still`). Where the curvature is
/// negative for an iteration or two the projection is the better step. Measured: correcting
/// from the first failure on (from 1e-4 of the scale) raised the warm steps applying the
/// fallback under sigma = 1e-2 noise along the Section VI loops from 9 / 0 / 7 to 23 / 6 / 15
/// of 885 at N = 1 / 5 / 10, and the edges study's disturbed loops ending above 1e-2 / 0.1 / 1 m
/// from 54 / 29 / 10 to 87 / 34 / 15; after 3 failures: 9 / 0 / 8, the same SQP iterations per
/// step at N = 1 … 20, and 53 / 24 / 10 from 1e-4 (one of the acute-vertex loops that
/// `tests/test_campaign.py` replays then ended 0.92 from x*), 47 / 21 / 10 from 1e-6. With full
/// steps instead of the line search 3 of 60 seeded loops of the hexagon wall above ended more
/// than 0.05 from x* (255 fallback steps; 0 and 4 with it). The cold multistart keeps the
/// projection (its global-optimum rate is measured with it).
pub const INERTIA_CORRECTION_AFTER: usize = 3;

/// First shift of the inertia correction, relative to the largest entry of the stage Hessians
/// (at least 1); see [`INERTIA_CORRECTION_AFTER`].
pub(crate) const INERTIA_SHIFT_START: f64 = 1e-6;

/// Most shifts of the inertia correction (x10 each, from [`INERTIA_SHIFT_START`] up to the
/// scale).
pub(crate) const INERTIA_SHIFTS: usize = 7;

/// Half-bandwidth of the QP Hessian in the interleaved variable order (stage block plus the
/// coupling of `(x_k, u_k)` with `x_{k+1}` through the dynamics penalty).
pub(super) const HESSIAN_BANDWIDTH: usize = 7;

/// Project a symmetric 5x5 block onto the PSD cone with a relative eigenvalue floor.
pub(super) fn project_psd(h: &Matrix5<f64>) -> Matrix5<f64> {
    let sym = (h + h.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let scale = eig.eigenvalues.amax().max(1.0);
    let floor = HESSIAN_EIG_FLOOR * scale;
    if eig.eigenvalues.iter().all(|&l| l >= floor) {
        return sym;
    }
    let mut vals = eig.eigenvalues;
    for l in vals.iter_mut() {
        *l = l.max(floor);
    }
    eig.eigenvectors * Matrix5::from_diagonal(&vals) * eig.eigenvectors.transpose()
}

impl SqpSolver {
    /// Exact Hessian of the Lagrangian of stage `k` (cost plus multiplier-weighted curvature of
    /// the dynamics and of g).
    pub(super) fn lagrangian_block(&self, k: usize, use_multipliers: bool) -> Matrix5<f64> {
        let se = &self.stages[k];
        let mut h = se.cost.hessian;
        if use_multipliers {
            for j in 0..2 {
                h += se.f_hess[j] * self.z[self.lay.dyn_row(k) + j];
            }
            let (_, _, g_row, _, _) = self.lay.stage_rows(k);
            for (i, nrm) in self.ocp.workspace().normals().iter().enumerate() {
                let zi = self.z[g_row + i];
                if zi != 0.0 {
                    h += (se.g_hess[0] * nrm[0] + se.g_hess[1] * nrm[1]) * zi;
                }
            }
        }
        h
    }

    /// Assemble blockdiag(H_k) + mu * (penalty of the equality rows) into the band storage.
    pub(super) fn assemble_band(&mut self, blocks: impl Fn(&Self, usize) -> Matrix5<f64>, mu: f64) {
        pub(super) const W: usize = HESSIAN_BANDWIDTH + 1;
        self.band.iter_mut().for_each(|v| *v = 0.0);
        let m = self.lay.m;
        for k in 0..m {
            let h = blocks(self, k);
            for i in 0..5 {
                for j in 0..=i {
                    let (r, c) = (self.lay.x(k) + i, self.lay.x(k) + j);
                    self.band[r * W + (r - c)] += h[(i, j)];
                }
            }
        }
        if mu > 0.0 {
            // x_0 and x_M rows: identity
            for i in 0..3 {
                self.band[i * W] += mu;
                let r = self.lay.x(m) + i;
                self.band[r * W] += mu;
            }
            // dynamics rows: v = (df_r/dz_k, -e_r on x_{k+1})
            for k in 0..m {
                let jac = self.stages[k].f_jac;
                for r in 0..3 {
                    let mut idx = [0usize; 6];
                    let mut val = [0.0f64; 6];
                    for j in 0..5 {
                        idx[j] = self.lay.x(k) + j;
                        val[j] = jac[(r, j)];
                    }
                    idx[5] = self.lay.x(k + 1) + r;
                    val[5] = -1.0;
                    for a in 0..6 {
                        for b in 0..6 {
                            if idx[b] <= idx[a] {
                                self.band[idx[a] * W + (idx[a] - idx[b])] += mu * val[a] * val[b];
                            }
                        }
                    }
                }
            }
            // inequality rows predicted active (if they are penalized)
            let pat = &self.qp.a_pat;
            for &row in &self.aug_rows {
                if !self.aug_row_penalized(row) {
                    continue;
                }
                let (s0, s1) = self.ineq_slots[row];
                for a in s0..s1 {
                    for b in s0..s1 {
                        let (ca, cb) = (pat.cols[a], pat.cols[b]);
                        if cb <= ca {
                            self.band[ca * W + (ca - cb)] +=
                                mu * self.qp.a_slots[a] * self.qp.a_slots[b];
                        }
                    }
                }
            }
        }
    }

    /// Banded Cholesky of `band` into `chol`; false if a pivot is not safely positive.
    pub(super) fn band_is_positive_definite(&mut self) -> bool {
        pub(super) const W: usize = HESSIAN_BANDWIDTH + 1;
        let n = self.lay.n;
        let scale = (0..n).fold(1.0_f64, |s, i| s.max(self.band[i * W].abs()));
        let tiny = HESSIAN_EIG_FLOOR * scale;
        for i in 0..n {
            let j0 = i.saturating_sub(HESSIAN_BANDWIDTH);
            for j in j0..=i {
                let mut sum = self.band[i * W + (i - j)];
                for t in j0.max(j.saturating_sub(HESSIAN_BANDWIDTH))..j {
                    sum -= self.chol[i * W + (i - t)] * self.chol[j * W + (j - t)];
                }
                if i == j {
                    if sum.is_nan() || sum <= tiny {
                        return false;
                    }
                    self.chol[i * W] = sum.sqrt();
                } else {
                    self.chol[i * W + (i - j)] = sum / self.chol[j * W];
                }
            }
        }
        true
    }

    /// Assemble the exact Lagrangian blocks plus `shift I` (none if 0) with the penalty weight
    /// `mu` = `scale`, raised x100 between tries, at most [`AUGMENTATION_ATTEMPTS`] tries, until
    /// the band is positive definite; that weight, or `None`. The penalty covers the dynamics
    /// rows and the rows of g ∈ C, X and E predicted active (`aug_rows` outside the screened
    /// QP); at each weight it is tried first without, then with the rows of U and D predicted
    /// active (`aug_ineq` says which was taken). The dynamics rows' penalty vanishes on the
    /// QP's feasible set, a predicted-active row's only where that row is active at the QP's
    /// solution, so where one leaves, its penalty bends the step away from the Newton step:
    /// along a saturated stretch of U rows come and go (noise-free Section VI loops, where only
    /// U rows are ever active: 1.52 / 1.55 / 1.67 SQP iterations per warm step at N = 5 / 10 /
    /// 20 with every row always penalized, 1.46 / 1.50 / 1.60 this way). The rows of g, X and E
    /// keep theirs: at a target on a vertex of C the rows of g and X active at x* and the
    /// terminal equality are linearly dependent, and without their penalty the QPs of a robot
    /// parked there under offsets of `accept_tolerance` failed until the certified candidate
    /// turned the robot away (`tests/test_campaign.py`).
    fn augment(&mut self, use_multipliers: bool, scale: f64, shift: f64) -> Option<f64> {
        // with no row of U or D predicted active the second try would repeat the first
        let input_rows = self.aug_rows.iter().any(|&r| self.screened.kept[r]);
        let mut trial = scale;
        for _ in 0..AUGMENTATION_ATTEMPTS {
            for ineq in [false, true] {
                if ineq && !input_rows {
                    break;
                }
                self.aug_ineq = ineq;
                self.assemble_band(
                    |s, k| {
                        let mut h = s.lagrangian_block(k, use_multipliers);
                        if shift > 0.0 {
                            for i in 0..5 {
                                h[(i, i)] += shift;
                            }
                        }
                        h
                    },
                    trial,
                );
                if self.band_is_positive_definite() {
                    return Some(trial);
                }
            }
            trial *= 100.0;
        }
        None
    }

    /// The inertia correction: [`SqpSolver::augment`] with the shifts `delta` = 1e-6, 1e-5, ...
    /// times `scale` while not above it; the first weight that works, or `None` (also for a
    /// non-finite `scale`).
    fn correct_inertia(&mut self, use_multipliers: bool, scale: f64) -> Option<f64> {
        if !scale.is_finite() {
            return None;
        }
        let mut delta = INERTIA_SHIFT_START * scale;
        for _ in 0..INERTIA_SHIFTS {
            if delta > scale {
                break;
            }
            if let Some(weight) = self.augment(use_multipliers, scale, delta) {
                return Some(weight);
            }
            delta *= 10.0;
        }
        None
    }

    /// Fill P, q, A, b of the normal QP at the current evaluation.
    pub(super) fn fill_qp(&mut self, use_multipliers: bool) {
        pub(super) const W: usize = HESSIAN_BANDWIDTH + 1;
        self.fill_a_slots();
        let mut mu = 0.0;
        self.inertia_corrected = false;
        match self.settings.hessian {
            HessianMode::GaussNewton => {
                self.assemble_band(|s, k| s.stages[k].cost.gauss_newton, 0.0);
            }
            HessianMode::ExactProjected => {
                self.assemble_band(
                    |s, k| project_psd(&s.lagrangian_block(k, use_multipliers)),
                    0.0,
                );
            }
            HessianMode::ExactAugmented => {
                self.aug_rows.clear();
                if use_multipliers {
                    let threshold = self.active_threshold();
                    for row in self.lay.n_eq..self.lay.rows() {
                        if self.z[row] > threshold {
                            self.aug_rows.push(row);
                        }
                    }
                }
                let mut scale: f64 = 1.0;
                for k in 0..self.lay.m {
                    scale = scale.max(self.lagrangian_block(k, use_multipliers).amax());
                }
                let mut augmented = self.augment(use_multipliers, scale, 0.0);
                if augmented.is_none() {
                    self.augmentation_failures += 1;
                    if self.inertia_correction
                        && self.augmentation_failures > INERTIA_CORRECTION_AFTER
                    {
                        augmented = self.correct_inertia(use_multipliers, scale);
                        self.inertia_corrected = augmented.is_some();
                    }
                }
                match augmented {
                    Some(weight) => mu = weight,
                    None => self.assemble_band(
                        |s, k| project_psd(&s.lagrangian_block(k, use_multipliers)),
                        0.0,
                    ),
                }
            }
        }
        for s in 0..self.qp.p_slots.len() {
            let (r, c) = (self.qp.p_pat.rows[s], self.qp.p_pat.cols[s]);
            self.qp.p_slots[s] = self.band[c * W + (c - r)];
        }
        let lay = &self.lay;
        for i in 0..lay.n {
            self.qp.q[i] = self.grad[i];
        }
        if mu > 0.0 {
            // linear term of mu/2 ||C d + c||^2: mu C^T c
            for i in 0..3 {
                self.qp.q[i] += mu * self.cons[i];
                self.qp.q[lay.x(lay.m) + i] += mu * self.cons[lay.terminal_row() + i];
            }
            for k in 0..lay.m {
                let jac = self.stages[k].f_jac;
                for r in 0..3 {
                    let c = self.cons[lay.dyn_row(k) + r];
                    for j in 0..5 {
                        self.qp.q[lay.x(k) + j] += mu * jac[(r, j)] * c;
                    }
                    self.qp.q[lay.x(k + 1) + r] -= mu * c;
                }
            }
            for &row in &self.aug_rows {
                if !self.aug_row_penalized(row) {
                    continue;
                }
                let (s0, s1) = self.ineq_slots[row];
                let h = self.cons[row];
                for a in s0..s1 {
                    self.qp.q[self.qp.a_pat.cols[a]] += mu * self.qp.a_slots[a] * h;
                }
            }
        }
        self.mu = mu;
        for i in 0..lay.rows() {
            self.qp.b[i] = -self.cons[i];
        }
        scatter(&self.qp.p_pat, &self.qp.p_slots, &mut self.qp.p_nz);
        scatter(&self.qp.a_pat, &self.qp.a_slots, &mut self.qp.a_nz);
    }
}
