//! SQP solver for OCP (18), with QP subproblems solved by Clarabel.
//!
//! # Formulation
//! Multiple shooting: the decision vector is `w = (x_0, u_0, x_1, u_1, ..., x_{M-1}, u_{M-1}, x_M)`
//! with `M = N + 4`; `x_0` and `x_M` are fixed by equality rows (start and terminal equality
//! (18)). The dynamics `x_{k+1} = f(x_k, u_k)` of (6) and `g(x_k, u_k) ∈ C` of (12) are
//! linearized; U, D, X and E are linear and enter the QP exactly. The Hessian of every stage is
//! a 5x5 block (the Lagrangian is separable by stage), either
//! * [`HessianMode::GaussNewton`]: `sum_i 2 w_i J_i^T Q J_i + 2 c dt R` of the quadrature form of
//!   the cost (8), positive definite, or
//! * [`HessianMode::ExactProjected`]: the exact Hessian of the Lagrangian (cost, dynamics and g
//!   curvature weighted by the QP multipliers), projected blockwise onto the positive
//!   semidefinite cone (eigenvalues floored at [`HESSIAN_EIG_FLOOR`] relative).
//!
//! # Globalization
//! An l1 merit function `J(w) + rho (||c_eq(w)||_1 + sum max(0, c_in(w)))` with Armijo
//! backtracking; `rho` grows to exceed the largest QP multiplier. When a linearization is
//! inconsistent (Clarabel reports infeasibility), an elastic QP with l1-penalized slacks on the
//! linearized dynamics and g rows is solved instead; Clarabel's output is used as a step only
//! when its status is `Solved` (or `AlmostSolved`).
//!
//! # Termination
//! Converged when the scaled stationarity `||∇J + A^T z||_inf / max(1, ||∇J||_inf)` and the
//! complementarity are below [`SqpSettings::kkt_tolerance`] and the constraint violation is below
//! [`SqpSettings::feasibility_tolerance`]. Otherwise the status says why it stopped.
//!
//! # Allocation
//! All buffers and the two Clarabel solvers (normal and elastic) are created once per problem
//! shape; each iteration refills them with `update_P/q/A/b` (presolve off, structural zeros
//! kept), so a solve does not allocate in the SQP loop.

use crate::cost::CostEval;
use crate::model::{xi_derivatives, Input, State};
use crate::ocp::Ocp;
use crate::sets::{aux_point_derivatives, aux_point_unchecked};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix2x5, Matrix3x5, Matrix5, SymmetricEigen, Vector2, Vector5};
use std::f64::consts::PI;
use std::time::{Duration, Instant};

/// Relative floor for the eigenvalues of the projected exact Hessian blocks.
pub(crate) const HESSIAN_EIG_FLOOR: f64 = 1e-8;

/// How the QP Hessian is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HessianMode {
    /// Gauss–Newton on the quadrature residuals of the integral cost (8).
    GaussNewton,
    /// Exact Hessian of the Lagrangian, projected blockwise to be positive semidefinite.
    ExactProjected,
    /// Exact Hessian of the Lagrangian plus the penalty `mu/2 ||C d + c||^2` of the linearized
    /// dynamics rows. On the QP's feasible set the penalty vanishes, so the QP step is the exact
    /// Newton–SQP step whenever the penalized Hessian is positive definite (checked by a banded
    /// Cholesky factorization, with `mu` raised up to 3 times); otherwise
    /// the iteration falls back to the blockwise projection.
    ExactAugmented,
}

/// Relative rounding noise of the merit function tolerated by the Armijo test (without it, a
/// step that only repairs a constraint violation of ~1e-9 at a converged point is rejected).
pub(crate) const MERIT_ROUNDOFF: f64 = 1e-14;

/// A QP multiplier above this fraction of the largest one marks its row as predicted active.
pub(crate) const ACTIVE_MULTIPLIER_REL: f64 = 1e-6;

/// Largest iteration cap ([`SqpSettings::max_iterations`], and the caps of
/// [`crate::ControllerSettings`]: `multistart_iterations`, `warm_max_iterations`).
pub const MAX_ITERATIONS: usize = 100_000;

/// How many times the augmentation weight `mu` is raised (x100) before falling back.
pub(crate) const AUGMENTATION_ATTEMPTS: usize = 3;

/// Half-bandwidth of the QP Hessian in the interleaved variable order (stage block plus the
/// coupling of `(x_k, u_k)` with `x_{k+1}` through the dynamics penalty).
const HESSIAN_BANDWIDTH: usize = 7;

/// SQP settings. All fields are public; [`SqpSettings::validate`] checks them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpSettings {
    /// Iteration cap (>= 1).
    pub max_iterations: usize,
    /// Tolerance on the scaled stationarity and complementarity.
    pub kkt_tolerance: f64,
    /// Tolerance on the largest constraint violation (dynamics in the max-norm, inequalities).
    /// The default 1e-9 keeps the rollout of a converged sequence within a few 1e-9 of the
    /// terminal equality, so its cost matches IPOPT's optimal value to about 1e-9 relative
    /// (with 1e-8 the rollout missed x* by 2e-8 and undercut the optimum by 1.1e-8 relative).
    /// It sits above the accuracy floor of the QP steps at `qp_tolerance = 1e-10` (converged
    /// iterates show 3e-10 to 7e-10).
    pub feasibility_tolerance: f64,
    /// Optional wall-time budget. It bounds one solve of [`SqpSolver::solve`], and a whole
    /// [`crate::Controller::step`] or [`crate::Controller::solve`], cold multistart included:
    /// every SQP run of the step stops when the step's budget is used up, and the best
    /// admissible sequence so far (at worst the certified candidate or guess (24)) is applied.
    /// The budget is checked before every SQP iteration, so a step can overrun it by one
    /// iteration (one evaluation and one QP) plus the rollouts of the candidates. Must be at
    /// least 1 ns.
    pub time_budget: Option<Duration>,
    /// Hessian approximation.
    pub hessian: HessianMode,
    /// Clarabel iteration cap per QP.
    pub qp_max_iterations: u32,
    /// Clarabel gap and feasibility tolerances.
    pub qp_tolerance: f64,
    /// Armijo constant of the line search.
    pub armijo: f64,
    /// Smallest step length before the line search gives up.
    pub min_step: f64,
    /// Weight of the l1 slacks of the elastic QP.
    pub elastic_weight: f64,
    /// Fault injection for robustness tests: when `k > 0`, every `k`-th QP of a solve (counted
    /// from 1, normal and elastic QPs alike) is reported as failed without calling Clarabel, as
    /// if the QP solver had broken down. `0` (the default) never injects a failure.
    pub qp_failure_period: usize,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            kkt_tolerance: 1e-8,
            feasibility_tolerance: 1e-9,
            time_budget: None,
            hessian: HessianMode::ExactAugmented,
            qp_max_iterations: 200,
            qp_tolerance: 1e-10,
            armijo: 1e-4,
            min_step: 1e-10,
            elastic_weight: 1e3,
            qp_failure_period: 0,
        }
    }
}

impl SqpSettings {
    /// Check every field.
    ///
    /// # Errors
    /// A non-positive or non-finite tolerance, weight or budget, or a zero iteration cap.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::error::{check_positive, Error};
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return Err(Error::InvalidArgument {
                name: "max_iterations",
                reason: format!(
                    "must lie in [1, {}], got {}",
                    MAX_ITERATIONS, self.max_iterations
                ),
            });
        }
        if self.qp_max_iterations == 0 {
            return Err(Error::InvalidArgument {
                name: "qp_max_iterations",
                reason: "must be >= 1".into(),
            });
        }
        check_positive("kkt_tolerance", self.kkt_tolerance)?;
        check_positive("feasibility_tolerance", self.feasibility_tolerance)?;
        check_positive("qp_tolerance", self.qp_tolerance)?;
        check_positive("elastic_weight", self.elastic_weight)?;
        check_positive("min_step", self.min_step)?;
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(Error::InvalidArgument {
                name: "armijo",
                reason: format!("must lie in (0, 0.5), got {}", self.armijo),
            });
        }
        if let Some(b) = self.time_budget {
            if b.is_zero() {
                return Err(Error::InvalidArgument {
                    name: "time_budget",
                    reason: "must be positive".into(),
                });
            }
        }
        Ok(())
    }
}

/// Initial multipliers of a solve (they weight the curvature of the exact Hessian in the first
/// QP, and the KKT test of the initial point uses them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarmMultipliers {
    /// Zero: a cold start.
    Zero,
    /// Those of the previous solve shifted by one stage, as the controller shifts the inputs.
    Shifted,
    /// Shifted, plus the correction the previous warm solve applied to its own shifted
    /// multipliers (the multiplier half of the controller's predicted warm start).
    Predicted,
}

/// Why the SQP stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SqpStatus {
    /// KKT conditions met to tolerance.
    Converged,
    /// Iteration cap reached.
    IterationLimit,
    /// Time budget exhausted.
    TimeLimit,
    /// Even the elastic QP had no solution.
    InfeasibleSubproblem,
    /// The QP solver failed numerically or the line search found no descent.
    NumericalFailure,
}

impl SqpStatus {
    /// Short lower-case name (`"converged"`, `"iteration_limit"`, ...).
    pub fn as_str(&self) -> &'static str {
        match self {
            SqpStatus::Converged => "converged",
            SqpStatus::IterationLimit => "iteration_limit",
            SqpStatus::TimeLimit => "time_limit",
            SqpStatus::InfeasibleSubproblem => "infeasible_subproblem",
            SqpStatus::NumericalFailure => "numerical_failure",
        }
    }
}

/// Outcome of one SQP solve (the iterate itself is in [`SqpSolver::inputs`] /
/// [`SqpSolver::states`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpReport {
    /// Why it stopped.
    pub status: SqpStatus,
    /// SQP iterations (QPs solved, elastic ones included).
    pub iterations: usize,
    /// Total Clarabel iterations.
    pub qp_iterations: usize,
    /// Elastic QPs solved.
    pub elastic_qps: usize,
    /// Scaled KKT residual at the returned iterate.
    pub kkt_residual: f64,
    /// Largest constraint violation at the returned iterate (multiple-shooting form).
    pub max_violation: f64,
    /// Cost of (18) at the returned iterate.
    pub cost: f64,
    /// Wall time.
    pub solve_time: Duration,
}

impl SqpReport {
    /// The report of a solve that was not run (out of time before it started), at a point of
    /// the given cost and violation.
    pub(crate) fn not_run(cost: f64, max_violation: f64) -> Self {
        Self {
            status: SqpStatus::TimeLimit,
            iterations: 0,
            qp_iterations: 0,
            elastic_qps: 0,
            kkt_residual: f64::INFINITY,
            max_violation,
            cost,
            solve_time: Duration::ZERO,
        }
    }
}

/// Positions of the decision variables and constraint rows.
#[derive(Debug, Clone)]
struct Layout {
    m: usize,
    horizon: usize,
    nc: usize, // half-spaces of C
    n: usize,
    n_eq: usize,
    n_in: usize,
    in_off: Vec<usize>, // first inequality row of stage k (absolute row index)
}

impl Layout {
    fn new(ocp: &Ocp) -> Self {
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
    #[inline]
    fn x(&self, k: usize) -> usize {
        5 * k
    }
    #[inline]
    fn u(&self, k: usize) -> usize {
        5 * k + 3
    }
    fn rows(&self) -> usize {
        self.n_eq + self.n_in
    }
    /// (first U row or none, first D row, first g row, first X row, first E row) of stage k.
    fn stage_rows(&self, k: usize) -> (Option<usize>, usize, usize, usize, usize) {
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

/// A sparse pattern built entry by entry; `perm[s]` is the CSC position of entry `s`.
#[derive(Debug, Clone, Default)]
struct Pattern {
    rows: Vec<usize>,
    cols: Vec<usize>,
    perm: Vec<usize>,
}

impl Pattern {
    fn push(&mut self, row: usize, col: usize) -> usize {
        self.rows.push(row);
        self.cols.push(col);
        self.rows.len() - 1
    }
    /// Build the CSC matrix (values from `vals` in push order) and `perm`.
    fn csc(&mut self, m: usize, n: usize, vals: &[f64]) -> CscMatrix<f64> {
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
struct StageSlots {
    dyn_jac: usize, // 15 entries: rows 3 x cols 5, row-major
    g_rows: usize,  // nc * 5 entries, row-major
}

/// The QP subproblem data and its Clarabel solver.
struct Qp {
    n: usize,
    rows: usize,
    a_pat: Pattern,
    p_pat: Pattern,
    a_slots: Vec<f64>,
    p_slots: Vec<f64>,
    a_nz: Vec<f64>,
    p_nz: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
}

/// Per-stage derivative data at the current iterate.
#[derive(Debug, Clone, Copy)]
struct StageEval {
    cost: CostEval,
    f_jac: Matrix3x5<f64>,
    f_hess: [Matrix5<f64>; 2],
    g_jac: Matrix2x5<f64>,
    g_hess: [Matrix5<f64>; 2],
}

/// The SQP solver for one OCP shape (horizon, workspace size). Create once, solve many times.
pub struct SqpSolver {
    ocp: Ocp,
    settings: SqpSettings,
    lay: Layout,
    slots: Vec<StageSlots>,
    qp: Qp,
    eqp: Qp,
    // iterate and trial point
    w: Vec<f64>,
    w_trial: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,    // multipliers of the normal QP rows (length rows)
    grad: Vec<f64>, // ∇J
    cons: Vec<f64>, // constraint values c (eq rows) and h (ineq rows), h <= 0 feasible
    ad: Vec<f64>,   // A d
    stages: Vec<StageEval>,
    x0: State,
    inputs: Vec<Input>,
    states: Vec<State>,
    rho: f64,
    band: Vec<f64>, // lower band of the QP Hessian, (i, i - j) at i * (BW + 1) + (i - j)
    chol: Vec<f64>, // its banded Cholesky factor (positive-definiteness test)
    /// How often the last solve fell back from the augmented to the projected Hessian.
    fallbacks_to_projection: usize,
    /// Slot range of every inequality row in the constraint pattern (entries are contiguous).
    ineq_slots: Vec<(usize, usize)>,
    /// Inequality rows predicted active (positive multiplier) and added to the penalty.
    aug_rows: Vec<usize>,
    /// The penalty weight used in the last QP (0 if none).
    mu: f64,
    /// Print one line per iteration to stderr (environment variable `TMPC_SQP_TRACE` set when
    /// the solver was created).
    trace: bool,
    /// Multipliers of the previous solve shifted by one stage (scratch).
    z_shift: Vec<f64>,
    /// Whether `z` holds the multipliers of a previous solve.
    have_solved: bool,
    /// Correction of the shifted multipliers at the last converged warm solve (final minus
    /// shifted), added by [`WarmMultipliers::Predicted`].
    z_corr: Vec<f64>,
    have_z_corr: bool,
    /// Wall-clock deadline of the current step (see [`SqpSolver::set_deadline`]).
    deadline: Option<Instant>,
}

/// Sign/rows of D: `+u2 <= eta pi/dt`, `-u2 <= eta pi/dt`.
const D_SIGNS: [f64; 2] = [1.0, -1.0];

impl SqpSolver {
    /// Set up the solver for `ocp`.
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(ocp: &Ocp, settings: SqpSettings) -> crate::Result<Self> {
        settings.validate()?;
        let lay = Layout::new(ocp);
        let mut slots = Vec::with_capacity(lay.m);
        let (qp, eqp) = {
            let build = |elastic: bool, slots_out: Option<&mut Vec<StageSlots>>| {
                Self::build_qp(ocp, &lay, &settings, elastic, slots_out)
            };
            let qp = build(false, Some(&mut slots));
            let eqp = build(true, None);
            (qp, eqp)
        };
        let rows = lay.rows();
        let m = lay.m;
        // slot ranges of the inequality rows (pushed contiguously)
        let mut ineq_slots = vec![(0usize, 0usize); rows];
        {
            let pat = &qp.a_pat;
            let mut s = 0;
            while s < pat.rows.len() {
                let r = pat.rows[s];
                let mut e = s;
                while e < pat.rows.len() && pat.rows[e] == r {
                    e += 1;
                }
                if r >= lay.n_eq && r < rows {
                    ineq_slots[r] = (s, e);
                }
                s = e;
            }
        }
        let zero_eval = StageEval {
            cost: CostEval {
                value: 0.0,
                grad: Vector5::zeros(),
                gauss_newton: Matrix5::zeros(),
                hessian: Matrix5::zeros(),
            },
            f_jac: Matrix3x5::zeros(),
            f_hess: [Matrix5::zeros(); 2],
            g_jac: Matrix2x5::zeros(),
            g_hess: [Matrix5::zeros(); 2],
        };
        Ok(Self {
            ocp: ocp.clone(),
            settings,
            slots,
            qp,
            eqp,
            w: vec![0.0; lay.n],
            w_trial: vec![0.0; lay.n],
            d: vec![0.0; lay.n],
            z: vec![0.0; rows],
            grad: vec![0.0; lay.n],
            cons: vec![0.0; rows],
            ad: vec![0.0; rows],
            stages: vec![zero_eval; m],
            x0: State::zeros(),
            inputs: vec![Input::zeros(); m],
            states: vec![State::zeros(); m + 1],
            rho: 1.0,
            band: vec![0.0; lay.n * (HESSIAN_BANDWIDTH + 1)],
            chol: vec![0.0; lay.n * (HESSIAN_BANDWIDTH + 1)],
            fallbacks_to_projection: 0,
            ineq_slots,
            aug_rows: Vec::with_capacity(rows),
            mu: 0.0,
            trace: std::env::var_os("TMPC_SQP_TRACE").is_some(),
            deadline: None,
            z_shift: vec![0.0; rows],
            have_solved: false,
            z_corr: vec![0.0; rows],
            have_z_corr: false,
            lay,
        })
    }

    /// The OCP this solver was built for.
    pub fn ocp(&self) -> &Ocp {
        &self.ocp
    }
    /// The settings.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }
    /// Replace the settings (same problem shape).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn set_settings(&mut self, settings: SqpSettings) -> crate::Result<()> {
        settings.validate()?;
        self.settings = settings;
        let s = clarabel_settings(&settings);
        self.qp.settings = s.clone();
        self.eqp.settings = s;
        for qp in [&mut self.qp, &mut self.eqp] {
            if let Some(solver) = qp.solver.as_mut() {
                // only tolerances and iteration caps differ: never fails for valid values
                let _ = solver.update_settings(qp.settings.clone());
            }
        }
        Ok(())
    }
    /// Inputs of the last iterate (`N + 4`).
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }
    /// States of the last iterate (`N + 5`, multiple-shooting nodes).
    pub fn states(&self) -> &[State] {
        &self.states
    }

    fn build_qp(
        ocp: &Ocp,
        lay: &Layout,
        settings: &SqpSettings,
        elastic: bool,
        mut slots_out: Option<&mut Vec<StageSlots>>,
    ) -> Qp {
        let mut a = Pattern::default();
        let mut p = Pattern::default();
        let mut a_vals: Vec<f64> = Vec::new();
        let put = |pat: &mut Pattern, vals: &mut Vec<f64>, r: usize, c: usize, v: f64| {
            pat.push(r, c);
            vals.push(v);
        };
        let ws = ocp.workspace();
        let uset = ocp.input_set();
        // equality rows
        for i in 0..3 {
            put(&mut a, &mut a_vals, i, lay.x(0) + i, 1.0);
        }
        for k in 0..lay.m {
            let dyn_jac = a.rows.len();
            for i in 0..3 {
                for j in 0..5 {
                    put(&mut a, &mut a_vals, 3 + 3 * k + i, lay.x(k) + j, 0.0);
                }
            }
            for i in 0..3 {
                put(&mut a, &mut a_vals, 3 + 3 * k + i, lay.x(k + 1) + i, -1.0);
            }
            let (u_row, d_row, g_row, x_row, e_row) = lay.stage_rows(k);
            if let Some(r) = u_row {
                for (i, (h, _)) in uset.halfspaces().iter().enumerate() {
                    put(&mut a, &mut a_vals, r + i, lay.u(k), h[0]);
                    put(&mut a, &mut a_vals, r + i, lay.u(k) + 1, h[1]);
                }
            }
            for (i, s) in D_SIGNS.iter().enumerate() {
                put(&mut a, &mut a_vals, d_row + i, lay.u(k) + 1, *s);
            }
            let g_rows = a.rows.len();
            for i in 0..lay.nc {
                for j in 0..5 {
                    put(&mut a, &mut a_vals, g_row + i, lay.x(k) + j, 0.0);
                }
            }
            if k >= 1 {
                for (i, nrm) in ws.normals().iter().enumerate() {
                    put(&mut a, &mut a_vals, x_row + i, lay.x(k), nrm[0]);
                    put(&mut a, &mut a_vals, x_row + i, lay.x(k) + 1, nrm[1]);
                }
                put(&mut a, &mut a_vals, e_row, lay.x(k) + 2, 1.0);
                put(&mut a, &mut a_vals, e_row + 1, lay.x(k) + 2, -1.0);
            }
            if let Some(s) = slots_out.as_deref_mut() {
                s.push(StageSlots { dyn_jac, g_rows });
            }
        }
        for i in 0..3 {
            put(
                &mut a,
                &mut a_vals,
                3 + 3 * lay.m + i,
                lay.x(lay.m) + i,
                1.0,
            );
        }
        // elastic slacks: two per dynamics row, one per g row, each with a row -s <= 0
        let mut n = lay.n;
        let mut rows = lay.rows();
        let mut q = vec![0.0; lay.n];
        if elastic {
            let mut slack_rows: Vec<(usize, f64)> = Vec::new();
            for r in 3..(3 + 3 * lay.m) {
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
                put(&mut a, &mut a_vals, *r, n + j, *s);
                put(&mut a, &mut a_vals, rows + j, n + j, -1.0);
                q.push(settings.elastic_weight);
            }
            n += slack_rows.len();
            rows += slack_rows.len();
        }
        // Hessian: upper triangle of each 5x5 stage block
        // plus the coupling of (x_k, u_k) with x_{k+1} and the x_M block (dynamics penalty)
        let mut p_vals = Vec::new();
        for k in 0..lay.m {
            for j in 0..5 {
                for i in 0..=j {
                    p.push(lay.x(k) + i, lay.x(k) + j);
                    p_vals.push(if i == j { 1.0 } else { 0.0 });
                }
            }
            for j in 0..3 {
                for i in 0..5 {
                    p.push(lay.x(k) + i, lay.x(k + 1) + j);
                    p_vals.push(0.0);
                }
            }
        }
        for j in 0..3 {
            for i in 0..=j {
                p.push(lay.x(lay.m) + i, lay.x(lay.m) + j);
                p_vals.push(if i == j { 1.0 } else { 0.0 });
            }
        }
        let a_csc = a.csc(rows, n, &a_vals);
        let p_csc = p.csc(n, n, &p_vals);
        let a_nz = a_csc.nzval.clone();
        let p_nz = p_csc.nzval.clone();
        let mut cones = vec![SupportedConeT::ZeroConeT(lay.n_eq)];
        cones.push(SupportedConeT::NonnegativeConeT(rows - lay.n_eq));
        let mut b = vec![0.0; rows];
        // a harmless b (all inequalities slack) for the structure-only first build
        for v in b.iter_mut().skip(lay.n_eq) {
            *v = 1.0;
        }
        drop((a_csc, p_csc));
        Qp {
            n,
            rows,
            a_pat: a,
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
        }
    }

    /// Solve OCP (18) from `x0`, starting at the guess `inputs` (length `N + 4`) and, if given,
    /// the multiple-shooting states `states` (length `N + 5`; otherwise the rollout is used).
    ///
    /// # Errors
    /// Sequences of the wrong length or with non-finite entries. Not converging is a status of
    /// the report, not an error.
    pub fn solve(
        &mut self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
    ) -> crate::Result<SqpReport> {
        let cap = self.settings.max_iterations;
        self.solve_limited(x0, inputs, states, cap, WarmMultipliers::Zero)
    }

    /// Check the arguments of a solve.
    fn check_arguments(
        &self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
    ) -> crate::Result<()> {
        use crate::error::{check_all_finite, Error};
        let m = self.lay.m;
        if inputs.len() != m {
            return Err(Error::InvalidArgument {
                name: "inputs",
                reason: format!("need N + 4 = {m} inputs, got {}", inputs.len()),
            });
        }
        check_all_finite("x0", x0.as_slice())?;
        for u in inputs {
            check_all_finite("inputs", u.as_slice())?;
        }
        if let Some(xs) = states {
            if xs.len() != m + 1 {
                return Err(Error::InvalidArgument {
                    name: "states",
                    reason: format!("need N + 5 = {} states, got {}", m + 1, xs.len()),
                });
            }
            for x in xs {
                check_all_finite("states", x.as_slice())?;
            }
        }
        Ok(())
    }

    /// Stop every solve at `deadline` (besides [`SqpSettings::time_budget`]); the controller
    /// sets it so that its budget bounds a whole step.
    pub(crate) fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// Shift the multipliers of the last solve by one stage (as the inputs are shifted by the
    /// controller), into `z_shift`. Rows that have no predecessor get zero.
    fn shift_multipliers(&mut self) {
        let lay = &self.lay;
        let m = lay.m;
        self.z_shift.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..m - 1 {
            for i in 0..3 {
                self.z_shift[3 + 3 * k + i] = self.z[3 + 3 * (k + 1) + i];
            }
            let (nu, nd, ng, nx, ne) = lay.stage_rows(k);
            let (ou, od, og, ox, oe) = lay.stage_rows(k + 1);
            if let (Some(nu), Some(ou)) = (nu, ou) {
                self.z_shift[nu..nu + 4].copy_from_slice(&self.z[ou..ou + 4]);
            }
            self.z_shift[nd..nd + 2].copy_from_slice(&self.z[od..od + 2]);
            self.z_shift[ng..ng + lay.nc].copy_from_slice(&self.z[og..og + lay.nc]);
            if k >= 1 {
                self.z_shift[nx..nx + lay.nc].copy_from_slice(&self.z[ox..ox + lay.nc]);
                self.z_shift[ne..ne + 2].copy_from_slice(&self.z[oe..oe + 2]);
            }
        }
        let t = 3 + 3 * m;
        for i in 0..3 {
            self.z_shift[t + i] = self.z[t + i];
        }
    }

    /// [`SqpSolver::solve`] with an iteration cap that overrides
    /// [`SqpSettings::max_iterations`] for this call (if smaller), and the initial multipliers
    /// (for a warm start from a shifted sequence; without a previous solve they are zero).
    ///
    /// # Errors
    /// As [`SqpSolver::solve`].
    pub fn solve_limited(
        &mut self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
        max_iterations: usize,
        multipliers: WarmMultipliers,
    ) -> crate::Result<SqpReport> {
        self.check_arguments(x0, inputs, states)?;
        Ok(self.run(x0, inputs, states, max_iterations, multipliers))
    }

    /// [`SqpSolver::solve_limited`] without argument checks (the controller's data is checked).
    pub(crate) fn run(
        &mut self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
        max_iterations: usize,
        multipliers: WarmMultipliers,
    ) -> SqpReport {
        let max_iterations = max_iterations.min(self.settings.max_iterations).max(1);
        // multipliers of the previous solve, shifted: the exact Hessian of the Lagrangian from
        // the first iteration of a warm start
        let warm_multipliers = multipliers != WarmMultipliers::Zero && self.have_solved;
        if warm_multipliers {
            self.shift_multipliers();
        }
        let start = Instant::now();
        let (m, n_vars, n_rows) = (self.lay.m, self.lay.n, self.lay.rows());
        self.x0 = *x0;
        // initial iterate: the given nodes, or the rollout of the inputs; x_0 and x_M are set to
        // their fixed values
        let model = *self.ocp.model();
        let mut x = *x0;
        for k in 0..m {
            let xk = match (k, states) {
                (0, _) => *x0,
                (_, Some(s)) => s[k],
                (_, None) => x,
            };
            self.w[5 * k..5 * k + 3].copy_from_slice(xk.as_slice());
            self.w[5 * k + 3..5 * k + 5].copy_from_slice(inputs[k].as_slice());
            x = model.f(&xk, &inputs[k]);
        }
        self.w[5 * m..5 * m + 3].copy_from_slice(self.ocp.target().as_slice());
        if warm_multipliers {
            self.z.copy_from_slice(&self.z_shift);
            if self.have_z_corr && multipliers == WarmMultipliers::Predicted {
                for (z, c) in self.z.iter_mut().zip(&self.z_corr) {
                    *z += c;
                }
            }
        } else {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        self.rho = 1.0;
        self.have_solved = true;

        let mut report = SqpReport {
            status: SqpStatus::IterationLimit,
            iterations: 0,
            qp_iterations: 0,
            elastic_qps: 0,
            kkt_residual: f64::INFINITY,
            max_violation: f64::INFINITY,
            cost: f64::INFINITY,
            solve_time: Duration::ZERO,
        };
        let exact = self.settings.hessian != HessianMode::GaussNewton;
        self.fallbacks_to_projection = 0;
        // QPs of this solve, for the fault injection of `qp_failure_period`
        let mut qp_count = 0usize;
        let period = self.settings.qp_failure_period;
        let mut forced_failure = || {
            qp_count += 1;
            period > 0 && qp_count.is_multiple_of(period)
        };
        let mut have_multipliers = warm_multipliers;
        loop {
            let cost = self.evaluate(true, exact);
            let viol = self.violation();
            report.cost = cost;
            report.max_violation = viol;
            let kkt = if have_multipliers {
                self.kkt_residual()
            } else {
                f64::INFINITY
            };
            report.kkt_residual = kkt;
            if kkt <= self.settings.kkt_tolerance && viol <= self.settings.feasibility_tolerance {
                report.status = SqpStatus::Converged;
                break;
            }
            if report.iterations >= max_iterations {
                report.status = SqpStatus::IterationLimit;
                break;
            }
            let over_budget = self
                .settings
                .time_budget
                .is_some_and(|b| start.elapsed() >= b);
            if over_budget || self.deadline.is_some_and(|d| Instant::now() >= d) {
                report.status = SqpStatus::TimeLimit;
                break;
            }
            // QP subproblem
            self.fill_qp(exact && have_multipliers);
            report.iterations += 1;
            let outcome = if forced_failure() {
                (QpOutcome::Failed, 0)
            } else {
                solve_qp(&mut self.qp)
            };
            report.qp_iterations += outcome.1;
            let elastic = match outcome.0 {
                QpOutcome::Solved => false,
                QpOutcome::Infeasible | QpOutcome::Failed => {
                    copy_into_elastic(&self.qp, &mut self.eqp);
                    let o = if forced_failure() {
                        (QpOutcome::Failed, 0)
                    } else {
                        solve_qp(&mut self.eqp)
                    };
                    report.qp_iterations += o.1;
                    report.elastic_qps += 1;
                    match o.0 {
                        QpOutcome::Solved => true,
                        QpOutcome::Infeasible => {
                            report.status = SqpStatus::InfeasibleSubproblem;
                            break;
                        }
                        QpOutcome::Failed => {
                            report.status = SqpStatus::NumericalFailure;
                            break;
                        }
                    }
                }
            };
            {
                let qp = if elastic { &self.eqp } else { &self.qp };
                let sol = &qp.solver.as_ref().expect("solved").solution;
                self.d.copy_from_slice(&sol.x[..n_vars]);
            }
            {
                let qp = if elastic { &self.eqp } else { &self.qp };
                let sol = &qp.solver.as_ref().expect("solved").solution;
                self.z.copy_from_slice(&sol.z[..n_rows]);
            }
            if self.mu > 0.0 && !elastic {
                // the penalty of predicted-active rows acts as an extra multiplier
                for &row in &self.aug_rows {
                    let (s0, s1) = self.ineq_slots[row];
                    let mut ad = self.cons[row];
                    for a in s0..s1 {
                        ad += self.qp.a_slots[a] * self.d[self.qp.a_pat.cols[a]];
                    }
                    self.z[row] += self.mu * ad;
                }
            }
            have_multipliers = true;
            // KKT test at the current point with the fresh QP multipliers: if it holds, the QP
            // step is negligible and the current point is returned
            let kkt = self.kkt_residual();
            report.kkt_residual = kkt;
            if !elastic
                && kkt <= self.settings.kkt_tolerance
                && viol <= self.settings.feasibility_tolerance
            {
                report.status = SqpStatus::Converged;
                break;
            }
            // merit parameter from the new multipliers
            let zmax = {
                let qp = if elastic { &self.eqp } else { &self.qp };
                let sol = &qp.solver.as_ref().expect("solved").solution;
                sol.z[..n_rows].iter().fold(0.0_f64, |m, v| m.max(v.abs()))
            };
            if self.rho < 1.1 * zmax + 1e-6 {
                self.rho = (2.0 * zmax).max(1.1 * zmax + 1e-6);
            }
            if elastic {
                self.rho = self.rho.max(self.settings.elastic_weight);
            }
            // line search
            // make the step a descent direction of the merit function: with
            // D(phi) = g'd - rho (m0 - m1), rho >= g'd / (0.9 (m0 - m1)) gives D(phi) < 0
            let (gd, m0, m1) = self.linearized_decrease();
            if gd > 0.0 && m0 > self.settings.feasibility_tolerance && m0 - m1 > 0.0 {
                self.rho = self.rho.max(1.1 * gd / (0.9 * (m0 - m1)));
            }
            let phi0 = cost + self.rho * m0;
            let dphi = gd + self.rho * (m1 - m0);
            // without descent (the QP at its accuracy floor) only the full step is tried: no
            // creeping along a non-descent direction
            let min_step = if dphi >= 0.0 {
                1.0
            } else {
                self.settings.min_step
            };
            let mut alpha = 1.0;
            let mut accepted = false;
            while alpha >= min_step {
                for i in 0..n_vars {
                    self.w_trial[i] = self.w[i] + alpha * self.d[i];
                }
                let phi = self.merit_at_trial();
                if phi.is_finite()
                    && phi
                        <= phi0
                            + self.settings.armijo * alpha * dphi.min(0.0)
                            + MERIT_ROUNDOFF * (1.0 + phi0.abs())
                {
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                report.status = SqpStatus::NumericalFailure;
                break;
            }
            if self.trace {
                eprintln!(
                    "sqp it {:3} cost {:.12e} viol {:.2e} kkt {:.2e} alpha {:.2e} dphi {:.2e} rho {:.1e} mu {:.1e} elastic {} qp_it {} |d| {:.2e}",
                    report.iterations, cost, viol, kkt, alpha, dphi, self.rho, self.mu, elastic, outcome.1,
                    self.d.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                );
            }
            self.w.copy_from_slice(&self.w_trial);
        }
        self.have_z_corr = warm_multipliers && report.status == SqpStatus::Converged;
        if self.have_z_corr {
            for i in 0..n_rows {
                self.z_corr[i] = self.z[i] - self.z_shift[i];
            }
        }
        // export the iterate
        for k in 0..m {
            self.inputs[k] = Input::new(self.w[5 * k + 3], self.w[5 * k + 4]);
            self.states[k] = State::new(self.w[5 * k], self.w[5 * k + 1], self.w[5 * k + 2]);
        }
        self.states[m] = State::new(self.w[5 * m], self.w[5 * m + 1], self.w[5 * m + 2]);
        report.solve_time = start.elapsed();
        report
    }

    /// Evaluate cost, constraint values, and (if `derivs`) all derivatives at `self.w`.
    fn evaluate(&mut self, derivs: bool, exact: bool) -> f64 {
        let lay = &self.lay;
        let ocp = &self.ocp;
        let dt = ocp.model().dt();
        let mut cost = 0.0;
        let target = *ocp.target();
        let ws = ocp.workspace();
        let dmax = ocp.turn_rate_set().max_turn_rate();
        let ulim = ocp.input_set().limit();
        let b = ocp.input_set().track_width();
        let w = &self.w;
        let st = |k: usize| State::new(w[5 * k], w[5 * k + 1], w[5 * k + 2]);
        let inp = |k: usize| Input::new(w[5 * k + 3], w[5 * k + 4]);
        // equality residuals c (A d = -c)
        let x0 = st(0);
        for i in 0..3 {
            self.cons[i] = x0[i] - self.x0[i];
        }
        let xm = st(lay.m);
        for i in 0..3 {
            self.cons[3 + 3 * lay.m + i] = xm[i] - target[i];
        }
        self.grad.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..lay.m {
            let x = st(k);
            let u = inp(k);
            let kind = ocp.stage_kind(k);
            let (f, g);
            if derivs {
                let ce = ocp.cost().eval(&x, &u, kind, exact);
                cost += ce.value;
                for j in 0..5 {
                    self.grad[5 * k + j] += ce.grad[j];
                }
                let fd = xi_derivatives(dt, &x, &u, exact);
                let (gv, gj, gh) = aux_point_derivatives(dt, &x, &u, exact);
                f = fd.value;
                g = gv;
                self.stages[k] = StageEval {
                    cost: ce,
                    f_jac: fd.jac,
                    f_hess: fd.hess,
                    g_jac: gj,
                    g_hess: gh,
                };
            } else {
                cost += ocp.cost().value(&x, &u, kind);
                f = ocp.model().f(&x, &u);
                g = if (0.5 * dt * u[1]).abs() < 0.5 * PI {
                    aux_point_unchecked(dt, &x, &u)
                } else {
                    Vector2::new(f64::INFINITY, f64::INFINITY)
                };
            }
            let xn = st(k + 1);
            for i in 0..3 {
                self.cons[3 + 3 * k + i] = f[i] - xn[i];
            }
            let (u_row, d_row, g_row, x_row, e_row) = lay.stage_rows(k);
            if let Some(r) = u_row {
                let hs = [(2.0, b), (2.0, -b), (-2.0, b), (-2.0, -b)];
                for (i, (h1, h2)) in hs.iter().enumerate() {
                    self.cons[r + i] = h1 * u[0] + h2 * u[1] - ulim;
                }
            }
            self.cons[d_row] = u[1] - dmax;
            self.cons[d_row + 1] = -u[1] - dmax;
            for (i, (nrm, off)) in ws.normals().iter().zip(ws.offsets()).enumerate() {
                self.cons[g_row + i] = nrm.dot(&g) - off;
            }
            if k >= 1 {
                let p = x.xy();
                for (i, (nrm, off)) in ws.normals().iter().zip(ws.offsets()).enumerate() {
                    self.cons[x_row + i] = nrm.dot(&p) - off;
                }
                self.cons[e_row] = x[2] - target[2] - PI;
                self.cons[e_row + 1] = -(x[2] - target[2]) - PI;
            }
        }
        if !cost.is_finite() {
            return f64::INFINITY;
        }
        cost
    }

    /// Largest violation of the constraints at the current evaluation.
    fn violation(&self) -> f64 {
        let mut v: f64 = 0.0;
        for (i, c) in self.cons.iter().enumerate() {
            let e = if i < self.lay.n_eq {
                c.abs()
            } else {
                c.max(0.0)
            };
            v = v.max(e);
        }
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    }

    fn l1_infeasibility(&self, cons: &[f64]) -> f64 {
        let mut s = 0.0;
        for (i, c) in cons.iter().enumerate() {
            s += if i < self.lay.n_eq {
                c.abs()
            } else {
                c.max(0.0)
            };
        }
        s
    }

    /// Scaled KKT residual with the current multipliers: stationarity of the Lagrangian and
    /// complementarity of the inequalities.
    fn kkt_residual(&mut self) -> f64 {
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

    /// Write the variable entries of A (dynamics and g Jacobians) into the slots.
    fn fill_a_slots(&mut self) {
        let ws = self.ocp.workspace();
        for k in 0..self.lay.m {
            let se = &self.stages[k];
            let sl = &self.slots[k];
            for i in 0..3 {
                for j in 0..5 {
                    self.qp.a_slots[sl.dyn_jac + 5 * i + j] = se.f_jac[(i, j)];
                }
            }
            for (i, nrm) in ws.normals().iter().enumerate() {
                for j in 0..5 {
                    self.qp.a_slots[sl.g_rows + 5 * i + j] =
                        nrm[0] * se.g_jac[(0, j)] + nrm[1] * se.g_jac[(1, j)];
                }
            }
        }
    }

    /// Exact Hessian of the Lagrangian of stage `k` (cost plus multiplier-weighted curvature of
    /// the dynamics and of g).
    fn lagrangian_block(&self, k: usize, use_multipliers: bool) -> Matrix5<f64> {
        let se = &self.stages[k];
        let mut h = se.cost.hessian;
        if use_multipliers {
            for j in 0..2 {
                h += se.f_hess[j] * self.z[3 + 3 * k + j];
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
    fn assemble_band(&mut self, blocks: impl Fn(&Self, usize) -> Matrix5<f64>, mu: f64) {
        const W: usize = HESSIAN_BANDWIDTH + 1;
        self.band.iter_mut().for_each(|v| *v = 0.0);
        let m = self.lay.m;
        for k in 0..m {
            let h = blocks(self, k);
            for i in 0..5 {
                for j in 0..=i {
                    let (r, c) = (5 * k + i, 5 * k + j);
                    self.band[r * W + (r - c)] += h[(i, j)];
                }
            }
        }
        if mu > 0.0 {
            // x_0 and x_M rows: identity
            for i in 0..3 {
                self.band[i * W] += mu;
                let r = 5 * m + i;
                self.band[r * W] += mu;
            }
            // dynamics rows: v = (df_r/dz_k, -e_r on x_{k+1})
            for k in 0..m {
                let jac = self.stages[k].f_jac;
                for r in 0..3 {
                    let mut idx = [0usize; 6];
                    let mut val = [0.0f64; 6];
                    for j in 0..5 {
                        idx[j] = 5 * k + j;
                        val[j] = jac[(r, j)];
                    }
                    idx[5] = 5 * k + 5 + r;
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
            // inequality rows predicted active
            let pat = &self.qp.a_pat;
            for &row in &self.aug_rows {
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
    fn band_is_positive_definite(&mut self) -> bool {
        const W: usize = HESSIAN_BANDWIDTH + 1;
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

    /// Fill P, q, A, b of the normal QP at the current evaluation.
    fn fill_qp(&mut self, use_multipliers: bool) {
        const W: usize = HESSIAN_BANDWIDTH + 1;
        self.fill_a_slots();
        let mut mu = 0.0;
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
                    let zmax = self.z[self.lay.n_eq..]
                        .iter()
                        .fold(1.0_f64, |m, v| m.max(*v));
                    for row in self.lay.n_eq..self.lay.rows() {
                        if self.z[row] > ACTIVE_MULTIPLIER_REL * zmax {
                            self.aug_rows.push(row);
                        }
                    }
                }
                let mut scale: f64 = 1.0;
                for k in 0..self.lay.m {
                    scale = scale.max(self.lagrangian_block(k, use_multipliers).amax());
                }
                let mut ok = false;
                let mut trial = scale;
                for _ in 0..AUGMENTATION_ATTEMPTS {
                    self.assemble_band(|s, k| s.lagrangian_block(k, use_multipliers), trial);
                    if self.band_is_positive_definite() {
                        ok = true;
                        mu = trial;
                        break;
                    }
                    trial *= 100.0;
                }
                if !ok {
                    self.fallbacks_to_projection += 1;
                    self.assemble_band(
                        |s, k| project_psd(&s.lagrangian_block(k, use_multipliers)),
                        0.0,
                    );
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
                self.qp.q[5 * lay.m + i] += mu * self.cons[3 + 3 * lay.m + i];
            }
            for k in 0..lay.m {
                let jac = self.stages[k].f_jac;
                for r in 0..3 {
                    let c = self.cons[3 + 3 * k + r];
                    for j in 0..5 {
                        self.qp.q[5 * k + j] += mu * jac[(r, j)] * c;
                    }
                    self.qp.q[5 * k + 5 + r] -= mu * c;
                }
            }
            for &row in &self.aug_rows {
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

    /// `(∇J^T d, m(0), m(d))` with `m` the l1 infeasibility of the linearized constraints; the
    /// merit's directional derivative is `∇J^T d + rho (m(d) - m(0))`.
    fn linearized_decrease(&mut self) -> (f64, f64, f64) {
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
    fn merit_at_trial(&mut self) -> f64 {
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

/// Scatter slot values into CSC order.
fn scatter(pat: &Pattern, slots: &[f64], nz: &mut [f64]) {
    for (s, &v) in slots.iter().enumerate() {
        nz[pat.perm[s]] = v;
    }
}

/// Project a symmetric 5x5 block onto the PSD cone with a relative eigenvalue floor.
fn project_psd(h: &Matrix5<f64>) -> Matrix5<f64> {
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

fn clarabel_settings(s: &SqpSettings) -> DefaultSettings<f64> {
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
enum QpOutcome {
    Solved,
    Infeasible,
    Failed,
}

/// Copy the normal QP data (P, q, A, b of the base rows) into the elastic QP.
fn copy_into_elastic(qp: &Qp, eqp: &mut Qp) {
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

/// Solve a QP with Clarabel (building the solver on first use). Returns the outcome and the
/// number of interior-point iterations.
fn solve_qp(qp: &mut Qp) -> (QpOutcome, usize) {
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
            Ok(s) => qp.solver = Some(s),
            Err(_) => return (QpOutcome::Failed, 0),
        }
    }
    let Some(solver) = qp.solver.as_mut() else {
        return (QpOutcome::Failed, 0);
    };
    solver.solve();
    let it = solver.solution.iterations as usize;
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

fn qp_csc(pat: &mut Pattern, m: usize, n: usize, vals: &[f64]) -> CscMatrix<f64> {
    pat.csc(m, n, vals)
}
