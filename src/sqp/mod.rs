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
//! backtracking; `rho` grows to exceed the largest QP multiplier. The controller's converged
//! warm steps take full steps instead ([`crate::ControllerSettings::warm_full_steps`]), with
//! the backtracking only where the full step's merit is not finite. When a linearization is
//! inconsistent (Clarabel reports infeasibility), an elastic QP with l1-penalized slacks on the
//! linearized dynamics and g rows is solved instead; Clarabel's output is used as a step only
//! when its status is `Solved` (or `AlmostSolved`).
//!
//! # The QP of an iteration
//! Tried in this order, each taken only when it stands for the full QP:
//! 1. the active-set QP ([`SqpSettings::active_set_qp`]): the rows predicted active by the
//!    current multipliers as equalities, solved by Clarabel at its initial point (one
//!    factorization), taken if its solution is a KKT point of the full QP;
//! 2. the screened QP ([`SqpSettings::screen_qp`]): without the rows of g ∈ C, X and E, taken if
//!    every omitted row holds with a margin;
//! 3. the full QP, then the elastic QP if the full one is infeasible or fails.
//!
//! A shortcut whose rows (a subset of the full QP's) are infeasible proves the full QP
//! infeasible: the elastic QP is solved next. This is the case at rest near x*, where the
//! linearized nonholonomic model cannot reach x* exactly.
//!
//! # Termination
//! Converged when the scaled stationarity `||∇J + A^T z||_inf / max(1, ||∇J||_inf)` and the
//! complementarity are below [`SqpSettings::kkt_tolerance`] and the constraint violation is below
//! [`SqpSettings::feasibility_tolerance`]. Otherwise the status says why it stopped. A warm
//! run whose iterate meets the KKT tolerance but misses the feasibility one by at most 1e-6
//! (along the loops of Section VI: the second-order defects of the dynamics its last full step
//! left) first tries the feasibility correction: the inputs rolled out and the terminal inputs
//! put back on `x*`, taken if the corrected iterate passes both tests with the same multipliers
//! (then one QP fewer, [`SqpReport::feasibility_corrected`]), else undone exactly (the same
//! iterates follow).
//!
//! # Allocation
//! All buffers and the four Clarabel solvers (full, elastic, screened and active-set) are
//! created once per problem shape; each iteration refills them with `update_P/q/A/b` (presolve off, structural zeros
//! kept), so a solve does not allocate in the SQP loop.

mod constraints;
mod correction;
mod hessian;
mod layout;
mod merit;
mod qp;

use self::constraints::StageEval;
use self::hessian::HESSIAN_BANDWIDTH;
pub use self::hessian::INERTIA_CORRECTION_AFTER;
use self::layout::Layout;
use self::qp::{
    attach_deadline, clarabel_settings, copy_into_elastic, prebuild, solve_qp, ActiveSet, Qp,
    QpDeadline, QpOutcome, Screened, StageSlots, ACTIVE_SET_RESIDUAL,
};
use crate::cost::CostEval;
use crate::model::{Input, State};
use crate::ocp::Ocp;
use crate::sets::aux_point_defined;
use clarabel::solver::SolverStatus;
use nalgebra::{Matrix2x5, Matrix3, Matrix3x5, Matrix5, Vector2, Vector3, Vector5};
use std::time::{Duration, Instant};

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
    /// Cholesky factorization, at up to 3 weights `mu`); the penalty of the rows of g ∈ C, X and
    /// E predicted active is added too, and that of the rows of U and D predicted active only at
    /// a weight where the Hessian is not positive definite without it (a row's penalty vanishes
    /// only where the row is active at the QP's solution: a row predicted active that leaves
    /// biases the step). Where no weight works, the iteration falls back to the blockwise
    /// projection, and a warm run (one started from the previous solve's multipliers) that
    /// needs the fallback more than [`INERTIA_CORRECTION_AFTER`] times shifts the exact Hessian
    /// by `delta I` instead and takes those steps with the merit line search.
    ExactAugmented,
}

/// Relative rounding noise of the merit function tolerated by the Armijo test (without it, a
/// step that only repairs a constraint violation of ~1e-9 at a converged point is rejected).
pub(crate) const MERIT_ROUNDOFF: f64 = 1e-14;

/// A QP multiplier above this fraction of the largest one marks its row as predicted active.
pub(crate) const ACTIVE_MULTIPLIER_REL: f64 = 1e-6;

/// Smallest slack (in the units of the row: m for g ∈ C and X, rad for E) of every omitted row
/// at the solution of the screened QP for it to stand for the full QP.
pub const SCREEN_MARGIN: f64 = 1e-6;

/// Clarabel iteration cap of the screened QP (at most [`SqpSettings::qp_max_iterations`]). The
/// screened QP is a shortcut: one that has not converged by then is dropped for the full QP.
/// Along the Section VI loops it converges in 7-15 iterations; under state noise of 1e-2 some
/// screened QPs ran to the full cap of 200 before the full QP (a 16 ms warm step at N = 5, 2.7
/// ms with this cap, the same results).
pub(crate) const SCREENED_MAX_ITERATIONS: u32 = 50;

/// Smallest ratio of the extreme eigenvalues of the 3x3 normal equations of
/// [`WarmMultipliers::Estimated`] (below it the fit of the terminal multipliers is left out: zero
/// multipliers instead).
const MULTIPLIER_FIT_CONDITION: f64 = 1e-12;

/// Iteration cap of the 3x3 eigenvalue solve of that test (it converges in a few).
const MULTIPLIER_FIT_EIGEN_ITERATIONS: usize = 50;

/// Clarabel iteration cap of the full QP in a warm solve (one started from warm multipliers;
/// at most [`SqpSettings::qp_max_iterations`]): a full QP not converged by then counts as
/// failed and the elastic QP is solved instead. Near-infeasible linearizations run to any cap
/// without a verdict: along 40 seeded loops of a robot driving to a target on a vertex of C
/// and parking there under measured offsets of 1e-9 (N = 3, 120 steps each), 356 of 11,334
/// warm full QPs ran to the cap of 200 (`MaxIterations` or `AlmostPrimalInfeasible`, 3-5 ms
/// each) and 8 converged after more than 50 iterations; with this cap 375 are cut, and 8 of
/// the 10,921 that converge need 40-50 iterations. Along the Section VI loops the warm steps
/// reach the full QP 5 times (sigma = 1e-2, each under 30 iterations; never noise-free or at
/// sigma <= 1e-3): the closed loops are the same. The cold multistart keeps
/// [`SqpSettings::qp_max_iterations`].
pub const WARM_QP_MAX_ITERATIONS: u32 = 50;

/// How many times the active-set QP's active set is updated (rows with negative multipliers
/// out, violated rows in) before the screened QP is solved instead. Each update is one more
/// Clarabel solve at its initial point (one factorization), so ten cost about one
/// interior-point QP (10-12 factorizations). Along the Section VI loops, 3 updates left warm
/// steps where the active set changes by more to the interior-point QP (N = 5: p99 396 µs,
/// max under sigma = 1e-3 noise 3.1 ms; with 10: 329 µs and 2.0 ms, the same closed loops and
/// the same cold multistart, 0.3 % fewer instructions).
pub(crate) const ACTIVE_SET_UPDATES: usize = 10;

/// Largest iteration cap ([`SqpSettings::max_iterations`], and the caps of
/// [`crate::ControllerSettings`]: `multistart_iterations`, `multistart_perturbation_iterations`,
/// `warm_max_iterations`).
pub const MAX_ITERATIONS: usize = 100_000;

/// A full-step run (the controller's warm solves, [`crate::ControllerSettings::warm_full_steps`])
/// has stalled when its QP step moves no variable by more than this multiple of machine
/// epsilon times the variable's own magnitude (at least 1): the iterate no longer changes, so
/// the run stops ([`SqpStatus::NumericalFailure`]) instead of taking zero steps to the iteration
/// cap (the line search of the other runs rejects such a step). The QP's accuracy floor then
/// leaves the KKT residual just above [`SqpSettings::kkt_tolerance`] (1.0e-8 … 2.7e-5) or the
/// violation just above [`SqpSettings::feasibility_tolerance`] (from a start outside C by nearly
/// that much: the fixed start rows violated by 1.1e-9, steps of 2e-16 … 9e-16 for 8
/// iterations). Along 20 seeded loops of a robot driving to a target on a vertex of C and
/// parking there under measured offsets of 1e-9 (120 steps each), 43 / 63 / 74 runs stall at
/// N = 1 / 3 / 5; without the stop, at N = 3, 269 instead of 226 warm steps end at the iteration
/// cap and 3 more converge (the multipliers still change in zero steps). Never along the
/// Section VI loops, noise-free or under noise.
pub const STALLED_STEP: f64 = 64.0 * f64::EPSILON;

/// How many times the augmentation weight `mu` is raised (x100) before falling back.
pub(crate) const AUGMENTATION_ATTEMPTS: usize = 3;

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
    /// The budget is checked before every SQP iteration and before each QP of an iteration (the
    /// full QP after a missed shortcut, the elastic QP after a failed full QP), between the
    /// active-set updates, and at every interior-point iteration of a QP (Clarabel's
    /// termination callback): a step overruns it by at most one interior-point iteration or
    /// active-set solve, the line search of that SQP iteration (usually one or two merit
    /// evaluations) or the feasibility correction of a warm run (up to three rollouts, two
    /// Jacobians of the terminal steps, one first-order evaluation and two KKT residuals)
    /// followed, where it is undone, by that iteration's QP (up to one interior-point iteration
    /// or active-set solve), the rollouts of the candidates and the terminal repairs (of the
    /// shift and of the cut-off iterate: at most twice `TERMINAL_CORRECTIONS` = 3 Gauss–Newton
    /// steps with their rollouts each) and, where a waiting candidate is applied without any
    /// SQP step, the prompt guesses (the maneuvers from the measured state and at most 19
    /// rollouts, see [`crate::Controller`]). Must be at least 1 ns.
    pub time_budget: Option<Duration>,
    /// Hessian approximation.
    pub hessian: HessianMode,
    /// Clarabel iteration cap per QP solve (the full QP of a warm solve, one started from warm
    /// multipliers, stops at [`WARM_QP_MAX_ITERATIONS`] if that is lower, and the elastic QP
    /// is solved instead; a warm QP that ends `AlmostSolved` is solved once more, accurately,
    /// with the same cap).
    pub qp_max_iterations: u32,
    /// Clarabel gap and feasibility tolerances.
    pub qp_tolerance: f64,
    /// Armijo constant of the line search (the cold solves'; the controller's converged warm
    /// steps take full steps, [`crate::ControllerSettings::warm_full_steps`]).
    pub armijo: f64,
    /// Smallest step length before the line search gives up.
    pub min_step: f64,
    /// Weight of the l1 slacks of the elastic QP.
    pub elastic_weight: f64,
    /// Try the screened QP first (default true): the QP without the rows of g ∈ C, X and E,
    /// whose solution is taken only if every omitted linearized row holds at it with slack of
    /// at least [`SCREEN_MARGIN`] (it then solves the full QP, by convexity); otherwise, or if
    /// a row predicted active is omitted, the full QP is solved. Half the rows of the KKT
    /// system, about half the time per QP along the closed loops of Section VI. Off while
    /// [`FaultInjection`] injects faults (so their count is that of the full QPs).
    pub screen_qp: bool,
    /// Try the active-set QP first (default true; only with `screen_qp`): the screened QP with
    /// the rows predicted active (positive multiplier, as for the augmentation) as equalities and
    /// the other inequality rows dropped, which Clarabel solves at its initial point (one
    /// factorization) instead of by interior-point iterations. Its solution is taken only if it
    /// satisfies the KKT conditions of the full QP: every active row's multiplier nonnegative and
    /// every other linearized row of the full QP satisfied. It is then the full QP's solution (a
    /// convex QP's KKT point is its minimizer); otherwise the screened QP is tried. Along smooth
    /// closed loops the active set changes rarely from one QP to the next.
    pub active_set_qp: bool,
    /// Print one line per SQP iteration to stderr (cost, violation, KKT residual, step length,
    /// merit parameter). Default false.
    pub verbose: bool,
    /// Fault injection, for robustness tests only (off by default; never needed in a
    /// controller).
    pub faults: FaultInjection,
}

/// Fault injection into the SQP, for robustness tests of the certified fallback: the default
/// injects nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultInjection {
    /// When `k > 0`, every `k`-th QP of a solve (counted from 1, normal and elastic QPs alike)
    /// is reported as failed without calling Clarabel, as if the QP solver had broken down.
    /// `0` (the default) never injects a failure.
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
            faults: FaultInjection::default(),
            screen_qp: true,
            active_set_qp: true,
            verbose: false,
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
    /// Those of the previous solve as they are, for a solve that goes on from the previous
    /// solve's iterate (pass its [`SqpSolver::inputs`] and [`SqpSolver::states`]; same OCP, same
    /// stage indices): the merit parameter and the count of failed Hessian augmentations (which
    /// triggers the inertia correction) carry over too, so a run cut off by its cap and resumed
    /// is one run in two parts. The controller resumes so where the robot waits.
    Kept,
    /// Estimated at the initial point, for a start that is no shift of the previous solve (the
    /// controller's near-target prediction): the dynamics multipliers that fit the stationarity
    /// of the Lagrangian in the inputs best (least squares, the states' stationarity met
    /// exactly), every inequality multiplier zero. Without a usable estimate, zero.
    Estimated,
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
    /// The QP solver failed numerically, the line search found no descent, or (full steps
    /// only) the QP step is at rounding level ([`STALLED_STEP`]).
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
    /// Iterations whose step came from the active-set QP ([`SqpSettings::active_set_qp`]).
    pub active_set_qps: usize,
    /// Clarabel solves of the active-set QP (one factorization each): its first solve in every
    /// iteration that tries it, and every update of its active set.
    pub active_set_solves: usize,
    /// Whether the run converged by the feasibility correction (a warm run whose iterate met
    /// the KKT tolerance and missed only the feasibility tolerance: its inputs rolled out and
    /// its terminal inputs put back on `x*`, without one more QP; see the module docs).
    pub feasibility_corrected: bool,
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
            active_set_qps: 0,
            active_set_solves: 0,
            feasibility_corrected: false,
            kkt_residual: f64::INFINITY,
            max_violation,
            cost,
            solve_time: Duration::ZERO,
        }
    }
}

/// The SQP solver for one OCP shape (horizon, workspace size). Create once, solve many times.
pub struct SqpSolver {
    ocp: Ocp,
    settings: SqpSettings,
    lay: Layout,
    slots: Vec<StageSlots>,
    qp: Qp,
    eqp: Qp,
    /// The screened QP (see [`SqpSettings::screen_qp`]).
    screened: Screened,
    /// The active-set QP (see [`SqpSettings::active_set_qp`]).
    active_qp: ActiveSet,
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
    /// How often the augmentation failed in the current solve (see
    /// [`hessian::INERTIA_CORRECTION_AFTER`]).
    augmentation_failures: usize,
    /// Whether the current solve corrects the inertia after repeated augmentation failures
    /// (warm runs).
    inertia_correction: bool,
    /// Whether the current iteration's QP Hessian is the inertia-corrected one (its step then
    /// takes the line search).
    inertia_corrected: bool,
    /// Slot range of every inequality row in the constraint pattern (entries are contiguous).
    ineq_slots: Vec<(usize, usize)>,
    /// Inequality rows predicted active (positive multiplier): their penalty is in the QP
    /// Hessian (that of the rows of U and D only with `aug_ineq`).
    aug_rows: Vec<usize>,
    /// Whether the penalty of the QP Hessian includes the rows of U and D in `aug_rows` (only at
    /// a weight where it is not positive definite without them; the rows of g ∈ C, X and E in
    /// `aug_rows`, the ones outside the screened QP, always are, see [`SqpSolver::augment`]).
    /// Meaningful only while `mu > 0`.
    aug_ineq: bool,
    /// The penalty weight used in the last QP (0 if none).
    mu: f64,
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
    /// Whether a QP proved infeasible by a shortcut is followed by the elastic QP (see
    /// [`SqpSolver::set_elastic_after_shortcut`]).
    elastic_after_shortcut: bool,
    /// Whether a warm solve takes its QP steps in full ([`SqpSolver::set_full_warm_steps`]).
    full_warm_steps: bool,
    /// The deadline of every QP's interior-point iterations: the end of the time budget of the
    /// current solve or the step's deadline, whichever comes first.
    qp_deadline: QpDeadline,
    /// Local minima of other multistart runs (each `N + 4` inputs, concatenated) and the radius
    /// per input component within which a solve stops as their duplicate (see
    /// [`SqpSolver::set_known_minima`]).
    known_minima: Vec<Input>,
    known_radius: [f64; 2],
    /// Whether the last solve stopped near a known minimum.
    stopped_as_duplicate: bool,
    /// The index in the screened (and the active-set) QP of the first row of U of every stage
    /// `k < N`; the screened QP keeps the four rows of U in order.
    u_rows: Vec<usize>,
    /// Steps the last solve took (iterations whose QP was solved and whose line search ended;
    /// a QP cut off by the time budget counts as an iteration, not as a step).
    steps: usize,
    /// The cost at the iterate, if the line search's full step already evaluated it with
    /// derivatives (see [`SqpSolver::full_step_evaluated`]): the next iteration's evaluation.
    evaluated: Option<f64>,
    /// Scratch of the feasibility correction ([`correction`]): the corrected inputs, their
    /// rollout, the iterate before it and that iterate's evaluation (constraint values,
    /// gradient, stage derivatives) while the corrected one is tested.
    corr_inputs: Vec<Input>,
    corr_states: Vec<State>,
    w_saved: Vec<f64>,
    corr_cons: Vec<f64>,
    corr_grad: Vec<f64>,
    corr_stages: Vec<StageEval>,
    /// Whether warm runs try the feasibility correction (see
    /// [`SqpSolver::set_feasibility_correction`]).
    feasibility_correction: bool,
}

/// Which QP gave the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum QpUsed {
    /// The full QP.
    Normal,
    /// The elastic QP (the full one was infeasible or failed).
    Elastic,
    /// The screened QP, standing for the full one.
    Screened,
    /// The active-set QP, standing for the full one.
    ActiveSet,
}

/// What [`SqpSolver::check_active_set`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ActiveSetCheck {
    /// The solution is a KKT point of the full QP.
    Kkt,
    /// Not yet: the active set was updated.
    Update,
    /// Not a KKT point, and no update of the active set within the screened rows helps.
    Fail,
}

/// What a QP shortcut (the active-set or the screened QP) found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shortcut {
    /// Its solution solves the full QP.
    Taken,
    /// It does not stand for the full QP: the next QP is solved.
    Missed,
    /// Its rows (a subset of the full QP's) are infeasible, hence the full QP's too.
    Infeasible,
}

/// The fault injection of [`FaultInjection::qp_failure_period`]: counts the QPs of a solve.
struct FaultCounter {
    period: usize,
    count: usize,
}

impl FaultCounter {
    fn new(period: usize) -> Self {
        Self { period, count: 0 }
    }
    /// Whether the next QP is reported as failed.
    fn next_fails(&mut self) -> bool {
        self.count += 1;
        self.period > 0 && self.count.is_multiple_of(self.period)
    }
}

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
        // the screened QP keeps the equality rows and the rows of U and D
        let mut input_rows = vec![false; lay.rows()];
        for k in 0..lay.m {
            let (u_row, d_row, _, _, _) = lay.stage_rows(k);
            if let Some(r) = u_row {
                input_rows[r..r + 4].iter_mut().for_each(|v| *v = true);
            }
            input_rows[d_row..d_row + 2]
                .iter_mut()
                .for_each(|v| *v = true);
        }
        let mut screened = Screened::new(&qp, lay.n_eq, |r| input_rows[r]);
        // a shortcut: if it needs many interior-point iterations, the full QP is solved instead
        screened.qp.settings.max_iter = screened.qp.settings.max_iter.min(SCREENED_MAX_ITERATIONS);
        let mut active_qp = ActiveSet::new(&screened, lay.n_eq);
        let u_rows = (0..lay.m)
            .filter_map(|k| lay.stage_rows(k).0)
            .map(|u0| {
                let i0 = screened.rows.partition_point(|&r| r < u0);
                debug_assert!((0..4).all(|j| screened.rows[i0 + j] == u0 + j));
                i0
            })
            .collect();
        let (mut qp, mut eqp) = (qp, eqp);
        let qp_deadline = QpDeadline::new();
        qp.cappable();
        for q in [&mut qp, &mut eqp, &mut screened.qp, &mut active_qp.qp] {
            prebuild(q);
            attach_deadline(q, &qp_deadline);
        }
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
            screened,
            active_qp,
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
            augmentation_failures: 0,
            inertia_correction: false,
            inertia_corrected: false,
            ineq_slots,
            aug_rows: Vec::with_capacity(rows),
            aug_ineq: false,
            mu: 0.0,
            deadline: None,
            elastic_after_shortcut: true,
            full_warm_steps: false,
            qp_deadline,
            known_minima: Vec::new(),
            known_radius: [0.0; 2],
            stopped_as_duplicate: false,
            u_rows,
            steps: 0,
            evaluated: None,
            corr_inputs: vec![Input::zeros(); m],
            corr_states: vec![State::zeros(); m + 1],
            w_saved: vec![0.0; lay.n],
            corr_cons: vec![0.0; rows],
            corr_grad: vec![0.0; lay.n],
            corr_stages: vec![zero_eval; m],
            feasibility_correction: true,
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
        self.screened.qp.settings = s.clone();
        // the screened QP keeps its own cap (as in `new`)
        self.screened.qp.settings.max_iter = s.max_iter.min(SCREENED_MAX_ITERATIONS);
        self.eqp.settings = s;
        for qp in [&mut self.qp, &mut self.eqp, &mut self.screened.qp] {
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

    /// Whether a QP that a shortcut proves infeasible is followed by the elastic QP (default
    /// true). The controller's real-time mode turns it off: its one QP is then the shortcut, and
    /// the step applies the certified candidate (an elastic step is a repair, not a certified
    /// result, and near x* at N = 10 it cost 25 interior-point iterations per step).
    pub(crate) fn set_elastic_after_shortcut(&mut self, on: bool) {
        self.elastic_after_shortcut = on;
    }

    /// Whether a warm solve (one started from warm multipliers) takes every QP step in full, as
    /// a fixed-step SQP does (acados' default), instead of backtracking on the l1 merit function
    /// (default false; the line search still runs where the full step's merit is not finite).
    /// The controller turns it on for its converged warm steps, whose result is applied only
    /// if certified ([`crate::ControllerSettings::warm_full_steps`]).
    pub(crate) fn set_full_warm_steps(&mut self, on: bool) {
        self.full_warm_steps = on;
    }

    /// Whether a warm run (one with warm multipliers) may end with the feasibility correction
    /// instead of one more QP (default true; see [`correction`]). Off only to compare against
    /// the runs without it.
    #[cfg(test)]
    pub(crate) fn set_feasibility_correction(&mut self, on: bool) {
        self.feasibility_correction = on;
    }

    /// Stop a solve (unfinished, [`SqpStatus::IterationLimit`]) as soon as its inputs lie within
    /// `radius` (per input component, at every step) of one of `minima` (each `N + 4` inputs,
    /// concatenated): the multistart's duplicate test. An empty `minima` turns it off.
    pub(crate) fn set_known_minima(&mut self, minima: &[Input], radius: [f64; 2]) {
        self.known_minima.clear();
        self.known_minima.extend_from_slice(minima);
        self.known_radius = radius;
    }

    /// Whether the last solve stopped near a known minimum ([`SqpSolver::set_known_minima`]).
    pub(crate) fn stopped_as_duplicate(&self) -> bool {
        self.stopped_as_duplicate
    }

    /// Steps the last solve took: 0 if its iterate is its start.
    pub(crate) fn steps(&self) -> usize {
        self.steps
    }

    /// Whether the predicted-active row `row` (of `aug_rows`) is in the penalty of the last QP
    /// Hessian: the rows outside the screened QP (g ∈ C, X, E) always, those of U and D only
    /// with `aug_ineq` (see [`SqpSolver::augment`]).
    fn aug_row_penalized(&self, row: usize) -> bool {
        self.aug_ineq || !self.screened.kept[row]
    }

    /// The l1 norm of the last multipliers of the rows a rollout can violate (the terminal
    /// equality and the inequalities; the rollout meets the dynamics): to first order the cost a
    /// sequence can gain per unit of its rollout's largest violation.
    pub(crate) fn rollout_multiplier_l1(&self) -> f64 {
        let t = self.lay.terminal_row();
        let terminal: f64 = self.z[t..t + 3].iter().map(|v| v.abs()).sum();
        let inequalities: f64 = self.z[self.lay.n_eq..self.lay.rows()]
            .iter()
            .map(|v| v.abs())
            .sum();
        terminal + inequalities
    }

    /// Whether the current iterate's inputs lie within the radius of a known minimum.
    fn near_known_minimum(&self) -> bool {
        let m = self.lay.m;
        let [r1, r2] = self.known_radius;
        self.known_minima.chunks_exact(m).any(|min| {
            min.iter().enumerate().all(|(k, u)| {
                let ui = self.lay.u(k);
                (self.w[ui] - u[0]).abs() <= r1 && (self.w[ui + 1] - u[1]).abs() <= r2
            })
        })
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
                self.z_shift[lay.dyn_row(k) + i] = self.z[lay.dyn_row(k + 1) + i];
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
        let t = lay.terminal_row();
        for i in 0..3 {
            self.z_shift[t + i] = self.z[t + i];
        }
    }

    /// [`WarmMultipliers::Estimated`] at the evaluated iterate: with `z_k` the multipliers of
    /// the dynamics rows `f(x_k, u_k) - x_{k+1}`, the stationarity of the Lagrangian in
    /// `x_1 ... x_{M-1}` is the backward recursion `z_{k-1} = ∇_{x_k} J + A_k' z_k`, so every
    /// `z_k` is affine in `z_{M-1}`; `z_{M-1}` minimizes the residual of the stationarity in the
    /// inputs, `sum_k |∇_{u_k} J + B_k' z_k|^2` (3x3 normal equations). The start and terminal
    /// rows follow from the stationarity in `x_0` and `x_M`; inequality multipliers are zero.
    /// False (and `z` zero) if the normal equations are singular to within
    /// [`MULTIPLIER_FIT_CONDITION`] or anything is not finite.
    fn estimate_multipliers(&mut self) -> bool {
        let lay = &self.lay;
        let m = lay.m;
        let grad_x = |k: usize| {
            let i = lay.x(k);
            Vector3::new(self.grad[i], self.grad[i + 1], self.grad[i + 2])
        };
        let grad_u = |k: usize| {
            let i = lay.u(k);
            Vector2::new(self.grad[i], self.grad[i + 1])
        };
        // z_k = c_k + P_k z_{M-1}
        let (mut c, mut p) = (Vector3::zeros(), Matrix3::identity());
        let (mut normal, mut rhs) = (Matrix3::zeros(), Vector3::zeros());
        for k in (0..m).rev() {
            let jac = &self.stages[k].f_jac;
            let a = jac.fixed_view::<3, 3>(0, 0);
            let b = jac.fixed_view::<3, 2>(0, 3);
            let bp = b.transpose() * p;
            normal += bp.transpose() * bp;
            rhs -= bp.transpose() * (grad_u(k) + b.transpose() * c);
            if k >= 1 {
                c = grad_x(k) + a.transpose() * c;
                p = a.transpose() * p;
            }
        }
        self.z.iter_mut().for_each(|v| *v = 0.0);
        // at rest the lateral row is unobservable from the inputs (its coupling is of the order
        // of the headings): no estimate from a nearly singular fit
        if !(normal.iter().chain(rhs.iter()).all(|v| v.is_finite())) {
            return false;
        }
        let Some(eig) = normal.try_symmetric_eigen(f64::EPSILON, MULTIPLIER_FIT_EIGEN_ITERATIONS)
        else {
            return false;
        };
        let (lo, hi) = (eig.eigenvalues.min(), eig.eigenvalues.max());
        if lo.is_nan() || hi.is_nan() || lo <= MULTIPLIER_FIT_CONDITION * hi {
            return false;
        }
        let Some(last) = normal.cholesky().map(|ch| ch.solve(&rhs)) else {
            return false;
        };
        let mut zk = last;
        for k in (0..m).rev() {
            let r = lay.dyn_row(k);
            self.z[r..r + 3].copy_from_slice(zk.as_slice());
            let a = self.stages[k].f_jac.fixed_view::<3, 3>(0, 0);
            if k >= 1 {
                zk = grad_x(k) + a.transpose() * zk;
            } else {
                // stationarity in x_0: its start rows
                let z0 = -(grad_x(0) + a.transpose() * zk);
                self.z[0..3].copy_from_slice(z0.as_slice());
            }
        }
        let t = lay.terminal_row();
        self.z[t..t + 3].copy_from_slice(last.as_slice());
        if self.z.iter().all(|v| v.is_finite()) {
            true
        } else {
            self.z.iter_mut().for_each(|v| *v = 0.0);
            false
        }
    }

    /// [`SqpSolver::solve`] with an iteration cap that overrides
    /// [`SqpSettings::max_iterations`] for this call (if smaller), and the initial multipliers
    /// (for a warm start from a shifted sequence; without a previous solve they are zero). A
    /// solve with warm multipliers caps its full QPs at [`WARM_QP_MAX_ITERATIONS`]
    /// interior-point iterations.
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
    ///
    /// The recipe: set up the iterate ([`SqpSolver::start_iterate`]); then, until a stopping
    /// test holds, evaluate, solve the QP (falling back to the elastic QP), take its step and
    /// multipliers, update the merit parameter and line-search the step.
    pub(crate) fn run(
        &mut self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
        max_iterations: usize,
        multipliers: WarmMultipliers,
    ) -> SqpReport {
        let max_iterations = max_iterations.min(self.settings.max_iterations).max(1);
        let start = Instant::now();
        let end = self.settings.time_budget.and_then(|b| start.checked_add(b));
        self.qp_deadline.set(match (end, self.deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        });
        let warm_multipliers = self.start_iterate(x0, inputs, states, multipliers);
        let mut report = SqpReport {
            status: SqpStatus::IterationLimit,
            iterations: 0,
            qp_iterations: 0,
            elastic_qps: 0,
            active_set_qps: 0,
            active_set_solves: 0,
            feasibility_corrected: false,
            kkt_residual: f64::INFINITY,
            max_violation: f64::INFINITY,
            cost: f64::INFINITY,
            solve_time: Duration::ZERO,
        };
        let exact = self.exact_hessian();
        // a resumed run goes on counting (see `WarmMultipliers::Kept`)
        if !(warm_multipliers && multipliers == WarmMultipliers::Kept) {
            self.augmentation_failures = 0;
        }
        self.inertia_correction = warm_multipliers;
        self.stopped_as_duplicate = false;
        self.steps = 0;
        self.evaluated = None;
        let mut faults = FaultCounter::new(self.settings.faults.qp_failure_period);
        let mut have_multipliers = warm_multipliers;
        let full_steps = self.full_warm_steps && warm_multipliers;
        // a warm run's full and elastic QPs ending `AlmostSolved` are solved again accurately
        // (see `ACCURATE_REGULARIZATION`: at a wall their unrefined solutions were too coarse
        // for the certificate; in the cold multistart the retry did harm)
        self.qp.accurate_retry = warm_multipliers;
        self.eqp.accurate_retry = warm_multipliers;
        self.qp.set_iteration_cap(if warm_multipliers {
            WARM_QP_MAX_ITERATIONS
        } else {
            u32::MAX
        });
        loop {
            let cost = match self.evaluated.take() {
                Some(cost) => cost,
                None => self.evaluate(true, exact),
            };
            if report.iterations == 0
                && multipliers == WarmMultipliers::Estimated
                && !self.estimate_multipliers()
            {
                // no estimate: the start's multipliers stay zero (the run stays a warm one)
                have_multipliers = false;
            }
            let viol = self.violation();
            report.cost = cost;
            report.max_violation = viol;
            report.kkt_residual = if have_multipliers {
                self.kkt_residual()
            } else {
                f64::INFINITY
            };
            if let Some(status) = self.stop(&report, max_iterations, start) {
                report.status = status;
                break;
            }
            // a warm iterate stationary to tolerance that misses only the feasibility tolerance
            // (by the defects of the last step): the correction instead of one more QP
            if warm_multipliers
                && self.feasibility_correction
                && report.iterations > 0
                && report.kkt_residual <= self.settings.kkt_tolerance
                && viol <= correction::CORRECTION_MAX_VIOLATION
            {
                if let Some(c) = self.correct_feasibility() {
                    report.cost = c.cost;
                    report.max_violation = c.max_violation;
                    report.kkt_residual = c.kkt_residual;
                    report.feasibility_corrected = true;
                    report.status = SqpStatus::Converged;
                    break;
                }
            }
            if report.iterations > 0 && self.near_known_minimum() {
                // a duplicate of a minimum found before: the run stops unfinished (the report
                // is that of the iterate it stops at)
                self.stopped_as_duplicate = true;
                report.status = SqpStatus::IterationLimit;
                break;
            }
            // QP subproblem (the elastic QP if the normal one fails)
            self.fill_qp(exact && have_multipliers);
            report.iterations += 1;
            let used =
                match self.solve_subproblem(&mut report, &mut faults, have_multipliers, start) {
                    Ok(used) => used,
                    Err(status) => {
                        report.status = status;
                        break;
                    }
                };
            let elastic = used == QpUsed::Elastic;
            let zmax = self.take_qp_solution(used);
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
            if full_steps && self.step_stalled() {
                report.status = SqpStatus::NumericalFailure;
                break;
            }
            self.update_merit_parameter(zmax, elastic);
            // an inertia-corrected step is not a Newton step: it backtracks on the merit
            let full_step = full_steps && !self.inertia_corrected;
            let Some((alpha, dphi)) = self.line_search(cost, full_step) else {
                report.status = SqpStatus::NumericalFailure;
                break;
            };
            if self.settings.verbose {
                eprintln!(
                    "sqp it {:3} cost {:.12e} viol {:.2e} kkt {:.2e} alpha {:.2e} dphi {:.2e} rho {:.1e} mu {:.1e} elastic {} |d| {:.2e}",
                    report.iterations, cost, viol, kkt, alpha, dphi, self.rho, self.mu, elastic,
                    self.d.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                );
            }
            self.w.copy_from_slice(&self.w_trial);
            self.steps += 1;
        }
        // (a resumed run's change of its kept multipliers is no correction of shifted ones)
        self.have_z_corr = warm_multipliers
            && !matches!(
                multipliers,
                WarmMultipliers::Kept | WarmMultipliers::Estimated
            )
            && report.status == SqpStatus::Converged;
        if self.have_z_corr {
            for i in 0..self.lay.rows() {
                self.z_corr[i] = self.z[i] - self.z_shift[i];
            }
        }
        self.export_iterate();
        report.solve_time = start.elapsed();
        report
    }

    /// Whether the stage Hessians are exact (every [`HessianMode`] but Gauss–Newton).
    fn exact_hessian(&self) -> bool {
        self.settings.hessian != HessianMode::GaussNewton
    }

    /// Whether the QP step `d` is at the rounding level of the iterate, every variable on its
    /// own scale ([`STALLED_STEP`]).
    fn step_stalled(&self) -> bool {
        self.d
            .iter()
            .zip(&self.w)
            .all(|(d, w)| d.abs() <= STALLED_STEP * w.abs().max(1.0))
    }

    /// Set up the iterate of a solve: the given nodes (or the rollout of `inputs`), `x_0` and
    /// `x_M` at their fixed values, and the initial multipliers (the previous solve's, shifted,
    /// for a warm start: the exact Hessian of the Lagrangian from the first iteration). Returns
    /// whether warm multipliers are used.
    fn start_iterate(
        &mut self,
        x0: &State,
        inputs: &[Input],
        states: Option<&[State]>,
        multipliers: WarmMultipliers,
    ) -> bool {
        let estimated = multipliers == WarmMultipliers::Estimated;
        let warm_multipliers =
            multipliers != WarmMultipliers::Zero && (self.have_solved || estimated);
        if warm_multipliers && !estimated {
            if multipliers == WarmMultipliers::Kept {
                self.z_shift.copy_from_slice(&self.z);
            } else {
                self.shift_multipliers();
            }
        }
        let m = self.lay.m;
        self.x0 = *x0;
        let model = *self.ocp.model();
        let mut x = *x0;
        for k in 0..m {
            let xk = match (k, states) {
                (0, _) => *x0,
                (_, Some(s)) => s[k],
                (_, None) => x,
            };
            let (xi, ui) = (self.lay.x(k), self.lay.u(k));
            self.w[xi..xi + 3].copy_from_slice(xk.as_slice());
            self.w[ui..ui + 2].copy_from_slice(inputs[k].as_slice());
            x = model.f(&xk, &inputs[k]);
        }
        let xm = self.lay.x(m);
        self.w[xm..xm + 3].copy_from_slice(self.ocp.target().as_slice());
        if estimated {
            // set by `estimate_multipliers` once the initial point is evaluated
            self.z.iter_mut().for_each(|v| *v = 0.0);
        } else if warm_multipliers {
            self.z.copy_from_slice(&self.z_shift);
            if self.have_z_corr && multipliers == WarmMultipliers::Predicted {
                for (z, c) in self.z.iter_mut().zip(&self.z_corr) {
                    *z += c;
                }
            }
        } else {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        if !(warm_multipliers && multipliers == WarmMultipliers::Kept) {
            self.rho = 1.0;
        }
        self.have_solved = true;
        warm_multipliers
    }

    /// The stopping tests before a QP: converged, iteration cap, time budget or deadline.
    fn stop(&self, report: &SqpReport, max_iterations: usize, start: Instant) -> Option<SqpStatus> {
        if report.kkt_residual <= self.settings.kkt_tolerance
            && report.max_violation <= self.settings.feasibility_tolerance
        {
            return Some(SqpStatus::Converged);
        }
        if report.iterations >= max_iterations {
            return Some(SqpStatus::IterationLimit);
        }
        if self.out_of_time(start) {
            return Some(SqpStatus::TimeLimit);
        }
        None
    }

    /// Whether the solve begun at `start` has used up its time budget or passed the deadline.
    fn out_of_time(&self, start: Instant) -> bool {
        let over_budget = self
            .settings
            .time_budget
            .is_some_and(|b| start.elapsed() >= b);
        over_budget || self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// Solve the filled QP: the screened QP if it stands for the full one, else the full QP,
    /// and if that is infeasible or fails, the elastic QP. Which one solved it, or the stopping
    /// status. Out of time (see [`SqpSolver::out_of_time`]) after one of them, the next is not
    /// started: [`SqpStatus::TimeLimit`].
    fn solve_subproblem(
        &mut self,
        report: &mut SqpReport,
        faults: &mut FaultCounter,
        have_multipliers: bool,
        start: Instant,
    ) -> Result<QpUsed, SqpStatus> {
        let shortcuts = self.settings.screen_qp && faults.period == 0;
        let mut shortcut = Shortcut::Missed;
        if shortcuts && self.settings.active_set_qp && have_multipliers {
            shortcut = self.solve_active_set(report, start);
            if shortcut == Shortcut::Taken {
                report.active_set_qps += 1;
                return Ok(QpUsed::ActiveSet);
            }
        }
        if shortcut == Shortcut::Missed && self.out_of_time(start) {
            return Err(SqpStatus::TimeLimit);
        }
        if shortcuts && shortcut == Shortcut::Missed {
            shortcut = self.screen(report);
            if shortcut == Shortcut::Taken {
                return Ok(QpUsed::Screened);
            }
        }
        // a QP with a subset of the rows infeasible: so is the full QP
        if shortcut == Shortcut::Infeasible && !self.elastic_after_shortcut {
            return Err(SqpStatus::InfeasibleSubproblem);
        }
        if self.out_of_time(start) {
            return Err(SqpStatus::TimeLimit);
        }
        let outcome = if shortcut == Shortcut::Infeasible {
            (QpOutcome::Infeasible, 0)
        } else if faults.next_fails() {
            (QpOutcome::Failed, 0)
        } else {
            solve_qp(&mut self.qp)
        };
        report.qp_iterations += outcome.1;
        match outcome.0 {
            QpOutcome::Solved => Ok(QpUsed::Normal),
            QpOutcome::Infeasible | QpOutcome::Failed => {
                if self.out_of_time(start) {
                    return Err(SqpStatus::TimeLimit);
                }
                copy_into_elastic(&self.qp, &mut self.eqp);
                let o = if faults.next_fails() {
                    (QpOutcome::Failed, 0)
                } else {
                    solve_qp(&mut self.eqp)
                };
                report.qp_iterations += o.1;
                report.elastic_qps += 1;
                match o.0 {
                    QpOutcome::Solved => Ok(QpUsed::Elastic),
                    QpOutcome::Infeasible => Err(SqpStatus::InfeasibleSubproblem),
                    QpOutcome::Failed => Err(SqpStatus::NumericalFailure),
                }
            }
        }
    }

    /// Solve the screened QP; true if its solution stands for the full QP's: no row predicted
    /// active is omitted, it solved, and every omitted linearized row `c_r + A_r d <= 0` holds
    /// with slack [`SCREEN_MARGIN`] at its solution.
    fn screen(&mut self, report: &mut SqpReport) -> Shortcut {
        if self.aug_rows.iter().any(|&r| !self.screened.kept[r]) {
            return Shortcut::Missed;
        }
        self.screened.fill_from(&self.qp);
        let (outcome, iterations) = solve_qp(&mut self.screened.qp);
        report.qp_iterations += iterations;
        let Some(solver) = self.screened.qp.solver.as_ref() else {
            return Shortcut::Missed;
        };
        match outcome {
            QpOutcome::Solved => {}
            // only a certificate to full tolerance proves the full QP infeasible
            QpOutcome::Infeasible if solver.solution.status == SolverStatus::PrimalInfeasible => {
                return Shortcut::Infeasible
            }
            _ => return Shortcut::Missed,
        }
        let x = &solver.solution.x;
        let pat = &self.qp.a_pat;
        let holds = (self.lay.n_eq..self.lay.rows())
            .filter(|&r| !self.screened.kept[r])
            .all(|r| {
                let (s0, s1) = self.ineq_slots[r];
                let mut v = self.cons[r];
                for a in s0..s1 {
                    v += self.qp.a_slots[a] * x[pat.cols[a]];
                }
                v <= -SCREEN_MARGIN
            });
        if holds {
            Shortcut::Taken
        } else {
            Shortcut::Missed
        }
    }

    /// Solve the active-set QP with the rows predicted active by the current multipliers (above
    /// [`ACTIVE_MULTIPLIER_REL`] of the largest, as for the augmentation); true if its solution
    /// satisfies the KKT conditions of the full QP (every active row's multiplier `>= 0`, every
    /// other linearized row `c_r + A_r d <= 0`), so that it is the full QP's solution, and its
    /// own rows hold to [`ACTIVE_SET_RESIDUAL`]; otherwise the active set is updated up to
    /// [`ACTIVE_SET_UPDATES`] times within the screened rows ([`SqpSolver::check_active_set`]),
    /// while the solve begun at `start` has time left.
    /// Missed without trying if a row predicted active is not one of the screened QP's.
    fn solve_active_set(&mut self, report: &mut SqpReport, start: Instant) -> Shortcut {
        let threshold = self.active_threshold();
        if (self.lay.n_eq..self.lay.rows()).any(|r| self.z[r] > threshold && !self.screened.kept[r])
        {
            return Shortcut::Missed;
        }
        for (i, &r) in self.screened.rows.iter().enumerate() {
            self.active_qp.active[i] = r >= self.lay.n_eq && self.z[r] > threshold;
        }
        let mut outcome = self.solve_active_set_qp(report);
        if outcome == QpOutcome::Infeasible && self.active_qp.active.iter().any(|&a| a) {
            // infeasible with the predicted active rows: try the equality rows alone, whose
            // infeasibility is the full QP's
            self.active_qp.active.iter_mut().for_each(|a| *a = false);
            outcome = self.solve_active_set_qp(report);
        }
        for update in 0..=ACTIVE_SET_UPDATES {
            match outcome {
                QpOutcome::Solved if self.active_status(SolverStatus::Solved) => {}
                QpOutcome::Infeasible if update == 0 => {
                    return if self.equalities_proved_infeasible() {
                        Shortcut::Infeasible
                    } else {
                        Shortcut::Missed
                    };
                }
                _ => return Shortcut::Missed,
            }
            match self.check_active_set(update == 0) {
                ActiveSetCheck::Kkt => return Shortcut::Taken,
                ActiveSetCheck::Update if update < ACTIVE_SET_UPDATES => {
                    if self.out_of_time(start) {
                        return Shortcut::Missed;
                    }
                    outcome = self.solve_active_set_qp(report);
                }
                _ => return Shortcut::Missed,
            }
        }
        Shortcut::Missed
    }

    /// Whether Clarabel's status of the last active-set solve is exactly `status` (a shortcut
    /// takes no `AlmostSolved` or `AlmostPrimalInfeasible`: their reduced tolerances prove
    /// neither a KKT point nor infeasibility).
    fn active_status(&self, status: SolverStatus) -> bool {
        self.active_qp
            .qp
            .solver
            .as_ref()
            .is_some_and(|s| s.solution.status == status)
    }

    /// Whether the last active-set solve, with the equality rows alone, proves them infeasible
    /// beyond what the SQP tolerates: Clarabel's certificate `y` (`A' y = 0`, `b' y < 0`) bounds
    /// every residual from below, `||A d - b||_inf >= |b' y| / ||y||_1`, and the bound must
    /// exceed [`SqpSettings::feasibility_tolerance`]. Below it, the interior-point QP may still
    /// solve the rows to that tolerance (at rest near x* they were inconsistent by 2e-10, which
    /// the full QP solved; at 1e-8 it ran to its iteration cap twice).
    fn equalities_proved_infeasible(&self) -> bool {
        if !self.active_status(SolverStatus::PrimalInfeasible)
            || self.active_qp.active.iter().any(|&a| a)
        {
            return false;
        }
        let Some(solver) = self.active_qp.qp.solver.as_ref() else {
            return false;
        };
        let y = &solver.solution.z;
        let by: f64 = self.active_qp.qp.b.iter().zip(y).map(|(b, y)| b * y).sum();
        let y1: f64 = y.iter().map(|v| v.abs()).sum();
        y1 > 0.0 && (by.abs() / y1) > self.settings.feasibility_tolerance
    }

    /// The multiplier above which an inequality row counts as predicted active (for the
    /// augmentation and the active-set QP): [`ACTIVE_MULTIPLIER_REL`] of the largest, or of 1.
    pub(super) fn active_threshold(&self) -> f64 {
        let zmax = self.z[self.lay.n_eq..]
            .iter()
            .fold(1.0_f64, |m, v| m.max(*v));
        ACTIVE_MULTIPLIER_REL * zmax
    }

    /// Fill and solve the active-set QP with the current active set.
    fn solve_active_set_qp(&mut self, report: &mut SqpReport) -> QpOutcome {
        self.active_qp.fill_from(&self.qp, &self.screened);
        let (outcome, iterations) = solve_qp(&mut self.active_qp.qp);
        report.qp_iterations += iterations;
        report.active_set_solves += 1;
        outcome
    }

    /// Check the solved active-set QP's solution against the KKT conditions of the full QP (see
    /// [`SqpSolver::solve_active_set`]). If they fail only by the sign of active multipliers or
    /// by violated screened rows, the active set is updated as a primal-dual active-set method
    /// does (rows with a negative multiplier leave, violated rows enter) and `Update` returned;
    /// a violated omitted row (at a KKT point of the screened rows), an inaccurate solve or an
    /// unchanged set give `Fail`. Two departures from the plain method, both for the wheel-speed
    /// set U along a saturated stretch of the horizon: where the step leaves U beyond a vertex
    /// only the more violated of the two rows enters, and at the `first` update of a QP only the
    /// latest-stage row with a negative multiplier leaves. Uses `ad` as scratch.
    fn check_active_set(&mut self, first: bool) -> ActiveSetCheck {
        let Some(solver) = self.active_qp.qp.solver.as_ref() else {
            return ActiveSetCheck::Fail;
        };
        let (x, z) = (&solver.solution.x, &solver.solution.z);
        // c + A d of every row of the full QP
        let pat = &self.qp.a_pat;
        let rows = self.lay.rows();
        self.ad[..rows].copy_from_slice(&self.cons[..rows]);
        for (s, &v) in self.qp.a_slots.iter().enumerate() {
            if pat.rows[s] < rows {
                self.ad[pat.rows[s]] += v * x[pat.cols[s]];
            }
        }
        let n_eq = self.lay.n_eq;
        // one face of U per input enters at a time: where the step leaves U beyond a vertex
        // (two of its four rows violated, neither active) only the more violated row enters; the
        // other is taken as checked, and enters at the next update if it is still violated
        // (entering both pins the input to the vertex: along the Section VI loops at N = 5 the
        // wrong guess 9 of 13 times, the less violated row leaving at the next update)
        for &i0 in &self.u_rows {
            let mut entering: Option<usize> = None;
            for (&r, &active) in self.screened.rows[i0..i0 + 4]
                .iter()
                .zip(&self.active_qp.active[i0..i0 + 4])
            {
                if active || self.ad[r] <= 0.0 {
                    continue;
                }
                match entering {
                    Some(b) if self.ad[b] >= self.ad[r] => self.ad[r] = f64::NEG_INFINITY,
                    Some(b) => {
                        self.ad[b] = f64::NEG_INFINITY;
                        entering = Some(r);
                    }
                    None => entering = Some(r),
                }
            }
        }
        // at the first update only the latest-stage row with a negative multiplier leaves: one
        // row predicted active at the end of a saturated stretch that should not be (a warm
        // start's shifted multipliers are least reliable at the end of the horizon, where the
        // shift appends a stage) turns the multipliers of its face negative along the whole
        // stretch before it (N = 5: the plain update dropped the stretch and took it back one
        // stage per update, 4 updates where dropping that row was right); if that was not it,
        // the next update drops every negative row
        let leaving = if first {
            (n_eq..self.screened.rows.len())
                .rev()
                .find(|&i| self.active_qp.active[i] && z[i] < 0.0)
        } else {
            None
        };
        let mut kkt = true;
        let mut changed = false;
        for (i, &r) in self.screened.rows.iter().enumerate() {
            let active = self.active_qp.active[i];
            if i < n_eq || active {
                if self.ad[r].abs() > ACTIVE_SET_RESIDUAL {
                    return ActiveSetCheck::Fail;
                }
                if active && z[i] < 0.0 {
                    // a negative multiplier: the row leaves the active set
                    kkt = false;
                    if leaving.is_none_or(|l| l == i) {
                        changed = true;
                        self.active_qp.active[i] = false;
                    }
                }
                // checked here, not below
                self.ad[r] = f64::NEG_INFINITY;
            } else if self.ad[r] > 0.0 {
                // a violated screened row enters the active set
                kkt = false;
                changed = true;
                self.active_qp.active[i] = true;
                self.ad[r] = f64::NEG_INFINITY;
            }
        }
        // every other row (the omitted ones, and the screened ones checked above) holds at a
        // KKT point of the screened rows; an omitted row violated at a solution that is not yet
        // one says nothing about the screened QP's solution (the step of a wrong active set), so
        // the update goes on, and the row is checked again at the next solution (N = 20: a
        // first warm step's active set two updates from right dropped for the interior-point
        // screened QP, 13 Clarabel iterations)
        if kkt && self.ad[n_eq..rows].iter().any(|&v| v > 0.0) {
            return ActiveSetCheck::Fail;
        }
        match (kkt, changed) {
            (true, _) => ActiveSetCheck::Kkt,
            (false, true) => ActiveSetCheck::Update,
            (false, false) => ActiveSetCheck::Fail,
        }
    }

    /// Copy the step and the multipliers of the solved QP (those of omitted rows are zero for
    /// the screened QP); with the augmented Hessian, the penalty of the penalized
    /// predicted-active rows acts as an extra multiplier. Returns the largest QP multiplier (for
    /// the merit parameter).
    fn take_qp_solution(&mut self, used: QpUsed) -> f64 {
        let (n_vars, n_rows) = (self.lay.n, self.lay.rows());
        let qp = match used {
            QpUsed::Normal => &self.qp,
            QpUsed::Elastic => &self.eqp,
            QpUsed::Screened => &self.screened.qp,
            QpUsed::ActiveSet => &self.active_qp.qp,
        };
        let zmax = match qp.solver.as_ref() {
            Some(solver) => {
                let sol = &solver.solution;
                self.d.copy_from_slice(&sol.x[..n_vars]);
                if used == QpUsed::Screened {
                    self.z.iter_mut().for_each(|v| *v = 0.0);
                    for (i, &r) in self.screened.rows.iter().enumerate() {
                        self.z[r] = sol.z[i];
                    }
                    sol.z.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                } else if used == QpUsed::ActiveSet {
                    // the multipliers of the rows outside the active set are zero
                    self.z.iter_mut().for_each(|v| *v = 0.0);
                    let active = &self.active_qp.active;
                    for (i, &r) in self.screened.rows.iter().enumerate() {
                        if i < self.lay.n_eq || active[i] {
                            self.z[r] = sol.z[i];
                        }
                    }
                    sol.z.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                } else {
                    self.z.copy_from_slice(&sol.z[..n_rows]);
                    sol.z[..n_rows].iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                }
            }
            // a solved QP always has its solver: unreachable, and a zero step if it happened
            None => {
                self.d.iter_mut().for_each(|v| *v = 0.0);
                0.0
            }
        };
        if self.mu > 0.0 && used != QpUsed::Elastic {
            for &row in &self.aug_rows {
                if !self.aug_row_penalized(row) {
                    continue;
                }
                let (s0, s1) = self.ineq_slots[row];
                let mut ad = self.cons[row];
                for a in s0..s1 {
                    ad += self.qp.a_slots[a] * self.d[self.qp.a_pat.cols[a]];
                }
                self.z[row] += self.mu * ad;
            }
        }
        zmax
    }

    /// The l1 merit parameter `rho`: above the largest QP multiplier (and the elastic weight
    /// after an elastic QP).
    fn update_merit_parameter(&mut self, zmax: f64, elastic: bool) {
        if self.rho < 1.1 * zmax + 1e-6 {
            self.rho = (2.0 * zmax).max(1.1 * zmax + 1e-6);
        }
        if elastic {
            self.rho = self.rho.max(self.settings.elastic_weight);
        }
    }

    /// Armijo backtracking on the l1 merit function along `d` into `w_trial`; `rho` is first
    /// raised so that `d` is a descent direction where it can be. Returns the step length and
    /// the merit's directional derivative, or `None` if no step is accepted. With `full`, the
    /// full step is taken wherever its merit is finite ([`SqpSolver::set_full_warm_steps`]),
    /// which [`SqpSolver::full_step_evaluated`] tests on the evaluation the next iteration
    /// needs anyway.
    fn line_search(&mut self, cost: f64, full: bool) -> Option<(f64, f64)> {
        let n_vars = self.lay.n;
        // with D(phi) = g'd - rho (m0 - m1), rho >= g'd / (0.9 (m0 - m1)) gives D(phi) < 0
        let (gd, m0, m1) = self.linearized_decrease();
        if gd > 0.0 && m0 > self.settings.feasibility_tolerance && m0 - m1 > 0.0 {
            self.rho = self.rho.max(1.1 * gd / (0.9 * (m0 - m1)));
        }
        let phi0 = cost + self.rho * m0;
        let dphi = gd + self.rho * (m1 - m0);
        // without descent (the QP at its accuracy floor) only the full step is tried: no
        // creeping along a non-descent direction (with `full` the full step is taken anyway
        // where its merit is finite)
        let min_step = if dphi >= 0.0 {
            1.0
        } else {
            self.settings.min_step
        };
        let mut alpha = 1.0;
        while alpha >= min_step {
            for i in 0..n_vars {
                self.w_trial[i] = self.w[i] + alpha * self.d[i];
            }
            // with `full`, the full step is taken wherever its merit is finite
            if full && alpha == 1.0 {
                if self.full_step_evaluated() {
                    return Some((alpha, dphi));
                }
            } else {
                let phi = self.merit_at_trial();
                if phi.is_finite()
                    && phi
                        <= phi0
                            + self.settings.armijo * alpha * dphi.min(0.0)
                            + MERIT_ROUNDOFF * (1.0 + phi0.abs())
                {
                    return Some((alpha, dphi));
                }
            }
            alpha *= 0.5;
        }
        None
    }

    /// Whether the merit at the full step `w_trial` is finite, tested on the evaluation with
    /// derivatives that the next iteration needs: if it is, that evaluation is kept
    /// ([`SqpSolver::evaluated`], and the stage data, gradient and constraint values are
    /// `w_trial`'s), so an accepted full step costs no evaluation of its own. The test is
    /// [`SqpSolver::merit_at_trial`]'s: the cost and every constraint value finite, and the
    /// auxiliary point g of (12) defined at every input (where it is not, the evaluation
    /// without derivatives sets its rows to infinity or NaN, which the merit counts as
    /// infinite, see [`SqpSolver::l1_infeasibility`]; the one with derivatives does not look).
    /// A QP step keeps every input in D, inside that domain, so only an inexact or elastic QP
    /// step can leave it. If the merit is not finite, the stage data are `w_trial`'s until the
    /// next evaluation (the line search then only evaluates values at shorter steps).
    fn full_step_evaluated(&mut self) -> bool {
        let exact = self.exact_hessian();
        std::mem::swap(&mut self.w, &mut self.w_trial);
        let cost = self.evaluate(true, exact);
        let dt = self.ocp.model().dt();
        let defined = (0..self.lay.m).all(|k| aux_point_defined(dt, &self.lay.input(&self.w, k)));
        let phi = cost + self.rho * self.l1_infeasibility(&self.cons);
        std::mem::swap(&mut self.w, &mut self.w_trial);
        let finite = defined && phi.is_finite();
        if finite {
            self.evaluated = Some(cost);
        }
        finite
    }

    /// Copy the iterate into `inputs` / `states`.
    fn export_iterate(&mut self) {
        let m = self.lay.m;
        for k in 0..m {
            self.inputs[k] = self.lay.input(&self.w, k);
            self.states[k] = self.lay.state(&self.w, k);
        }
        self.states[m] = self.lay.state(&self.w, m);
    }
}

#[cfg(test)]
mod tests;
