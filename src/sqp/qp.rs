//! The QP subproblem: its sparsity pattern (built once), the normal and elastic Clarabel
//! solvers, and their refilling with `update_P/q/A/b`.

use super::layout::Layout;
use super::{SqpSettings, SqpSolver};
use crate::ocp::Ocp;
use crate::sets::{HeadingSet, TurnRateSet};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// A sparse pattern built entry by entry; `perm[s]` is the CSC position of entry `s`.
#[derive(Debug, Clone, Default)]
pub(super) struct Pattern {
    pub(super) rows: Vec<usize>,
    pub(super) cols: Vec<usize>,
    pub(super) perm: Vec<usize>,
}

impl Pattern {
    pub(super) fn push(&mut self, row: usize, col: usize) -> usize {
        self.rows.push(row);
        self.cols.push(col);
        self.rows.len() - 1
    }
    /// Build the CSC matrix (values from `vals` in push order) and `perm`.
    pub(super) fn csc(&mut self, m: usize, n: usize, vals: &[f64]) -> CscMatrix<f64> {
        let nnz = self.rows.len();
        let mut order: Vec<usize> = (0..nnz).collect();
        order.sort_by_key(|&s| (self.cols[s], self.rows[s]));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(nnz);
        let mut nzval = Vec::with_capacity(nnz);
        self.perm = vec![0; nnz];
        for (pos, &s) in order.iter().enumerate() {
            colptr[self.cols[s] + 1] += 1;
            rowval.push(self.rows[s]);
            nzval.push(vals[s]);
            self.perm[s] = pos;
        }
        for j in 0..n {
            colptr[j + 1] += colptr[j];
        }
        CscMatrix::new(m, n, colptr, rowval, nzval)
    }
}

/// Slot indices of the variable entries of stage k in the constraint matrix.
#[derive(Debug, Clone)]
pub(super) struct StageSlots {
    pub(super) dyn_jac: usize, // 15 entries: rows 3 x cols 5, row-major
    pub(super) g_rows: usize,  // nc * 5 entries, row-major
}

/// The QP subproblem data and its Clarabel solver.
pub(super) struct Qp {
    pub(super) n: usize,
    pub(super) rows: usize,
    pub(super) a_pat: Pattern,
    pub(super) p_pat: Pattern,
    pub(super) a_slots: Vec<f64>,
    pub(super) p_slots: Vec<f64>,
    pub(super) a_nz: Vec<f64>,
    pub(super) p_nz: Vec<f64>,
    pub(super) q: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    pub(super) solver: Option<DefaultSolver<f64>>,
    pub(super) settings: DefaultSettings<f64>,
    /// The deadline its interior-point iterations stop at (shared with the other QPs of the
    /// SQP solver; attached by [`attach_deadline`]).
    pub(super) deadline: Option<QpDeadline>,
    /// An iteration cap below the settings' `max_iter` that can change between solves
    /// ([`Qp::set_iteration_cap`]; `None`: not capped).
    pub(super) iteration_cap: Option<Arc<AtomicU32>>,
    /// Solve a QP that ends `AlmostSolved` again, accurately (see [`ACCURATE_REGULARIZATION`];
    /// set per SQP run, for the full and elastic QPs of warm runs).
    pub(super) accurate_retry: bool,
    /// The first solve's solution while the accurate one runs (sized at build for the QPs that
    /// can retry, empty otherwise).
    first: FirstSolution,
}

/// A copy of a Clarabel solution: primal `x`, dual `z`, slacks `s`, relative primal residual.
#[derive(Default)]
struct FirstSolution {
    x: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
    r_prim: f64,
}

impl Qp {
    /// Make the interior-point iterations cappable per solve ([`Qp::set_iteration_cap`]);
    /// before [`attach_deadline`], which installs the cap with the deadline.
    pub(super) fn cappable(&mut self) {
        self.iteration_cap = Some(Arc::new(AtomicU32::new(u32::MAX)));
    }

    /// Cap the interior-point iterations of the next solves at `cap` (`u32::MAX`: the
    /// settings' `max_iter` only): a solve not converged by then ends as failed (status
    /// `CallbackTerminated`). Only for a [`Qp::cappable`] QP.
    pub(super) fn set_iteration_cap(&self, cap: u32) {
        if let Some(c) = &self.iteration_cap {
            c.store(cap, Ordering::Relaxed);
        }
    }
}

/// A wall-clock deadline shared by the QPs of one SQP solver: Clarabel's termination callback
/// ends a QP's interior-point iterations when it has passed (status `CallbackTerminated`, a
/// failed QP), so that a QP begun just before the end of a step's time budget does not run to
/// its iteration cap. Stored as nanoseconds since `base` (`u64::MAX`: none), so that setting it
/// allocates nothing.
#[derive(Debug, Clone)]
pub(super) struct QpDeadline {
    base: Instant,
    nanos: Arc<AtomicU64>,
}

impl QpDeadline {
    pub(super) fn new() -> Self {
        Self {
            base: Instant::now(),
            nanos: Arc::new(AtomicU64::new(u64::MAX)),
        }
    }

    /// Set the deadline (`None`: no deadline).
    pub(super) fn set(&self, deadline: Option<Instant>) {
        let nanos = deadline.map_or(u64::MAX, |d| {
            u64::try_from(d.saturating_duration_since(self.base).as_nanos()).unwrap_or(u64::MAX)
        });
        self.nanos.store(nanos, Ordering::Relaxed);
    }

    /// Whether the deadline has passed.
    fn passed(&self) -> bool {
        let d = self.nanos.load(Ordering::Relaxed);
        d != u64::MAX && self.base.elapsed().as_nanos() >= u128::from(d)
    }

    /// Nanoseconds from now to the deadline (negative once passed; infinite without one).
    #[cfg(test)]
    pub(super) fn nanos_left(&self) -> f64 {
        match self.nanos.load(Ordering::Relaxed) {
            u64::MAX => f64::INFINITY,
            d => d as f64 - self.base.elapsed().as_nanos() as f64,
        }
    }

    /// Install the deadline, and the iteration cap if any, as `solver`'s termination callback
    /// (one allocation, at build). Clarabel calls it after each iteration's residuals, before
    /// its own convergence test: the cap ends the iteration after `cap`, so a solve converged
    /// within `cap` iterations is untouched.
    fn install(&self, solver: &mut DefaultSolver<f64>, cap: Option<&Arc<AtomicU32>>) {
        let deadline = self.clone();
        let cap = cap.map(Arc::clone);
        solver.set_termination_callback(move |info| {
            deadline.passed()
                || cap
                    .as_ref()
                    .is_some_and(|c| info.iterations > c.load(Ordering::Relaxed))
        });
    }
}

/// Let `qp`'s interior-point iterations stop at `deadline` (now, if its solver is built, or
/// when it is built).
pub(super) fn attach_deadline(qp: &mut Qp, deadline: &QpDeadline) {
    if let Some(solver) = qp.solver.as_mut() {
        deadline.install(solver, qp.iteration_cap.as_ref());
    }
    qp.deadline = Some(deadline.clone());
}

/// The screened QP: the normal QP without the rows that are rarely active in warm steps (g ∈ C,
/// X and E), keeping the equality rows and the rows of U and D (D keeps the terminal steps
/// bounded). Its solution solves the normal QP when every omitted linearized row holds at it
/// with a margin (by convexity: the omitted rows are then inactive at the optimum).
pub(super) struct Screened {
    pub(super) qp: Qp,
    /// Normal-QP rows kept, in order (row `i` of the screened QP is `rows[i]`).
    pub(super) rows: Vec<usize>,
    /// Whether each normal-QP row is kept.
    pub(super) kept: Vec<bool>,
    /// Normal-QP A slots of the screened A slots, in push order.
    pub(super) a_slots: Vec<usize>,
}

impl Screened {
    /// Build from the normal QP; `keep(row)` says which inequality rows stay.
    pub(super) fn new(full: &Qp, n_eq: usize, keep: impl Fn(usize) -> bool) -> Self {
        let mut kept = vec![false; full.rows];
        let mut map = vec![usize::MAX; full.rows];
        let mut rows = Vec::new();
        for r in 0..full.rows {
            if r < n_eq || keep(r) {
                kept[r] = true;
                map[r] = rows.len();
                rows.push(r);
            }
        }
        let mut a_pat = Pattern::default();
        let mut a_vals = Vec::new();
        let mut a_slots = Vec::new();
        for s in 0..full.a_pat.rows.len() {
            let r = full.a_pat.rows[s];
            if kept[r] {
                a_pat.push(map[r], full.a_pat.cols[s]);
                a_vals.push(full.a_slots[s]);
                a_slots.push(s);
            }
        }
        let m = rows.len();
        let a_csc = a_pat.csc(m, full.n, &a_vals);
        let a_nz = a_csc.nzval.clone();
        let mut b = vec![1.0; m];
        b[..n_eq].iter_mut().for_each(|v| *v = 0.0);
        let qp = Qp {
            n: full.n,
            rows: m,
            a_pat,
            p_pat: full.p_pat.clone(),
            a_slots: a_vals,
            p_slots: full.p_slots.clone(),
            a_nz,
            p_nz: full.p_nz.clone(),
            q: full.q.clone(),
            b,
            cones: vec![
                SupportedConeT::ZeroConeT(n_eq),
                SupportedConeT::NonnegativeConeT(m - n_eq),
            ],
            solver: None,
            settings: full.settings.clone(),
            deadline: None,
            iteration_cap: None,
            accurate_retry: false,
            first: FirstSolution::default(),
        };
        Self {
            qp,
            rows,
            kept,
            a_slots,
        }
    }

    /// Copy the filled normal QP's data (P, q, the kept rows of A and b).
    pub(super) fn fill_from(&mut self, full: &Qp) {
        self.qp.p_slots.copy_from_slice(&full.p_slots);
        self.qp.p_nz.copy_from_slice(&full.p_nz);
        self.qp.q.copy_from_slice(&full.q);
        for (i, &s) in self.a_slots.iter().enumerate() {
            self.qp.a_slots[i] = full.a_slots[s];
        }
        for (i, &r) in self.rows.iter().enumerate() {
            self.qp.b[i] = full.b[r];
        }
        scatter(&self.qp.a_pat, &self.qp.a_slots, &mut self.qp.a_nz);
    }
}

/// Clarabel's static regularization of an accurate solve (its default, kept in the first solve
/// of the interior-point QPs, is 1e-8): the constant added to the diagonal of the KKT matrix so
/// that its LDL factorization needs no pivoting. Its error is removed only by iterative
/// refinement, which is on in the accurate solves.
/// * The active-set QP (every row an equality) always solves this way: at 1e-8 its refinement
///   stagnated near x* (degenerate KKT systems) with the linearized rows off by 3e-11, which
///   stalled the SQP's line search at costs of 1e-8; at 1e-12 the rows hold to 1e-21 there.
///   The solution is checked against [`ACTIVE_SET_RESIDUAL`] either way.
/// * The full and elastic QPs solve this way again when their first solve, without refinement,
///   ends `AlmostSolved` (Clarabel's reduced tolerances: a primal residual up to 1e-4 relative).
///   On degenerate QPs the unrefined regularization floors the residual: a plan along a wall of
///   C (its states, `g` points and first input on the boundaries of C and U at once) under
///   measured offsets of 1e-7 had most of its full QPs end `AlmostSolved` with rows off by
///   2e-9 … 8e-9, above the SQP's `feasibility_tolerance` (1e-9) and the first step's `SET_TOL`
///   (1e-9): the SQP ran to its cap, its result failed the certificate and the robot stood on
///   the wall for most steps
///   (`tests/disturbed_edges.rs::a_robot_driving_along_a_wall_under_offsets_arrives`: 4 of its
///   12 loops ended 4.6e-3 … 2.4 from x*; over 36 such loops of a scratch study 16 never
///   arrived at offsets of 1e-7 and 14 at 1e-6, now 0 and 3). Only in warm runs: in the cold
///   multistart, the retry made the cold solve of a robot parked at a vertex of C (measured
///   1e-9 off) end at a rotation of 0.56 rad instead of rest
///   (`a_robot_parked_on_a_vertex_stays_parked_cheaply`). Solving every QP at 1e-12 from its
///   first solve on did that too, and broke a full QP of the noisy Section VI loops (`Failed`). Along
///   the Section VI loops no warm QP ends `AlmostSolved`: their paths are bit for bit the same
///   (`examples/fingerprint.rs`).
///
/// At 1e-14 the factorization itself loses accuracy.
pub(super) const ACCURATE_REGULARIZATION: f64 = 1e-12;

/// Relative target of the active-set QP's iterative refinement: it stops once the KKT residual
/// is below this times the largest entry of the KKT right-hand side (or when it stagnates), with
/// no absolute target, so the target scales with the problem down to x*. Refining to
/// stagnation instead (target 0) gave the same closed loops (values within 2.3e-13 relative,
/// the same paths and SQP iterations, `examples/fingerprint.rs`) at 8–10 % more time per warm
/// step; an absolute target of 1e-15 had made three near-x* steps of the Section VI loops end in
/// `numerical_failure`.
pub(super) const ACTIVE_SET_REFINEMENT_RELTOL: f64 = 1e-14;

/// Largest residual of a row of the active-set QP (an equality row or an active row; in the
/// row's units: m, rad, m/s) for its solution to be taken; otherwise the screened QP is solved.
pub(super) const ACTIVE_SET_RESIDUAL: f64 = 1e-12;

/// The active-set QP: the screened QP's pattern with every row an equality (Clarabel's zero
/// cone): the equality rows and the inequality rows of the predicted active set with their data,
/// the other rows zeroed (a zero row is `0 = 0` with multiplier 0; the pattern stays, so the
/// solver is built once). Its solution solves the normal QP when it satisfies the KKT
/// conditions of the inequality QP: every active row's multiplier is nonnegative and every other
/// linearized row of the normal QP holds at it. Clarabel then solves it at its initial point
/// (one factorization with iterative refinement) instead of by interior-point iterations.
pub(super) struct ActiveSet {
    pub(super) qp: Qp,
    /// Whether each row of the screened QP (hence of this QP) is in the active set.
    pub(super) active: Vec<bool>,
    /// Equality rows (always kept).
    n_eq: usize,
}

impl ActiveSet {
    /// Build from the screened QP.
    pub(super) fn new(screened: &Screened, n_eq: usize) -> Self {
        let mut qp = Qp {
            n: screened.qp.n,
            rows: screened.qp.rows,
            a_pat: screened.qp.a_pat.clone(),
            p_pat: screened.qp.p_pat.clone(),
            a_slots: screened.qp.a_slots.clone(),
            p_slots: screened.qp.p_slots.clone(),
            a_nz: screened.qp.a_nz.clone(),
            p_nz: screened.qp.p_nz.clone(),
            q: screened.qp.q.clone(),
            b: vec![0.0; screened.qp.rows],
            cones: vec![SupportedConeT::ZeroConeT(screened.qp.rows)],
            solver: None,
            settings: screened.qp.settings.clone(),
            deadline: None,
            iteration_cap: None,
            accurate_retry: false,
            first: FirstSolution::default(),
        };
        // the solution is the initial point of Clarabel's iteration: refined, it meets the
        // tolerances at once (without refinement two more iterations); refined to a relative
        // target only (see `ACTIVE_SET_REFINEMENT_RELTOL`), so that near x*, where the costs are
        // 1e-8 and smaller, the linearized rows hold to rounding and not only to Clarabel's
        // default absolute 1e-12 (the SQP's feasibility floor there)
        qp.settings.iterative_refinement_enable = true;
        qp.settings.iterative_refinement_abstol = 0.0;
        qp.settings.iterative_refinement_reltol = ACTIVE_SET_REFINEMENT_RELTOL;
        qp.settings.static_regularization_constant = ACCURATE_REGULARIZATION;
        Self {
            active: vec![false; qp.rows],
            qp,
            n_eq,
        }
    }

    /// Copy the filled normal QP's data through the screened QP's row and slot maps, keeping
    /// the rows of the active set and zeroing the other inequality rows.
    pub(super) fn fill_from(&mut self, full: &Qp, screened: &Screened) {
        self.qp.p_slots.copy_from_slice(&full.p_slots);
        self.qp.p_nz.copy_from_slice(&full.p_nz);
        self.qp.q.copy_from_slice(&full.q);
        for (i, &s) in screened.a_slots.iter().enumerate() {
            let r = self.qp.a_pat.rows[i];
            self.qp.a_slots[i] = if r < self.n_eq || self.active[r] {
                full.a_slots[s]
            } else {
                0.0
            };
        }
        for (i, &r) in screened.rows.iter().enumerate() {
            self.qp.b[i] = if i < self.n_eq || self.active[i] {
                full.b[r]
            } else {
                0.0
            };
        }
        scatter(&self.qp.a_pat, &self.qp.a_slots, &mut self.qp.a_nz);
    }
}

/// Scatter slot values into CSC order.
pub(super) fn scatter(pat: &Pattern, slots: &[f64], nz: &mut [f64]) {
    for (s, &v) in slots.iter().enumerate() {
        nz[pat.perm[s]] = v;
    }
}

pub(super) fn clarabel_settings(s: &SqpSettings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(s.qp_max_iterations)
        .tol_gap_abs(s.qp_tolerance)
        .tol_gap_rel(s.qp_tolerance)
        .tol_feas(s.qp_tolerance)
        // measured on the Section VI problems: without iterative refinement and equilibration
        // Clarabel needs fewer iterations and each is cheaper, with the same SQP solutions
        .iterative_refinement_enable(false)
        .equilibrate_enable(false)
        .build()
        .expect("valid Clarabel settings")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum QpOutcome {
    Solved,
    Infeasible,
    Failed,
}

/// Copy the normal QP data (P, q, A, b of the base rows) into the elastic QP.
pub(super) fn copy_into_elastic(qp: &Qp, eqp: &mut Qp) {
    let base = qp.a_slots.len();
    eqp.a_slots[..base].copy_from_slice(&qp.a_slots);
    eqp.p_slots.copy_from_slice(&qp.p_slots);
    eqp.q[..qp.n].copy_from_slice(&qp.q);
    eqp.b[..qp.rows].copy_from_slice(&qp.b);
    for v in eqp.b[qp.rows..].iter_mut() {
        *v = 0.0;
    }
    scatter(&eqp.p_pat, &eqp.p_slots, &mut eqp.p_nz);
    scatter(&eqp.a_pat, &eqp.a_slots, &mut eqp.a_nz);
}

/// Solve a QP with Clarabel (building the solver on first use); a QP with
/// [`Qp::accurate_retry`] set whose solve ends `AlmostSolved` is solved again accurately
/// ([`ACCURATE_REGULARIZATION`]; not once its deadline has passed), and the accurate solution
/// is taken if it is `Solved`, or `AlmostSolved` with a primal residual no larger, else the
/// first one. Returns the outcome and the number of interior-point iterations (of both solves;
/// an iteration cap applies to each).
pub(super) fn solve_qp(qp: &mut Qp) -> (QpOutcome, usize) {
    if let Some(solver) = qp.solver.as_mut() {
        let ok = solver.update_P(&qp.p_nz).is_ok()
            && solver.update_q(&qp.q).is_ok()
            && solver.update_A(&qp.a_nz).is_ok()
            && solver.update_b(&qp.b).is_ok();
        if !ok {
            return (QpOutcome::Failed, 0);
        }
    } else {
        let p = qp_csc(&mut qp.p_pat, qp.n, qp.n, &qp.p_slots);
        let a = qp_csc(&mut qp.a_pat, qp.rows, qp.n, &qp.a_slots);
        match DefaultSolver::new(&p, &qp.q, &a, &qp.b, &qp.cones, qp.settings.clone()) {
            Ok(mut s) => {
                if let Some(d) = qp.deadline.as_ref() {
                    d.install(&mut s, qp.iteration_cap.as_ref());
                }
                qp.solver = Some(s);
            }
            Err(_) => return (QpOutcome::Failed, 0),
        }
    }
    let Some(solver) = qp.solver.as_mut() else {
        return (QpOutcome::Failed, 0);
    };
    solver.solve();
    let mut it = solver.solution.iterations as usize;
    if qp.accurate_retry
        && solver.solution.status == SolverStatus::AlmostSolved
        && !qp.deadline.as_ref().is_some_and(QpDeadline::passed)
    {
        // the first solve met only the reduced tolerances: again, accurately (the settings
        // changed in place and back, no allocation; see `ACCURATE_REGULARIZATION`), keeping
        // the first solution in case the accurate one is no better
        let first = &mut qp.first;
        first.x.copy_from_slice(&solver.solution.x);
        first.z.copy_from_slice(&solver.solution.z);
        first.s.copy_from_slice(&solver.solution.s);
        first.r_prim = solver.solution.r_prim;
        let s = solver.settings_mut();
        s.static_regularization_constant = ACCURATE_REGULARIZATION;
        s.iterative_refinement_enable = true;
        solver.solve();
        it += solver.solution.iterations as usize;
        let s = solver.settings_mut();
        s.static_regularization_constant = qp.settings.static_regularization_constant;
        s.iterative_refinement_enable = qp.settings.iterative_refinement_enable;
        let better = match solver.solution.status {
            SolverStatus::Solved => true,
            SolverStatus::AlmostSolved => solver.solution.r_prim <= first.r_prim,
            _ => false,
        };
        if !better {
            solver.solution.x.copy_from_slice(&first.x);
            solver.solution.z.copy_from_slice(&first.z);
            solver.solution.s.copy_from_slice(&first.s);
            solver.solution.r_prim = first.r_prim;
            solver.solution.status = SolverStatus::AlmostSolved;
        }
    }
    let out = match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            if solver.solution.x.iter().all(|v| v.is_finite()) {
                QpOutcome::Solved
            } else {
                QpOutcome::Failed
            }
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpOutcome::Infeasible
        }
        _ => QpOutcome::Failed,
    };
    (out, it)
}

/// Build the Clarabel solver of a QP now, with its current (structural) data, so that no solve
/// of a warm step builds one (and allocates); a QP whose solver cannot be built this way is
/// built on its first solve instead.
pub(super) fn prebuild(qp: &mut Qp) {
    if qp.solver.is_none() {
        let p = qp_csc(&mut qp.p_pat, qp.n, qp.n, &qp.p_slots);
        let a = qp_csc(&mut qp.a_pat, qp.rows, qp.n, &qp.a_slots);
        qp.solver = DefaultSolver::new(&p, &qp.q, &a, &qp.b, &qp.cones, qp.settings.clone()).ok();
    }
}

pub(super) fn qp_csc(pat: &mut Pattern, m: usize, n: usize, vals: &[f64]) -> CscMatrix<f64> {
    pat.csc(m, n, vals)
}

impl SqpSolver {
    /// Build the QP (normal, or elastic with l1 slacks) for the problem shape: the constraint
    /// pattern (equality rows, then each stage's rows, then the terminal equality, then the
    /// elastic slacks), the Hessian pattern, the cones, and a harmless right-hand side for the
    /// structure-only first build. `slots_out` receives the slots of each stage's variable
    /// Jacobian entries.
    pub(super) fn build_qp(
        ocp: &Ocp,
        lay: &Layout,
        settings: &SqpSettings,
        elastic: bool,
        mut slots_out: Option<&mut Vec<StageSlots>>,
    ) -> Qp {
        let mut a = Entries::default();
        // x_0 = x0
        for i in 0..3 {
            a.put(i, lay.x(0) + i, 1.0);
        }
        for k in 0..lay.m {
            let slots = a.push_stage(ocp, lay, k);
            if let Some(s) = slots_out.as_deref_mut() {
                s.push(slots);
            }
        }
        // x_M = x*
        for i in 0..3 {
            a.put(lay.terminal_row() + i, lay.x(lay.m) + i, 1.0);
        }
        let mut q = vec![0.0; lay.n];
        let (n, rows) = if elastic {
            a.push_elastic_slacks(lay, settings.elastic_weight, &mut q)
        } else {
            (lay.n, lay.rows())
        };
        let (mut p, p_vals) = hessian_pattern(lay);
        let Entries {
            pat: mut a_pat,
            vals: a_vals,
        } = a;
        let a_nz = a_pat.csc(rows, n, &a_vals).nzval;
        let p_nz = p.csc(n, n, &p_vals).nzval;
        let cones = vec![
            SupportedConeT::ZeroConeT(lay.n_eq),
            SupportedConeT::NonnegativeConeT(rows - lay.n_eq),
        ];
        // a harmless b (all inequalities slack) for the structure-only first build
        let mut b = vec![0.0; rows];
        for v in b.iter_mut().skip(lay.n_eq) {
            *v = 1.0;
        }
        Qp {
            n,
            rows,
            a_pat,
            p_pat: p,
            a_slots: a_vals,
            p_slots: p_vals,
            a_nz,
            p_nz,
            q,
            b,
            cones,
            solver: None,
            settings: clarabel_settings(settings),
            deadline: None,
            iteration_cap: None,
            accurate_retry: false,
            first: FirstSolution {
                x: vec![0.0; n],
                z: vec![0.0; rows],
                s: vec![0.0; rows],
                r_prim: 0.0,
            },
        }
    }
}

/// Entries of the constraint matrix in push order, with their initial values.
#[derive(Default)]
struct Entries {
    pat: Pattern,
    vals: Vec<f64>,
}

impl Entries {
    fn put(&mut self, r: usize, c: usize, v: f64) {
        self.pat.push(r, c);
        self.vals.push(v);
    }

    /// The rows of stage `k`: dynamics (the Jacobian entries filled later, and `-I` on
    /// `x_{k+1}`), U (`k < N`), D, g ∈ C (filled later), and for `k >= 1` X and E; the rows of
    /// U, D and E come from the set types.
    fn push_stage(&mut self, ocp: &Ocp, lay: &Layout, k: usize) -> StageSlots {
        let dyn_jac = self.pat.rows.len();
        for i in 0..3 {
            for j in 0..5 {
                self.put(lay.dyn_row(k) + i, lay.x(k) + j, 0.0);
            }
        }
        for i in 0..3 {
            self.put(lay.dyn_row(k) + i, lay.x(k + 1) + i, -1.0);
        }
        let (u_row, d_row, g_row, x_row, e_row) = lay.stage_rows(k);
        if let Some(r) = u_row {
            for (i, (h, _)) in ocp.input_set().halfspaces().iter().enumerate() {
                self.put(r + i, lay.u(k), h[0]);
                self.put(r + i, lay.u(k) + 1, h[1]);
            }
        }
        for (i, s) in TurnRateSet::ROW_SIGNS.iter().enumerate() {
            self.put(d_row + i, lay.u(k) + 1, *s);
        }
        let g_rows = self.pat.rows.len();
        for i in 0..lay.nc {
            for j in 0..5 {
                self.put(g_row + i, lay.x(k) + j, 0.0);
            }
        }
        if k >= 1 {
            for (i, nrm) in ocp.workspace().normals().iter().enumerate() {
                self.put(x_row + i, lay.x(k), nrm[0]);
                self.put(x_row + i, lay.x(k) + 1, nrm[1]);
            }
            for (i, s) in HeadingSet::ROW_SIGNS.iter().enumerate() {
                self.put(e_row + i, lay.x(k) + 2, *s);
            }
        }
        StageSlots { dyn_jac, g_rows }
    }

    /// The elastic slacks: two per dynamics row, one per g row, each with a row `-s <= 0`, and
    /// their l1 weights in `q`. Returns the QP's variables and rows.
    fn push_elastic_slacks(
        &mut self,
        lay: &Layout,
        weight: f64,
        q: &mut Vec<f64>,
    ) -> (usize, usize) {
        let (n, rows) = (lay.n, lay.rows());
        let mut slack_rows: Vec<(usize, f64)> = Vec::new();
        for r in lay.dyn_row(0)..lay.terminal_row() {
            slack_rows.push((r, 1.0));
            slack_rows.push((r, -1.0));
        }
        for k in 0..lay.m {
            let (_, _, g_row, _, _) = lay.stage_rows(k);
            for i in 0..lay.nc {
                slack_rows.push((g_row + i, -1.0));
            }
        }
        for (j, (r, s)) in slack_rows.iter().enumerate() {
            self.put(*r, n + j, *s);
            self.put(rows + j, n + j, -1.0);
            q.push(weight);
        }
        (n + slack_rows.len(), rows + slack_rows.len())
    }
}

/// The Hessian pattern: the upper triangle of each 5x5 stage block, the coupling of
/// `(x_k, u_k)` with `x_{k+1}` and the `x_M` block (dynamics penalty); identity values.
fn hessian_pattern(lay: &Layout) -> (Pattern, Vec<f64>) {
    let mut p = Pattern::default();
    let mut vals = Vec::new();
    for k in 0..lay.m {
        for j in 0..5 {
            for i in 0..=j {
                p.push(lay.x(k) + i, lay.x(k) + j);
                vals.push(if i == j { 1.0 } else { 0.0 });
            }
        }
        for j in 0..3 {
            for i in 0..5 {
                p.push(lay.x(k) + i, lay.x(k + 1) + j);
                vals.push(0.0);
            }
        }
    }
    for j in 0..3 {
        for i in 0..=j {
            p.push(lay.x(lay.m) + i, lay.x(lay.m) + j);
            vals.push(if i == j { 1.0 } else { 0.0 });
        }
    }
    (p, vals)
}
