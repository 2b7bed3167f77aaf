//! The MPC feedback law (19) with warm start and a certified fallback (documented on
//! [`Controller`], which the crate re-exports).

use crate::error::{check_all_finite, Error, Result};
use crate::maneuver::{
    guess_24_unchecked, maneuvers, maneuvers_into, near_target_maneuvers, prompt_guess_into,
    turn_in_place, Maneuver, MAX_MANEUVERS, MAX_NEAR_TARGET,
};
use crate::model::{Input, State};
use crate::near_target::NearTarget;
use crate::ocp::{Ocp, OcpSpec, SequenceEval};
use crate::sets::{aux_point_defined, aux_point_unchecked, SET_TOL};
use crate::sqp::{SqpReport, SqpSettings, SqpSolver, SqpStatus, WarmMultipliers, MAX_ITERATIONS};
use crate::theory::{constants, Constants};
use std::f64::consts::PI;
use std::ops::Range;
use std::time::{Duration, Instant};

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerSettings {
    /// SQP settings.
    pub sqp: SqpSettings,
    /// Remark 3: shift headings outside E by a multiple of `2 pi` (default true). When false, a
    /// state outside E is an error.
    pub normalize_heading: bool,
    /// A measured state within this max-norm distance of the predicted one counts as nominal:
    /// the shifted sequence is tried as the certified candidate and the predicted warm start is
    /// used (the candidate is checked for admissibility either way). At most
    /// `accept_tolerance` (a shifted plan rolled out from a state `d` away misses x* by about
    /// `d`, so beyond it the shift is never admissible).
    pub nominal_tolerance: f64,
    /// A measured state outside X∩E by at most this much (metres for the position, radians for
    /// the heading when Remark 3 is off) is projected onto X∩E and the step goes on from the
    /// projected state ([`StepReport::projection`]); further out it is an error naming `x`.
    /// States within [`SET_TOL`] are used as they are. Must lie in
    /// `[SET_TOL, MAX_STATE_TOLERANCE]`.
    pub state_tolerance: f64,
    /// Largest constraint violation (rollout with the exact model) accepted for an applied
    /// sequence; the terminal equality is measured in the max-norm.
    pub accept_tolerance: f64,
    /// Fractions of the wheel-speed limit used by the path-following multistart guesses.
    pub multistart_speeds: [f64; 2],
    /// Number of random perturbations of the structured guesses added to the multistart.
    pub multistart_perturbations: usize,
    /// Seed of those perturbations (combined with the start state, so a solve is deterministic).
    pub multistart_seed: u64,
    /// Re-solves from small perturbations of the best multistart result (polishing).
    pub multistart_polish: usize,
    /// SQP iteration cap of each structured guess's multistart run in the first phase (the most
    /// promising unfinished runs are then continued with `sqp.max_iterations`).
    pub multistart_iterations: usize,
    /// SQP iteration cap of each random perturbation's run in the first phase (they start
    /// farther from a solution; the unfinished ones compete for the continuation like the
    /// others).
    pub multistart_perturbation_iterations: usize,
    /// Duplicate radius of the perturbations' runs, as a fraction of the input bounds
    /// (`d omega_max / 2`, the largest speed of U, for `u1`; the largest turn rate of U∩D for
    /// `u2`): a run stops once
    /// every one of its inputs lies this close to a minimum that a structured guess's run
    /// converged to (it would converge there too). `0` turns the test off; in `[0, 1]`.
    pub multistart_duplicate_radius: f64,
    /// Swap polish (default true): after the first two phases, the best result is re-solved
    /// with each pair of adjacent inputs of its first `N` steps exchanged (`N - 1` solves). Neighbouring local
    /// minima differ by when a saturated turn happens; random perturbations rarely find them.
    pub multistart_swaps: bool,
    /// Threads for the first phase of the multistart (default 1: no thread is spawned). The
    /// starts are independent and merged in a fixed order, so the solution is the same for any
    /// number of threads. The first phase is most of a cold solve: on 2 cores, 2 threads take
    /// 0.65 (N = 5) and 0.76 (N = 1) of the one-thread time (`cargo bench --bench solver --
    /// cold_multistart`; README, Benchmarks).
    pub multistart_threads: usize,
    /// SQP iteration cap of a warm step (the cold multistart uses `sqp.max_iterations`). A warm
    /// step that needs more is cut short: its iterate, with the terminal equality repaired, is
    /// applied if it is certified, else the certified candidate; where that candidate waits,
    /// the next step's SQP resumes from the iterate (see [`Controller`]).
    pub warm_max_iterations: usize,
    /// Certified real-time mode (default false): a warm step solves one QP, puts the terminal
    /// state of the result on x* by a minimum-norm Gauss–Newton correction of the four terminal
    /// inputs (`REAL_TIME_CORRECTIONS` = 3 steps at most), and applies it only when it passes the
    /// acceptance test of every step (admissible, terminal equality to `accept_tolerance`, no
    /// costlier than the certified candidate); otherwise the candidate. Every constraint is
    /// kept, and (25) wherever the converged controller's guarantee holds (`u_N` in U or
    /// `beta >= q/r`, Lemma 5; otherwise it is checked and reported); the value is not the
    /// optimum.
    pub real_time: bool,
    /// Predicted warm start: a nominal step starts the SQP from the shifted candidate plus the
    /// correction the previous step's SQP made to its own candidate (inputs, states and
    /// multipliers), instead of from the candidate itself. Along smooth closed loops that
    /// correction changes little from step to step, so the first QP starts much closer to the
    /// solution (default true). It changes only the SQP's starting point: the certified
    /// candidate and the acceptance test are the same. (A step whose SQP resumes the iterate
    /// of a step that waited, see [`Controller`], adds no correction.)
    pub warm_start_prediction: bool,
    /// Near-target start (default true): a warm step close to x* (a nominal one only if more
    /// than `accept_tolerance` from it, max-norm; there is no other distance test: closeness
    /// is what the heading bound and the walls' slack below imply, along the Section VI loops
    /// up to about 0.5 from x*) starts the
    /// SQP from the global minimum of the leading-order problem of OCP (18) at the measured
    /// state, with multipliers fitted to it ([`WarmMultipliers::Estimated`]), instead of from
    /// the re-anchored shift (not nominal) or the predicted shift (nominal). Near x* the OCP
    /// is, up to relative terms of the order of the
    /// squared offset, invariant under the dilation `(a, b, phi) -> (s a, s^2 b, s phi)` of the
    /// offset along, across and in the target heading; under measurement noise of size
    /// `sigma` a parked robot hovers at offsets `a, phi ~ sqrt(sigma)`, where every measured
    /// state asks for a new maneuver and the shift of the previous one is no good start (4 to
    /// 9 SQP iterations at `sigma = 1e-3`, 1 or 2 from the prediction). Without noise the
    /// receding horizon asks for a new maneuver at every step too, and the prediction is the
    /// better start there as well (noise-free Section VI loops, on the build that brought it:
    /// 1.28 / 1.52 / 1.55 / 1.67 SQP iterations per warm step at N = 1 / 5 / 10 / 20 instead
    /// of 1.62 / 2.08 / 2.02 / 1.84, the same closed-loop costs to 7 digits); within
    /// `accept_tolerance` the robot is
    /// parked and keeps its plan (the prediction is rounding there). Applied where the
    /// predicted plan's heading stays within [`NEAR_TARGET_HEADING`] of the target's and the
    /// plan keeps every inequality of (18), the walls of C with a slack of at least the plan's
    /// extent about x* (so not for a target on or beside a wall, where walls bind); free
    /// inputs that the leading order puts beyond the wheel-speed limits are first scaled onto
    /// the boundary of U and the terminal inputs corrected to end at x* again (larger offsets
    /// under larger noise ask for saturating maneuvers). Like the predicted warm start it
    /// changes only where the SQP starts: the certified candidate and the acceptance test are
    /// the same.
    pub near_target_start: bool,
    /// Full SQP steps in the converged warm step (default true): every QP step of a warm solve
    /// is taken in full, as a fixed-step SQP does (acados' default globalization), with the
    /// Armijo backtracking on the l1 merit only where the full step's merit is not finite; the
    /// result is applied only if certified, as always. `false` backtracks as the cold solves
    /// do. Near x* the merit rejects good Newton steps (the cost is almost flat along the
    /// lateral offset and the dynamics' curvature raises the l1 infeasibility at second order),
    /// and the backtracked steps crept to the warm iteration cap. The real-time mode's one QP
    /// keeps the line search (with full steps its closed-loop cost rose by 0.2 % at N = 10).
    pub warm_full_steps: bool,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            sqp: SqpSettings::default(),
            normalize_heading: true,
            nominal_tolerance: 1e-8,
            state_tolerance: 1e-6,
            accept_tolerance: 1e-7,
            multistart_speeds: [1.0, 0.5],
            warm_max_iterations: 10,
            multistart_perturbations: 18,
            multistart_seed: 0x7470_6d63,
            multistart_polish: 4,
            multistart_iterations: 15,
            multistart_perturbation_iterations: 10,
            multistart_duplicate_radius: 0.1,
            multistart_swaps: true,
            multistart_threads: 1,
            warm_start_prediction: true,
            near_target_start: true,
            warm_full_steps: true,
            real_time: false,
        }
    }
}

impl ControllerSettings {
    /// Check every field.
    ///
    /// # Errors
    /// Invalid SQP settings or tolerances that are not finite and positive.
    pub fn validate(&self) -> Result<()> {
        self.sqp.validate()?;
        crate::error::check_positive("nominal_tolerance", self.nominal_tolerance)?;
        crate::error::check_positive("accept_tolerance", self.accept_tolerance)?;
        crate::error::check_positive("state_tolerance", self.state_tolerance)?;
        if !(self.sqp.feasibility_tolerance..=MAX_ACCEPT_TOLERANCE).contains(&self.accept_tolerance)
        {
            return Err(Error::InvalidArgument {
                name: "accept_tolerance",
                reason: format!(
                    "must lie in [sqp.feasibility_tolerance, {MAX_ACCEPT_TOLERANCE:e}] = [{:e}, \
                     {MAX_ACCEPT_TOLERANCE:e}] (a converged SQP result must be acceptable, and \
                     an applied plan must end at x* to this max-norm distance), got {:e}",
                    self.sqp.feasibility_tolerance, self.accept_tolerance
                ),
            });
        }
        if self.nominal_tolerance > self.accept_tolerance {
            return Err(Error::InvalidArgument {
                name: "nominal_tolerance",
                reason: format!(
                    "must not exceed accept_tolerance ({:e}): the shifted plan rolled out from \
                     a state that far from the predicted one misses x* by about as much, got {:e}",
                    self.accept_tolerance, self.nominal_tolerance
                ),
            });
        }
        if !(SET_TOL..=MAX_STATE_TOLERANCE).contains(&self.state_tolerance) {
            return Err(Error::InvalidArgument {
                name: "state_tolerance",
                reason: format!(
                    "must lie in [SET_TOL, MAX_STATE_TOLERANCE] = [{SET_TOL:e}, \
                     {MAX_STATE_TOLERANCE:e}], got {:e}",
                    self.state_tolerance
                ),
            });
        }
        for (name, v) in [
            ("multistart_perturbations", self.multistart_perturbations),
            ("multistart_polish", self.multistart_polish),
        ] {
            if v > MAX_MULTISTART_STARTS {
                return Err(Error::InvalidArgument {
                    name,
                    reason: format!("must be at most {MAX_MULTISTART_STARTS}, got {v}"),
                });
            }
        }
        for (name, v) in [
            ("multistart_iterations", self.multistart_iterations),
            (
                "multistart_perturbation_iterations",
                self.multistart_perturbation_iterations,
            ),
            ("warm_max_iterations", self.warm_max_iterations),
        ] {
            if v > MAX_ITERATIONS {
                return Err(Error::InvalidArgument {
                    name,
                    reason: format!("must be at most {MAX_ITERATIONS}, got {v}"),
                });
            }
        }
        for (name, v) in [
            ("multistart_iterations", self.multistart_iterations),
            (
                "multistart_perturbation_iterations",
                self.multistart_perturbation_iterations,
            ),
        ] {
            if v == 0 {
                return Err(Error::InvalidArgument {
                    name,
                    reason: "must be >= 1".into(),
                });
            }
        }
        if !(0.0..=1.0).contains(&self.multistart_duplicate_radius) {
            return Err(Error::InvalidArgument {
                name: "multistart_duplicate_radius",
                reason: format!(
                    "must lie in [0, 1] (a fraction of the input bounds), got {}",
                    self.multistart_duplicate_radius
                ),
            });
        }
        if !(1..=MAX_MULTISTART_THREADS).contains(&self.multistart_threads) {
            return Err(Error::InvalidArgument {
                name: "multistart_threads",
                reason: format!(
                    "must lie in [1, {MAX_MULTISTART_THREADS}], got {}",
                    self.multistart_threads
                ),
            });
        }
        if self.warm_max_iterations == 0 {
            return Err(Error::InvalidArgument {
                name: "warm_max_iterations",
                reason: "must be >= 1".into(),
            });
        }
        for s in self.multistart_speeds {
            if !(s > 0.0 && s <= 1.0) {
                return Err(Error::InvalidArgument {
                    name: "multistart_speeds",
                    reason: format!("fractions must lie in (0, 1], got {s}"),
                });
            }
        }
        Ok(())
    }
}

/// Largest [`ControllerSettings::multistart_threads`] accepted. A cold solve uses at most as
/// many threads as the machine runs in parallel (`std::thread::available_parallelism`): more
/// would only cost memory (one SQP workspace each); the solution does not depend on it.
pub const MAX_MULTISTART_THREADS: usize = 64;

/// Gauss–Newton steps of the terminal correction of the real-time mode
/// ([`ControllerSettings::real_time`]).
pub const REAL_TIME_CORRECTIONS: usize = 3;

/// Gauss-Newton steps of the terminal repair of a shifted candidate.
const TERMINAL_CORRECTIONS: usize = 3;

/// Largest [`ControllerSettings::accept_tolerance`]: an applied plan ends within this max-norm
/// distance of x* (beyond it the terminal equality (15c) would mean little).
pub const MAX_ACCEPT_TOLERANCE: f64 = 1e-6;

/// Largest [`ControllerSettings::state_tolerance`] (m, rad): a measured state further outside
/// X∩E is an error, not something to project.
pub const MAX_STATE_TOLERANCE: f64 = 1e-3;

/// Largest heading offset from the target (rad) along a plan of the near-target start
/// ([`ControllerSettings::near_target_start`]): the leading order replaces `cos phi` by 1 and
/// `sin phi` by `phi`, relative errors of `phi^2 / 2` and `phi^2 / 6` (4.5 % and 1.5 % here).
pub const NEAR_TARGET_HEADING: f64 = 0.3;

/// Largest [`ControllerSettings::multistart_perturbations`] and
/// [`ControllerSettings::multistart_polish`] (each is one SQP solve of a cold step).
pub const MAX_MULTISTART_STARTS: usize = 1000;

/// Which sequence a step applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepPath {
    /// The SQP result (feasible and no more expensive than the candidate).
    Sqp,
    /// The certified candidate (shifted sequence or guess (24)) or, where the SQP took no step
    /// and the candidate waits, a cheaper prompt guess (see [`Controller`]; then
    /// [`StepReport::value`] is below [`StepReport::candidate_cost`]).
    Fallback,
    /// A cold multistart solve (first step, or after [`Controller::reset`]).
    Cold,
}

impl StepPath {
    /// `"sqp"`, `"fallback"` or `"cold"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            StepPath::Sqp => "sqp",
            StepPath::Fallback => "fallback",
            StepPath::Cold => "cold",
        }
    }
}

/// Result of a cold solve of OCP (18).
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Optimal inputs (`N + 4`).
    pub inputs: Vec<Input>,
    /// Their rollout with the exact model (`N + 5` states, headings in the caller's frame).
    pub states: Vec<State>,
    /// `V_N(x0)`: cost of the sequence.
    pub cost: f64,
    /// Largest constraint violation of the rollout.
    pub max_violation: f64,
    /// Report of the SQP run that produced the sequence.
    pub sqp: SqpReport,
    /// Starts tried and how many converged.
    pub starts: usize,
    /// Converged starts.
    pub converged_starts: usize,
    /// Total SQP iterations over all starts.
    pub total_iterations: usize,
    /// Wall time of the whole multistart.
    pub solve_time: Duration,
    /// Heading shift of Remark 3 applied to the start (`2 pi j`).
    pub heading_shift: f64,
    /// True when no SQP run improved on the best initial guess and the guess itself (feasible by
    /// construction) was returned.
    pub from_guess: bool,
}

/// What one call of [`Controller::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The applied input `mu(x)`.
    pub input: Input,
    /// Cost of the applied sequence (the value `V_N(x)` the controller certifies).
    pub value: f64,
    /// Cost of the certified candidate.
    pub candidate_cost: f64,
    /// Which sequence was applied.
    pub path: StepPath,
    /// Whether the measured state was the predicted one.
    pub nominal: bool,
    /// The SQP run of this step.
    pub sqp: SqpReport,
    /// Largest constraint violation of the applied sequence (rollout).
    pub max_violation: f64,
    /// Heading shift of Remark 3 (`2 pi j`).
    pub heading_shift: f64,
    /// Max-norm distance by which the measured state was moved onto X∩E before planning (0 when
    /// it was within [`SET_TOL`]; at most [`ControllerSettings::state_tolerance`]).
    pub projection: f64,
    /// Wall time of the step.
    pub solve_time: Duration,
    /// Whether `beta >= q/r` (Lemma 5 / Theorem 6).
    pub beta_satisfies_theorem: bool,
}

/// The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19), with warm
/// start and a certified fallback.
///
/// * [`Controller::solve`] is a cold solve of OCP (18): a multistart from every Lemma 2 variant
///   of the guess (24), from guesses that already travel along each maneuver's path during
///   the first `N` steps at the wheel-speed limit (full and half speed) and from seeded random
///   perturbations of them (stopped as duplicates near a minimum already found), polished from
///   the best result with adjacent inputs swapped and from small perturbations; the best
///   admissible result wins (of two that tie to 1e-8 relative, the first found).
/// * [`Controller::step`] returns `mu(x) = u*_0`. The *certified candidate* is the previous
///   sequence shifted by one step with the split of the proof of Theorem 6 (if `u_N ∉ U` it is
///   replaced by `alpha u_N`, `(1 - alpha) u_N` with `alpha u_N ∈ ∂U`), rolled out from the
///   measured state, if that is an admissible continuation (below; if only its end misses x*,
///   its four terminal inputs are first corrected by Gauss–Newton, [`crate::Ocp`]'s terminal
///   correction, as a measured state off the predicted one carries the maneuver off x*);
///   otherwise, and whenever the measured state is not the predicted one (within
///   [`ControllerSettings::nominal_tolerance`]), the cheapest of it and the admissible Lemma 2
///   guesses (24) from the measured state, one of which always exists (Lemma 2); within 1e-2 m
///   of the target also guesses (24) that end with a *near-target maneuver* (turn, drive to a
///   point on the target's heading line about `sqrt(offset)` away, turn, drive to x*), which
///   cost about the offset where a Lemma 2 maneuver still turns on the spot by up to `pi/2`
///   twice: a robot parked beside x* gets a small correction, not a re-parking (and with its
///   position within `accept_tolerance` of x* the turn on the spot to x3*, link 7). The SQP is
///   warm-started from the shift (re-anchored at the measured state when that is not the
///   predicted one); its result is applied only if it is admissible (an admissible
///   continuation suffices unless the step is nominal and the candidate admissible) and not
///   more expensive than the candidate, otherwise
///   the candidate is applied. So an admissible input is returned for every state in X∩E, and
///   at nominal steps `V(x_{k+1}) <= cost(candidate)`.
/// * *An SQP cut off* by `warm_max_iterations` or the time budget stops at an iterate that
///   misses x* by about the square of its last step (the terminal equality is linearized). In
///   the converged mode, where only that fails, its terminal inputs get the shift's
///   Gauss–Newton repair before it is certified like any result (at a warm cap of 2 along the
///   Section VI loops: 84 and 64 of 180 steps fell back at N = 1 and 5 before, 3 and 0 now,
///   `tests/controller.rs::a_warm_sqp_cut_off_by_its_cap_applies_its_repaired_iterate`; the
///   real-time mode has its own correction). Where the candidate applied instead *waits* (its
///   first input is zero, as a guess (24)'s), the robot stands still and the next step's OCP is
///   this one's up to the measured offset: in both modes the next SQP resumes from the iterate,
///   its multipliers, merit parameter and count of failed Hessian augmentations
///   ([`crate::WarmMultipliers::Kept`]; not after [`Controller::solve`], a cold step or a
///   change of the heading frame), so iterations add up across the waiting steps. Before,
///   every such SQP started again from the guess's shift and, where one step's iterations never
///   sufficed, the robot waited for good. Hexagon-wall loops under offsets of 1e-5 (seeds
///   0 … 59, measured): at a warm cap of 3, 56 of 60 stood still for up to 79 of 80 steps and
///   ended up to 1.9 from x*, now all 60 end within 2e-2, standing still at most 3 steps
///   farther than 0.1 from x*; in the real-time mode 12 of 60 ended above 2e-2 (up to 73 steps
///   standing), now 1 (3.2e-2, hovering near x*). The test
///   (`tests/disturbed_edges.rs::a_robot_waiting_for_a_capped_warm_sqp_resumes_it`) runs seeds
///   54 … 59 at the cap of 3.
/// * *A budget that leaves no QP step* (the SQP stops `TimeLimit` before its first step, or
///   cuts its first QP) adds nothing to resume. There a fallback that would wait applies
///   instead the cheapest admissible *prompt guess* cheaper than it: the waiting candidate's
///   moves and every Lemma 2 and near-target maneuver from the measured state, started at once,
///   each move split into equal parts inside U while it lies in the first `N` steps (the same
///   paths; not a part of Lemma 2; checked against every set like any candidate; one rollout
///   each, at most `1 + 12 + 6`). Only there: where an SQP step
///   was taken the waiting guess keeps its maneuver in the terminal steps, where the shift's
///   terminal repair absorbs offsets and the resumed SQP goes on (competing at every step, the
///   prompt guesses made hexagon-wall loops in the real-time mode at N = 5 end above 2e-2 in 49
///   of 60 instead of 0); and never as the bound of the acceptance test. Hexagon-wall loops
///   with a budget of 1 ns under offsets of 1e-5 (seeds 0 … 59, measured): before, every loop
///   stood still, 4,632 of the 4,800 steps; now none stands still farther than 0.1 from x*, 47
///   end within 2e-2 of x* (2 more at 2.3e-2 and 2.7e-2, the heading) and 11 end 0.09 to 0.11 m
///   short of the vertex target on its wall, turning on the spot by the offset at every step
///   (every fresh maneuver begins with such a turn, and the shift of the last one misses x*
///   sideways with its terminal steps at rest, beyond any repair; an SQP step can drive
///   there). Whether a run under a mid-size budget takes a step depends on the machine's
///   speed; a resumed run that takes none ends the resume this way (the robot moves). The test
///   (`tests/disturbed_edges.rs::a_robot_whose_budget_leaves_no_qp_step_drives_on_its_candidates`)
///   runs seeds 0 … 11.
/// * Remark 3: a heading outside E is brought into E by a shift of `2 pi j` (the robot's pose is
///   the same); reported in [`StepReport::heading_shift`]. Can be turned off.
///
/// # Tolerances: the chain
/// For a robot with a footprint radius `rho > 0` ([`crate::Robot::with_radius`]), C below
/// stands for `C ⊖ disk(rho)` ([`crate::Ocp::workspace`], [`crate::Workspace::shrink`]), the
/// convex polygon the OCP works on: every link holds for it as written, and since
/// `p ∈ C ⊖ disk + SET_TOL` means that the disk around `p` reaches at most `SET_TOL` out of
/// the room C, the chain keeps the robot's body in C to `SET_TOL`. The target's position must
/// then lie in `C ⊖ disk` (its disk in C) to `TARGET_TOL`, and measured states are projected
/// onto `C ⊖ disk`. For `rho = 0` nothing changes.
///
/// A sequence is *admissible* when, rolled out with the exact model from the state the
/// controller plans from, its inputs lie in U∩D (D only for the four terminal steps), every
/// `g(x_k, u_k)` and every state `x_1 .. x_{N+4}` lies in X∩E, all to [`SET_TOL`] (1e-9, in
/// metres, radians or the units of the input constraint), and `|x_{N+4} - x*|∞ <=`
/// [`ControllerSettings::accept_tolerance`] (1e-7). It is an *admissible continuation* when its
/// first step (`u_0`, `g(x_0, u_0)`, `x_1`: what the robot drives now) holds to `SET_TOL` and
/// the rest of it (inequalities and the terminal equality) to `accept_tolerance`. The cold
/// solve, the guesses (24) and the SQP's result at a nominal step whose candidate is admissible
/// must be admissible; the shifted candidate and every other SQP result must be admissible
/// continuations. A measured state `d` off the predicted one moves a plan that runs along a
/// wall over it by about `d` times the distance still to travel: a strict test threw such a
/// shift away for the guess (24) (the value doubles, the robot stands still for `N` steps) at
/// offsets of 1e-9 (`tests/disturbed_edges.rs`). The links:
/// 1. *Between samples*: `x_k`, `x_{k+1}` and `g` of the applied first step lie within
///    `SET_TOL` of C (admissible or a continuation), so the triangle of Lemma 1, and with it
///    the arc the robot drives, lies in the convex set `{p : a_i.p <= b_i + SET_TOL}`. On a wall
///    with the measured heading pointing out of C by `delta`, a first step that drives a
///    distance `s` has its `g` (on the tangent at `x_0`, at least `s / 2` from it) at least
///    `(s / 2) sin(delta)` outside: no step longer than `2 SET_TOL / sin(delta)` is admissible
///    (2 µm at `delta` = 1e-3), so under heading noise a robot on a wall turns on the spot or
///    creeps at the steps whose measured heading points out
///    (`tests/disturbed_edges.rs::on_a_wall_with_the_heading_pointing_out_the_first_step_turns_or_creeps`).
/// 2. *The next state* is the plan's `x_1`, within `SET_TOL` of X∩E; a measured state within
///    `SET_TOL` is used as it is, so the loop of the exact model is always accepted (and the
///    arc it drives is checked from the true state). The warm SQP alone starts from its
///    projection onto C: from a state up to `SET_TOL` outside, the first step's `g(x_0, u_0)`
///    (`= x_0` at `u_0 = 0`) would use up all of the SQP's feasibility tolerance (as large as
///    `SET_TOL`), a near-infeasible linearization at a target on a vertex of C (parked there
///    under offsets of 1e-9, 132 of 472 warm steps at their iteration cap, now 0,
///    `tests/disturbed_edges.rs`); its result is certified from the state itself, as always.
/// 3. *The continuation*: the shifted plan's states are the old plan's `x_2 .. x_{N+4}` (and
///    points on its arcs for the split of Theorem 6); at a step whose measured state is the
///    predicted one, the shift of an admissible plan is admissible (`x_{N+4}` itself is checked
///    against X∩E, so an admissible plan never ends slightly off a target on an edge or at a
///    vertex of C), which is what Theorem 6 needs; the SQP's result at a nominal step must be
///    admissible whenever the candidate is, so the plans of an undisturbed loop stay
///    admissible. The shift is checked at every step, and only as a continuation: the first
///    step it would drive to `SET_TOL`, the rest to `accept_tolerance`; a shift whose first
///    step leaves C (the robot on a wall, the offset pointing out of it) is not a candidate.
/// 4. *Guess (24) always exists*: the robot stays at the measured state (within `SET_TOL`) and
///    a Lemma 2 maneuver, checked to `SET_TOL`, ends at x* up to rounding; the target must lie in
///    C to [`crate::TARGET_TOL`] = `SET_TOL / 2`, which leaves the other half for that rounding.
/// 5. *Measured states slightly outside*: further than `SET_TOL` but at most
///    [`ControllerSettings::state_tolerance`] (1e-6) outside X∩E, the state is projected onto
///    X∩E ([`crate::Workspace::nearest_point`]; with Remark 3 off the heading is clamped to
///    `x3* ± pi`) and the plan starts there ([`StepReport::projection`]); the robot's true arc
///    is that plan's arc moved by at most the projection. Further out, `step` is an error
///    naming `x`.
/// 6. *Nominal steps* (measured within `nominal_tolerance` = 1e-8 of the predicted state) try
///    the shift first; `nominal_tolerance <= accept_tolerance` is enforced, since a shift rolled
///    out from a state `d` away misses x* by about `d`.
/// 7. *The terminal equality under measured offsets*: a robot parked at x* and measured `d`
///    off it has a shift (all inputs zero) that misses x* by `d`. The terminal correction puts
///    the heading and longitudinal parts back, but at rest the four terminal steps cannot move
///    `x_{N+4}` sideways (`J` has rank 2, and the full-rank Gauss–Newton step asks for inputs
///    1e5 times the miss, which leave C at a vertex): the truncated correction
///    (`Ocp::correct_terminal_truncated`) leaves the lateral part to the acceptance test, and
///    the turn on the spot (`maneuver::turn_in_place`) is a candidate whenever the position is
///    within `accept_tolerance` of x*. The robot stays parked while the *position* offsets stay
///    below `accept_tolerance` (tested with heading offsets of 1.2-2 times it and position
///    offsets up to half of it,
///    `tests/disturbed_edges.rs::a_robot_parked_on_a_vertex_under_heading_offsets_stays_parked`,
///    carried by the turn on the spot; before, it turned by up to 0.9 rad; with offsets of norm
///    `accept_tolerance` itself, none of the edges study's 30 loops at the two acute vertices
///    below ends above 1e-2 since the conditional penalty of the wheel-speed rows (largest
///    2.9e-3; before, 2 ended above 1e-2, where the true position drifted past the tolerance;
///    README, Reliability); of the three
///    edges-study loops of a robot turning at a vertex that
///    `tests/test_campaign.py::test_vertex_targets_under_offsets_of_the_acceptance_tolerance_arrive`
///    replays, one, `p0:t1` N = 3 start 0, needs the truncated correction: 0.84 from x* without).
///    So a robot started with its position within `accept_tolerance` of x* and its heading
///    nearly right is already parked: it turns to x3* on the spot and rests up to
///    `accept_tolerance` beside x*, as every admissible plan ends only within it of x* (before,
///    its cold solve drove a small correction: in that test of cost 2.5e-3, taking the robot
///    up to 7.9e-4 from x*); with a large heading error the optimal plan's turn also drives a
///    little and removes the position offset
///    (`tests/controller.rs::a_start_within_the_acceptance_tolerance_turns_on_the_spot_and_rests`:
///    heading 1e-6 off, no drive at all; 0.3 off, the position ends within 1e-9 of x*). A
///    lateral offset above `accept_tolerance` must be driven out. Inside C, or on a wall, a
///    near-target maneuver does that at a cost of about the offset. Not at a vertex of interior
///    angle `alpha < pi/2` whose target heading is the outward normal of an edge: there both
///    drive directions `±x3*` point out of C's cone by at least `pi/2 - alpha`, so every plan
///    first turns by about that much (and back): the value jumps from about the offset to O(1)
///    (the optimum at a lateral offset of 5e-6: 5.3 at such a vertex, `alpha` = 43°, the edges
///    study's `polygon_vertex:p0:t1`, against 4.7e-5 on a wall, measured by
///    `tests/disturbed_edges.rs::a_lateral_offset_at_an_acute_vertex_costs_a_turn`, which
///    checks above 1e-2 and below 1e-3), and
///    under offsets above `accept_tolerance` a robot parked there keeps re-parking. This is
///    the target's geometry, not a tolerance: such a target needs position noise below
///    `accept_tolerance` (at most [`MAX_ACCEPT_TOLERANCE`]) to rest at.
///
/// [`ControllerSettings::validate`] rejects settings that would open the chain:
/// `accept_tolerance` outside `[sqp.feasibility_tolerance,` [`MAX_ACCEPT_TOLERANCE`]`]`,
/// `nominal_tolerance > accept_tolerance`, `state_tolerance` outside `[SET_TOL,`
/// [`MAX_STATE_TOLERANCE`]`]`.
pub struct Controller {
    ocp: Ocp,
    settings: ControllerSettings,
    solver: SqpSolver,
    /// Extra solvers of the multistart threads (built on the first multithreaded cold solve).
    helpers: Vec<SqpSolver>,
    constants: Constants,
    have_plan: bool,
    /// Heading shift of Remark 3 of the frame `plan_x` is in.
    plan_shift: f64,
    plan_u: Vec<Input>,
    plan_x: Vec<State>,
    cand_u: Vec<Input>,
    cand_x: Vec<State>,
    trial_x: Vec<State>,
    /// Correction of the last converged warm solve (SQP solution minus its base: the shift of a
    /// nominal step, the re-anchored shift of a non-nominal one).
    corr_u: Vec<Input>,
    corr_x: Vec<State>,
    have_corr: bool,
    /// The input correction of the step before (to judge the smoothness of `corr_u`).
    prev_corr_u: Vec<Input>,
    /// Whether the last two input corrections agree (see [`CORRECTION_SMOOTHNESS`]).
    corr_smooth: bool,
    /// Where the last warm SQP started minus the state it is certified from (the move onto C
    /// of a state within `SET_TOL` outside it; zero otherwise): its states carry this offset.
    sqp_start_offset: State,
    /// The result of a warm step's SQP (terminal-corrected in real-time mode).
    result_u: Vec<Input>,
    /// Reused buffer of the Lemma 2 maneuvers of a warm step.
    maneuver_buf: Vec<Maneuver>,
    /// Predicted warm start (the base plus the last correction); scratch for guesses (24) and
    /// the terminal repair of the shift.
    guess_u: Vec<Input>,
    guess_x: Vec<State>,
    /// The base of a warm start: the shifted plan with its rollout from the measured state
    /// (nominal, set by [`Controller::certified_candidate`]) or with the states it predicts
    /// (not nominal, re-anchored).
    base_u: Vec<Input>,
    base_x: Vec<State>,
    /// The last warm SQP was cut off (iteration cap or time budget) and the candidate applied
    /// waits (its first input is zero): the robot stands still, the next step's OCP is this one's up to the measured
    /// offset, and its SQP resumes from this one's iterate (`resume_u`/`resume_x`, the
    /// multipliers as they are) instead of starting again from the shifted guess.
    resume: bool,
    resume_u: Vec<Input>,
    resume_x: Vec<State>,
    /// This step's SQP resumed (see `resume`): its result is no correction of a base.
    resumed: bool,
    /// Scratch of the prompt guesses: the waiting candidate's moves.
    moves_u: Vec<Input>,
    last: Option<StepReport>,
    /// The leading-order problem near x* (see [`ControllerSettings::near_target_start`]).
    near: Option<NearTarget>,
    /// End of the time budget of the current step or solve ([`SqpSettings::time_budget`]).
    deadline: Option<Instant>,
}

impl Controller {
    /// Build a controller.
    ///
    /// # Errors
    /// Invalid specification or settings (see [`Ocp::new`], [`ControllerSettings::validate`]).
    pub fn new(spec: OcpSpec, settings: ControllerSettings) -> Result<Self> {
        settings.validate()?;
        let ocp = Ocp::new(spec)?;
        let s = ocp.spec();
        let constants = constants(&s.robot, &s.workspace, &s.target, &s.q, &s.r)?;
        let solver = SqpSolver::new(&ocp, settings.sqp)?;
        let m = ocp.steps();
        Ok(Self {
            settings,
            solver,
            helpers: Vec::new(),
            constants,
            have_plan: false,
            plan_shift: 0.0,
            plan_u: vec![Input::zeros(); m],
            plan_x: vec![State::zeros(); m + 1],
            cand_u: vec![Input::zeros(); m],
            cand_x: vec![State::zeros(); m + 1],
            trial_x: vec![State::zeros(); m + 1],
            corr_u: vec![Input::zeros(); m],
            corr_x: vec![State::zeros(); m + 1],
            have_corr: false,
            prev_corr_u: vec![Input::zeros(); m],
            corr_smooth: false,
            sqp_start_offset: State::zeros(),
            maneuver_buf: Vec::with_capacity(MAX_MANEUVERS),
            result_u: vec![Input::zeros(); m],
            guess_u: vec![Input::zeros(); m],
            guess_x: vec![State::zeros(); m + 1],
            base_u: vec![Input::zeros(); m],
            base_x: vec![State::zeros(); m + 1],
            resume: false,
            resume_u: vec![Input::zeros(); m],
            resume_x: vec![State::zeros(); m + 1],
            resumed: false,
            moves_u: vec![Input::zeros(); m],
            last: None,
            deadline: None,
            near: NearTarget::new(&ocp),
            ocp,
        })
    }

    /// The OCP.
    pub fn ocp(&self) -> &Ocp {
        &self.ocp
    }
    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }
    /// Replace the settings.
    ///
    /// # Errors
    /// Invalid settings.
    pub fn set_settings(&mut self, settings: ControllerSettings) -> Result<()> {
        settings.validate()?;
        self.solver.set_settings(settings.sqp)?;
        for h in &mut self.helpers {
            h.set_settings(settings.sqp)?;
        }
        self.settings = settings;
        Ok(())
    }
    /// The constants r, q, beta_min of (21).
    pub fn constants(&self) -> &Constants {
        &self.constants
    }
    /// Forget the warm start: the next [`Controller::step`] solves cold.
    pub fn reset(&mut self) {
        self.have_plan = false;
        self.have_corr = false;
        self.corr_smooth = false;
        self.resume = false;
        self.last = None;
    }
    /// Report of the last step.
    pub fn last_step(&self) -> Option<&StepReport> {
        self.last.as_ref()
    }
    /// The sequence applied at the last step (`N + 4` inputs) and its predicted states
    /// (`N + 5`, in the frame of the last measured state), if any.
    pub fn plan(&self) -> Option<(&[Input], &[State])> {
        if self.have_plan {
            Some((&self.plan_u, &self.plan_x))
        } else {
            None
        }
    }

    /// Start the time budget of a step or solve at `start`: every SQP run of it stops at
    /// `start + time_budget`.
    fn start_budget(&mut self, start: Instant) {
        // a budget beyond the clock's range is no deadline
        self.deadline = self
            .settings
            .sqp
            .time_budget
            .and_then(|b| start.checked_add(b));
        self.solver.set_deadline(self.deadline);
    }

    /// Validate a measured state, bring its heading into E (Remark 3) and, if it lies outside
    /// X∩E by more than [`SET_TOL`] but at most [`ControllerSettings::state_tolerance`], project
    /// it onto X∩E. Returns the state in the OCP frame, the shift `2 pi j` that was subtracted
    /// from its heading, and the max-norm distance of the projection.
    fn normalize(&self, name: &'static str, x: &State) -> Result<(State, f64, f64)> {
        check_all_finite(name, x.as_slice())?;
        if x[2].abs() > MAX_STATE_HEADING {
            return Err(Error::InvalidArgument {
                name,
                reason: format!(
                    "heading {:e} exceeds {MAX_STATE_HEADING:e} rad in magnitude: too large to \
                     reduce by multiples of 2 pi accurately (Remark 3)",
                    x[2]
                ),
            });
        }
        let tol = self.settings.state_tolerance;
        let beyond = |e: Error| match e {
            Error::OutsideSet { name, set, reason } => Error::OutsideSet {
                name,
                set,
                reason: format!(
                    "{reason} (beyond state_tolerance = {tol:e}; closer states are projected \
                     onto X∩E)"
                ),
            },
            other => other,
        };
        let ws = self.ocp.workspace();
        self.ocp
            .check_position(name, &x.xy(), tol)
            .map_err(beyond)?;
        let c = self.ocp.target()[2];
        let mut shift = 0.0;
        // only headings outside E are shifted (a heading exactly at x3* ± pi stays as it is)
        if self.settings.normalize_heading && (x[2] - c).abs() > PI + SET_TOL {
            let j = ((x[2] - c) / (2.0 * PI)).round();
            shift = 2.0 * PI * j;
        }
        let mut xs = State::new(x[0], x[1], x[2] - shift);
        self.ocp.check_start(name, &xs, tol).map_err(beyond)?;
        let mut projection: f64 = 0.0;
        if ws.max_constraint(&xs.xy()) > SET_TOL {
            let p = ws.nearest_point(&xs.xy());
            projection = (p - xs.xy()).amax();
            xs[0] = p[0];
            xs[1] = p[1];
        }
        let dh = (xs[2] - c).abs() - PI;
        if dh > SET_TOL {
            // (14): the nearest heading of E
            xs[2] = c + PI.copysign(xs[2] - c);
            projection = projection.max(dh);
        }
        Ok((xs, shift, projection))
    }

    /// Cold solve of OCP (18) from `x0` (multistart). Does not change the plan the next
    /// [`Controller::step`] shifts; the multistart reuses the SQP solver, so an unfinished
    /// iterate of a waiting step is not resumed after it (see [`Controller`]).
    ///
    /// # Errors
    /// `x0` not finite, outside X, or (with heading normalization off) outside E.
    pub fn solve(&mut self, x0: &State) -> Result<Solution> {
        self.start_budget(Instant::now());
        let (xs, shift, _) = self.normalize("x0", x0)?;
        // the multistart reuses the SQP solver: its multipliers are no longer the iterate's
        self.resume = false;
        let mut sol = self.multistart(&xs)?;
        for x in sol.states.iter_mut() {
            x[2] += shift;
        }
        sol.heading_shift = shift;
        Ok(sol)
    }

    /// Initial guesses of the multistart from `x` (in the OCP frame): every Lemma 2 variant of
    /// the guess (24) (feasible by construction), the path-following guesses (feasible: they
    /// end with a Lemma 2 maneuver and are kept only if admissible), the spread guesses and the
    /// seeded random perturbations (starting points only, not necessarily feasible); near x*
    /// also a turn on the spot over all steps (position within `accept_tolerance` of x*) and the
    /// guesses (24) ending with a near-target maneuver (within `maneuver::NEAR_TARGET`), which
    /// may leave the sets. Only admissible sequences can win the multistart.
    pub fn initial_guesses(&self, x: &State) -> Result<Vec<Vec<Input>>> {
        let ocp = &self.ocp;
        let n = ocp.horizon();
        let ms = lemma2(ocp, x)?;
        let mut guesses = Vec::with_capacity(ms.len() * 4 + self.settings.multistart_perturbations);
        for m in &ms {
            guesses.push(guess_24_unchecked(n, m));
            for &speed in &self.settings.multistart_speeds {
                if let Some(g) = self.path_guess(x, m, speed) {
                    guesses.push(g);
                }
            }
            if let Some(g) = self.spread_guess(m) {
                guesses.push(g);
            }
        }
        // near x* also the turn on the spot and the near-target maneuvers (the latter as guesses
        // (24)): there the Lemma 2 maneuvers turn by up to pi/2 and back, whatever the offset
        let target = ocp.target();
        let dt = ocp.model().dt();
        if (x.xy() - target.xy()).amax() <= self.settings.accept_tolerance {
            let mut g = vec![Input::zeros(); n + 4];
            turn_in_place(x, target, dt, &mut g);
            guesses.push(g);
        }
        let mut near = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        let count = near_target_maneuvers(x, target, dt, &mut near);
        for t in &near[..count] {
            let mut g = vec![Input::zeros(); n];
            g.extend_from_slice(t);
            guesses.push(g);
        }
        // split variants often share their path: drop repeated guesses
        let mut unique: Vec<Vec<Input>> = Vec::with_capacity(guesses.len());
        for g in guesses {
            let seen = unique.iter().any(|h| {
                h.iter()
                    .zip(&g)
                    .all(|(a, b)| (a - b).amax() <= 1e-12 * (1.0 + a.amax()))
            });
            if !seen {
                unique.push(g);
            }
        }
        let mut guesses = unique;
        // seeded random perturbations of the structured guesses (an independent search for
        // other local minima; deterministic for a given state)
        let structured = guesses.len();
        let uset = ocp.input_set();
        let turn = ocp.turn_rate_set().max_turn_rate();
        let (s1, s2) = (
            MULTISTART_NOISE * 0.5 * uset.limit(),
            MULTISTART_NOISE * turn.min(uset.limit() / uset.track_width()),
        );
        let mut rng = SplitMix64::new(
            self.settings.multistart_seed
                ^ x[0].to_bits()
                ^ x[1].to_bits().rotate_left(21)
                ^ x[2].to_bits().rotate_left(42),
        );
        for p in 0..self.settings.multistart_perturbations {
            if structured == 0 {
                break;
            }
            let mut g = guesses[p % structured].clone();
            rng.perturb(&mut g, s1, s2, turn);
            guesses.push(g);
        }
        Ok(guesses)
    }

    /// Drive the path of maneuver `m` (rotation, straight drive, rotation) over all `N + 4`
    /// steps, each step one motion, the steps shared out in proportion to the time each motion
    /// needs at the limits of U∩D. Not necessarily feasible (U may be exceeded); a start only.
    fn spread_guess(&self, m: &Maneuver) -> Option<Vec<Input>> {
        let ocp = &self.ocp;
        let dt = ocp.model().dt();
        let uset = ocp.input_set();
        let d_turn = ocp.turn_rate_set().max_turn_rate();
        let max_turn = (uset.limit() / uset.track_width()).min(d_turn);
        let max_speed = 0.5 * uset.limit();
        let segs = segments(m, dt);
        if segs.is_empty() {
            return None;
        }
        let steps = ocp.steps();
        // minimum steps per motion (D bounds each rotation step) and the time each needs
        let mins: Vec<usize> = segs
            .iter()
            .map(|&(rot, a)| {
                if rot {
                    (a.abs() / (d_turn * dt)).ceil().max(1.0) as usize
                } else {
                    1
                }
            })
            .collect();
        if mins.iter().sum::<usize>() > steps {
            return None;
        }
        let times: Vec<f64> = segs
            .iter()
            .map(|&(rot, a)| a.abs() / if rot { max_turn } else { max_speed })
            .collect();
        let total: f64 = times.iter().sum();
        let mut alloc: Vec<usize> = mins.clone();
        let mut free = steps - mins.iter().sum::<usize>();
        // hand out the remaining steps one at a time to the motion with the largest time per step
        while free > 0 {
            let (i, _) = times
                .iter()
                .enumerate()
                .map(|(i, t)| (i, t / alloc[i] as f64))
                .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
            if total == 0.0 {
                break;
            }
            alloc[i] += 1;
            free -= 1;
        }
        let mut inputs = Vec::with_capacity(steps);
        for (&(rot, a), &k) in segs.iter().zip(&alloc) {
            let per = a / k as f64 / dt;
            for _ in 0..k {
                inputs.push(if rot {
                    Input::new(0.0, per)
                } else {
                    Input::new(per, 0.0)
                });
            }
        }
        inputs.resize(steps, Input::zeros());
        Some(inputs)
    }

    /// Follow the path of maneuver `m` for the first `N` steps at `speed` times the largest
    /// admissible rates of U∩D, then finish with the cheapest Lemma 2 maneuver from there.
    fn path_guess(&self, x: &State, m: &Maneuver, speed: f64) -> Option<Vec<Input>> {
        let ocp = &self.ocp;
        let dt = ocp.model().dt();
        let uset = ocp.input_set();
        let max_turn =
            speed * (uset.limit() / uset.track_width()).min(ocp.turn_rate_set().max_turn_rate());
        let max_speed = speed * 0.5 * uset.limit();
        let mut segs = segments(m, dt);
        let mut inputs = Vec::with_capacity(ocp.steps());
        let mut xk = *x;
        let mut seg = 0;
        for _ in 0..ocp.horizon() {
            while seg < segs.len() && segs[seg].1 == 0.0 {
                seg += 1;
            }
            let u = if seg < segs.len() {
                let (rot, rem) = segs[seg];
                let cap = if rot { max_turn } else { max_speed } * dt;
                let step = rem.signum() * rem.abs().min(cap);
                segs[seg].1 -= step;
                if segs[seg].1.abs() <= 1e-15 * (1.0 + step.abs()) {
                    segs[seg].1 = 0.0;
                }
                if rot {
                    Input::new(0.0, step / dt)
                } else {
                    Input::new(step / dt, 0.0)
                }
            } else {
                Input::zeros()
            };
            inputs.push(u);
            xk = ocp.model().f(&xk, &u);
        }
        let tail = lemma2(ocp, &xk).ok()?;
        let mut best: Option<(f64, Vec<Input>)> = None;
        for t in &tail {
            let mut cand = inputs.clone();
            cand.extend_from_slice(&t.inputs);
            let (e, _) = ocp.evaluate(x, &cand).ok()?;
            if admissible(&e, self.settings.accept_tolerance)
                && best.as_ref().is_none_or(|(c, _)| e.cost < *c)
            {
                best = Some((e.cost, cand));
            }
        }
        best.map(|(_, c)| c)
    }

    /// The cold solve: phase 1 runs every start with a short iteration cap, phase 2 continues
    /// the most promising unfinished runs, then the best result is polished: from its adjacent
    /// swaps and from small perturbations. Every admissible result and guess competes; the
    /// cheapest wins.
    fn multistart(&mut self, x: &State) -> Result<Solution> {
        let start = Instant::now();
        let guesses = self.initial_guesses(x)?;
        let mut search = Search::new(self.settings.accept_tolerance);
        let runs = self.phase_one(x, &guesses)?;
        for (i, run) in runs {
            search.merge_start(i, run?, &guesses[i]);
        }
        self.continue_unfinished(x, &mut search);
        if self.settings.multistart_swaps {
            self.swap_polish(x, &mut search);
        }
        self.polish(x, &mut search);
        let best = search.best.ok_or_else(|| {
            Error::NoAdmissibleInput("no feasible sequence found from any start".into())
        })?;
        let (_, states) = self.ocp.evaluate(x, &best.inputs)?;
        Ok(Solution {
            inputs: best.inputs,
            states,
            cost: best.eval.cost,
            max_violation: best.eval.max_violation,
            sqp: best.report,
            starts: guesses.len(),
            converged_starts: search.converged,
            total_iterations: search.total_iterations,
            solve_time: start.elapsed(),
            heading_shift: 0.0,
            from_guess: best.from_guess,
        })
    }

    /// Phase 1: first the structured guesses (the first `len - multistart_perturbations`
    /// guesses) with the cap `multistart_iterations`, then the random perturbations with the cap
    /// `multistart_perturbation_iterations`, each of which stops as a duplicate once it comes
    /// within `multistart_duplicate_radius` of a minimum a structured run converged to. Each
    /// part runs on `multistart_threads` threads (at most the machine's parallelism); the runs
    /// of a part are independent and returned in guess order, so the result does not depend on
    /// the number of threads.
    fn phase_one(
        &mut self,
        x: &State,
        guesses: &[Vec<Input>],
    ) -> Result<Vec<(usize, Result<StartRun>)>> {
        let structured = guesses
            .len()
            .saturating_sub(self.settings.multistart_perturbations);
        let cap = self.settings.multistart_iterations;
        let mut runs = self.run_part(x, guesses, 0..structured, cap, &[], [0.0; 2])?;
        // the minima of the structured runs, for the duplicate test of the perturbations
        let mut minima = Vec::new();
        if self.settings.multistart_duplicate_radius > 0.0 {
            for r in runs.iter().filter_map(|(_, r)| r.as_ref().ok()) {
                if r.report.status == SqpStatus::Converged {
                    minima.extend_from_slice(&r.inputs);
                }
            }
        }
        let uset = self.ocp.input_set();
        let rel = self.settings.multistart_duplicate_radius;
        let radius = [
            rel * 0.5 * uset.limit(),
            rel * self
                .ocp
                .turn_rate_set()
                .max_turn_rate()
                .min(uset.limit() / uset.track_width()),
        ];
        let cap = self.settings.multistart_perturbation_iterations;
        let rest = self.run_part(x, guesses, structured..guesses.len(), cap, &minima, radius);
        runs.extend(rest?);
        Ok(runs)
    }

    /// The phase-1 runs of the guesses `part` with the iteration cap `cap`, on
    /// `multistart_threads` threads, each run stopping as a duplicate within `radius` of one of
    /// `minima` (see [`Controller::phase_one`]; every solver, the helpers created here included,
    /// gets the same minima, and none keeps them afterwards).
    fn run_part(
        &mut self,
        x: &State,
        guesses: &[Vec<Input>],
        part: Range<usize>,
        cap: usize,
        minima: &[Input],
        radius: [f64; 2],
    ) -> Result<Vec<(usize, Result<StartRun>)>> {
        let parallel = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = self
            .settings
            .multistart_threads
            .min(parallel)
            .min(part.len())
            .max(1);
        let deadline = self.deadline;
        let limits = RunLimits { cap, deadline };
        while self.helpers.len() + 1 < threads {
            self.helpers
                .push(SqpSolver::new(&self.ocp, self.settings.sqp)?);
        }
        self.solver.set_known_minima(minima, radius);
        for h in &mut self.helpers {
            h.set_deadline(deadline);
            h.set_known_minima(minima, radius);
        }
        // thread t runs the guesses lo + t, lo + t + threads, ...: the helpers on spawned
        // threads, the controller's own solver on this one (with one thread nothing is spawned)
        let (ocp, solver) = (&self.ocp, &mut self.solver);
        let helpers = &mut self.helpers[..threads - 1];
        let mut runs = std::thread::scope(|scope| {
            let handles: Vec<_> = helpers
                .iter_mut()
                .enumerate()
                .map(|(h, s)| {
                    let part = part.start + h + 1..part.end;
                    scope.spawn(move || run_starts(s, ocp, x, guesses, part, threads, limits))
                })
                .collect();
            let mut runs = run_starts(solver, ocp, x, guesses, part.clone(), threads, limits);
            for h in handles {
                match h.join() {
                    Ok(r) => runs.extend(r),
                    Err(_) => {
                        return Err(Error::NoAdmissibleInput(
                            "internal error: a multistart thread panicked".into(),
                        ))
                    }
                }
            }
            Ok(runs)
        })?;
        self.solver.set_known_minima(&[], radius);
        for h in &mut self.helpers {
            h.set_known_minima(&[], radius);
        }
        runs.sort_by_key(|(i, _)| *i);
        Ok(runs)
    }

    /// Phase 2: continue the most promising unfinished runs (no more expensive than the best so
    /// far: the best itself may be an unfinished run, and it is then finished).
    fn continue_unfinished(&mut self, x: &State, search: &mut Search) {
        let tol = search.tol;
        let mut unfinished = std::mem::take(&mut search.unfinished);
        unfinished.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        for run in unfinished.iter().take(MULTISTART_CONTINUED) {
            if past(self.deadline) || search.best.as_ref().is_some_and(|b| run.cost > b.eval.cost) {
                break;
            }
            // the unfinished run that is the best so far: its converged continuation replaces it
            // even if a little more expensive (it is the same local solution, now feasible to
            // the SQP tolerance instead of only to the accept tolerance): by the value accuracy,
            // plus what the unfinished iterate's violation can buy to first order (the
            // multipliers' l1 norm times the violation; an iterate 1.2e-8 off the terminal
            // equality was 1.1e-8 relative below its minimum, tests/multistart.rs)
            let finishing_best = search.best_run == Some(run.guess);
            let rep = self.solver.run(
                x,
                &run.inputs,
                Some(&run.states),
                self.settings.sqp.max_iterations,
                WarmMultipliers::Zero,
            );
            search.total_iterations += rep.iterations;
            let e = self
                .ocp
                .rollout_eval(x, self.solver.inputs(), &mut self.trial_x);
            let gain = self.solver.rollout_multiplier_l1();
            let refines_best = finishing_best
                && rep.status == SqpStatus::Converged
                && admissible(&e, tol)
                && search.best.as_ref().is_some_and(|b| {
                    e.cost
                        <= b.eval.cost
                            + CONTINUATION_COST_SLACK * b.eval.cost.abs().max(1.0)
                            + gain * b.eval.max_violation
                });
            if refines_best || search.better(&e) {
                search.best = Some(Candidate::run(e, self.solver.inputs(), rep));
                search.best_run = None;
            }
        }
    }

    /// Swap polish: re-solve from the best result with the inputs `k` and `k + 1` exchanged,
    /// for every `k + 1 < N` (like the polish, each run with `sqp.max_iterations`). A
    /// neighbouring local minimum often makes the same saturated turn one step earlier or later
    /// (on the paper setup at N = 5 up to 1e-4 cheaper, and out of reach of the random
    /// perturbations).
    fn swap_polish(&mut self, x: &State, search: &mut Search) {
        let Some(base) = search.best.as_ref().map(|b| b.inputs.clone()) else {
            return;
        };
        let mut g = base.clone();
        for k in 0..self.ocp.horizon().saturating_sub(1) {
            if past(self.deadline) {
                return;
            }
            g.copy_from_slice(&base);
            g.swap(k, k + 1);
            self.resolve_from(x, &g, search);
        }
    }

    /// Polish: small seeded perturbations of the best result, re-solved, to leave saddle points
    /// and slowly converging stretches of the best basin.
    fn polish(&mut self, x: &State, search: &mut Search) {
        let Some(base) = search.best.as_ref().map(|b| b.inputs.clone()) else {
            return;
        };
        let uset = self.ocp.input_set();
        let turn = self.ocp.turn_rate_set().max_turn_rate();
        let (s1, s2) = (
            MULTISTART_POLISH_NOISE * 0.5 * uset.limit(),
            MULTISTART_POLISH_NOISE * turn.min(uset.limit() / uset.track_width()),
        );
        let mut rng = SplitMix64::new(self.settings.multistart_seed.rotate_left(7) ^ state_seed(x));
        for _ in 0..self.settings.multistart_polish {
            if past(self.deadline) {
                break;
            }
            let mut g = base.clone();
            rng.perturb(&mut g, s1, s2, turn);
            self.resolve_from(x, &g, search);
        }
    }

    /// One polishing solve: the SQP from `guess` with `sqp.max_iterations`; its result replaces
    /// the best if it is better ([`Search::better`]).
    fn resolve_from(&mut self, x: &State, guess: &[Input], search: &mut Search) {
        let rep = self.solver.run(
            x,
            guess,
            None,
            self.settings.sqp.max_iterations,
            WarmMultipliers::Zero,
        );
        search.total_iterations += rep.iterations;
        let e = self
            .ocp
            .rollout_eval(x, self.solver.inputs(), &mut self.trial_x);
        if search.better(&e) {
            search.best = Some(Candidate::run(e, self.solver.inputs(), rep));
        }
    }

    /// Build the shifted candidate of Theorem 6 from the current plan into `cand_u`.
    fn shift_plan(&mut self) {
        let mut out = std::mem::take(&mut self.cand_u);
        self.shift_plan_into(&mut out);
        self.cand_u = out;
    }

    /// The shift of Theorem 6 of the current plan into `out`.
    fn shift_plan_into(&self, out: &mut [Input]) {
        let n = self.ocp.horizon();
        let m = self.ocp.steps();
        let un = self.plan_u[n];
        let uset = self.ocp.input_set();
        if uset.contains(&un, SET_TOL) {
            // (u_1, ..., u_{N+3}, 0)
            out[..m - 1].copy_from_slice(&self.plan_u[1..m]);
            out[m - 1] = Input::zeros();
        } else {
            // (u_1, ..., u_{N-1}, alpha u_N, (1 - alpha) u_N, u_{N+1}, ..., u_{N+3})
            let alpha = uset.boundary_scaling(&un).unwrap_or(1.0);
            out[..n - 1].copy_from_slice(&self.plan_u[1..n]);
            out[n - 1] = un * alpha;
            out[n] = un * (1.0 - alpha);
            out[n + 1..m].copy_from_slice(&self.plan_u[n + 1..m]);
        }
    }

    /// The certified candidate of a warm step from `xs` (in the OCP frame) into
    /// `cand_u`/`cand_x`: the previous plan shifted with the split of Theorem 6 and rolled out
    /// from `xs`, if it is an admissible continuation (checked at every step: a measured state
    /// that differs from the predicted one, or a plan that ends slightly off x*, can make it
    /// fail; if only its end misses x*, its terminal inputs are corrected first, by
    /// `Ocp::correct_terminal` and, if that fails or leaves the sets, by
    /// `Ocp::correct_terminal_truncated`); otherwise, and at steps that are not nominal, the
    /// cheapest of it and the admissible Lemma 2 guesses (24) from `xs` (and, near x*, the
    /// guesses (24) ending with a near-target maneuver, `maneuver::near_target_maneuvers`, and
    /// with the position within `accept_tolerance` of x* the turn on the spot,
    /// `maneuver::turn_in_place`). Lemma 2 guarantees a guess for every `xs` in X∩E.
    /// At a nominal step the shift (corrected or not, a continuation or not) is also the base
    /// of the SQP's warm start, in `base_u`/`base_x`: it is closer to the solution than a guess
    /// (24) (unless the SQP resumes a waiting step's iterate, see [`Controller`]).
    fn certified_candidate(&mut self, xs: &State, nominal: bool) -> Result<SequenceEval> {
        let tol = self.settings.accept_tolerance;
        self.shift_plan();
        let mut shifted = self.ocp.rollout_eval(xs, &self.cand_u, &mut self.cand_x);
        // a measured state off the predicted one can carry the maneuver off x*
        if let Some(e) = repair_terminal(
            &self.ocp,
            xs,
            &shifted,
            tol,
            [&mut self.cand_u, &mut self.guess_u],
            [&mut self.cand_x, &mut self.trial_x],
        ) {
            shifted = e;
        }
        if nominal {
            // the warm start of a nominal step is the shift, admissible or not
            self.base_u.copy_from_slice(&self.cand_u);
            self.base_x.copy_from_slice(&self.cand_x);
        }
        let mut best = admissible_continuation(&shifted, tol).then_some(shifted);
        if nominal && best.is_some() {
            return Ok(shifted);
        }
        // the maneuvers and each guess (24) in reused buffers: no allocation
        let mut ms = std::mem::take(&mut self.maneuver_buf);
        let mut near = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        let (found, count) = self.terminal_maneuvers(xs, &mut ms, &mut near);
        for mv in &ms {
            self.try_guess_24(xs, &mv.inputs, &mut best);
        }
        // parked beside x* by less than the terminal tolerance: the turn on the spot
        if (xs.xy() - self.ocp.target().xy()).amax() <= tol {
            turn_in_place(
                xs,
                self.ocp.target(),
                self.ocp.model().dt(),
                &mut self.guess_u,
            );
            self.try_sequence(xs, &mut best);
        }
        // near the target also the near-target maneuvers (cheaper than Lemma 2's there)
        for mv in &near[..count] {
            self.try_guess_24(xs, mv, &mut best);
        }
        self.maneuver_buf = ms;
        if best.is_none() {
            found?;
        }
        best.ok_or_else(|| {
            Error::NoAdmissibleInput(format!(
                "no admissible Lemma 2 guess (24) from ({}, {}, {}) (numerical breakdown; \
                 Lemma 2 guarantees one in X∩E)",
                xs[0], xs[1], xs[2]
            ))
        })
    }

    /// The cheapest admissible prompt guess from `xs` (`maneuver::prompt_guess_into`: the moves
    /// of the waiting candidate in `cand_u` after its leading zero inputs, and every Lemma 2
    /// and near-target maneuver from `xs`, started at once), into `cand_u`/`cand_x` if it is
    /// cheaper than `bound`. For a fallback that would wait where no SQP step could be taken
    /// (see `apply_warm`). At most `1 + MAX_MANEUVERS + MAX_NEAR_TARGET` rollouts, in reused
    /// buffers.
    fn prompt_candidate(&mut self, xs: &State, bound: f64) -> Option<SequenceEval> {
        let mut best: Option<SequenceEval> = None;
        // the candidate's own moves (a guess (24), or a shift of one that still waits)
        let waits = self
            .cand_u
            .iter()
            .take_while(|u| **u == Input::zeros())
            .count();
        let mut moves = std::mem::take(&mut self.moves_u);
        let len = self.cand_u.len() - waits;
        moves[..len].copy_from_slice(&self.cand_u[waits..]);
        let mut ms = std::mem::take(&mut self.maneuver_buf);
        let mut near = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        // an error leaves no Lemma 2 maneuver: the candidate's own moves and the near-target ones
        let (_, count) = self.terminal_maneuvers(xs, &mut ms, &mut near);
        if waits > 0 && len > 0 {
            self.try_prompt(xs, &moves[..len], bound, &mut best);
        }
        for mv in ms
            .iter()
            .map(|mv| &mv.inputs[..])
            .chain(near[..count].iter().map(|mv| &mv[..]))
        {
            self.try_prompt(xs, mv, bound, &mut best);
        }
        self.maneuver_buf = ms;
        self.moves_u = moves;
        best
    }

    /// The terminal maneuvers from `xs` that a warm step's candidates try: the Lemma 2
    /// maneuvers into `ms` (with `maneuvers_into`'s result; on an error `ms` holds none) and
    /// the near-target maneuvers into `near`, whose count is returned.
    fn terminal_maneuvers(
        &self,
        xs: &State,
        ms: &mut Vec<Maneuver>,
        near: &mut [[Input; 4]; MAX_NEAR_TARGET],
    ) -> (Result<()>, usize) {
        let (target, dt) = (self.ocp.target(), self.ocp.model().dt());
        let found = maneuvers_into(
            xs,
            target,
            dt,
            self.ocp.turn_rate_set(),
            self.ocp.workspace(),
            ms,
        );
        (found, near_target_maneuvers(xs, target, dt, near))
    }

    /// The prompt guess of `moves` (`maneuver::prompt_guess_into`) becomes the candidate
    /// (`cand_u`/`cand_x`, `best`) if it fits, is admissible and is cheaper than `best` and
    /// `bound`.
    fn try_prompt(
        &mut self,
        xs: &State,
        moves: &[Input],
        bound: f64,
        best: &mut Option<SequenceEval>,
    ) {
        let n = self.ocp.horizon();
        if !prompt_guess_into(moves, self.ocp.input_set(), n, &mut self.guess_u) {
            return;
        }
        let e = self.ocp.rollout_eval(xs, &self.guess_u, &mut self.trial_x);
        if admissible(&e, self.settings.accept_tolerance) && e.cost < best.map_or(bound, |b| b.cost)
        {
            *best = Some(e);
            self.cand_u.copy_from_slice(&self.guess_u);
            self.cand_x.copy_from_slice(&self.trial_x);
        }
    }

    /// The guess (24) from `xs` with the terminal maneuver `terminal` (stay at `xs` for N steps,
    /// then the maneuver), in `guess_u`/`trial_x`: it becomes the candidate (`cand_u`/`cand_x`,
    /// `best`) if it is admissible and cheaper than `best`.
    fn try_guess_24(&mut self, xs: &State, terminal: &[Input; 4], best: &mut Option<SequenceEval>) {
        let n = self.ocp.horizon();
        self.guess_u[..n]
            .iter_mut()
            .for_each(|u| *u = Input::zeros());
        self.guess_u[n..].copy_from_slice(terminal);
        self.try_sequence(xs, best);
    }

    /// The sequence in `guess_u` from `xs` becomes the candidate (`cand_u`/`cand_x`, `best`) if
    /// it is admissible and cheaper than `best`.
    fn try_sequence(&mut self, xs: &State, best: &mut Option<SequenceEval>) {
        // a sequence not cheaper than the best so far is never taken: its rollout may stop early
        let bound = best.map_or(f64::INFINITY, |b| b.cost);
        let Some(e) = self
            .ocp
            .rollout_eval_below(xs, &self.guess_u, &mut self.trial_x, bound)
        else {
            return;
        };
        if admissible(&e, self.settings.accept_tolerance) && best.is_none_or(|b| e.cost < b.cost) {
            *best = Some(e);
            self.cand_u.copy_from_slice(&self.guess_u);
            self.cand_x.copy_from_slice(&self.trial_x);
        }
    }

    /// The feedback law (19): the first input of the (certified) optimal sequence at `x`.
    ///
    /// # Errors
    /// `x` not finite, outside X, or (with heading normalization off) outside E.
    pub fn step(&mut self, x: &State) -> Result<Input> {
        self.step_report(x).map(|r| r.input)
    }

    /// Like [`Controller::step`], returning the full report.
    ///
    /// # Errors
    /// As [`Controller::step`].
    pub fn step_report(&mut self, x: &State) -> Result<StepReport> {
        let start = Instant::now();
        self.start_budget(start);
        // a failed step leaves no report behind
        self.last = None;
        let (xs, shift, projection) = self.normalize("x", x)?;
        // previous plan, expressed in the current heading frame
        let mut pred = self.plan_x[1];
        pred[2] += self.plan_shift - shift;
        let nominal = self.have_plan && (pred - xs).amax() <= self.settings.nominal_tolerance;
        // an iterate to resume is in the plan's frame
        self.resume &= self.plan_shift == shift;
        let mut report = if self.have_plan {
            let cand = self.certified_candidate(&xs, nominal).inspect_err(|_| {
                // no SQP ran: what it would resume is two samples old
                self.resume = false;
            })?;
            let rep = self.warm_solve(&xs, &pred, nominal);
            self.apply_warm(&xs, nominal, &cand, rep)
        } else {
            self.apply_cold(&xs)?
        };
        self.plan_shift = shift;
        self.have_plan = true;
        report.heading_shift = shift;
        report.projection = projection;
        report.solve_time = start.elapsed();
        self.last = Some(report);
        Ok(report)
    }

    /// A cold step: the multistart's solution becomes the plan.
    fn apply_cold(&mut self, xs: &State) -> Result<StepReport> {
        self.resume = false;
        let sol = self.multistart(xs)?;
        self.plan_u.copy_from_slice(&sol.inputs);
        self.plan_x.copy_from_slice(&sol.states);
        Ok(StepReport {
            input: sol.inputs[0],
            value: sol.cost,
            candidate_cost: sol.cost,
            path: StepPath::Cold,
            nominal: false,
            sqp: sol.sqp,
            max_violation: sol.max_violation,
            heading_shift: 0.0,
            projection: 0.0,
            solve_time: Duration::ZERO,
            beta_satisfies_theorem: self.beta_ok(),
        })
    }

    /// Whether `beta >= q/r` (Lemma 5 / Theorem 6).
    fn beta_ok(&self) -> bool {
        self.constants.beta_satisfies_theorem(self.ocp.spec().beta)
    }

    /// The warm SQP solve of a step from `xs`, `pred` being the state the plan predicted.
    ///
    /// Nominal: from the shift (`base_u`/`base_x`, set by [`Controller::certified_candidate`])
    /// plus the previous step's correction (the predicted warm start). Otherwise re-anchored at
    /// the measured state as a multiple-shooting start: the previous plan's inputs shifted as in
    /// Theorem 6 with the states they predict (their rollout from `pred`), plus the previous
    /// correction, and `x_0 = xs`. Only the first
    /// defect carries the disturbance; a rollout from `xs` instead would carry it, amplified,
    /// into every node (multiple shooting accepts the infeasible start, and the certified
    /// candidate stays the cheaper admissible one of the re-anchored shift and the guesses (24)).
    /// After a step that waited with its SQP cut off, either way from that SQP's iterate instead
    /// (`resume`). Close to x* (but not parked at it), either way from the leading-order
    /// prediction where it passes its gate ([`ControllerSettings::near_target_start`]).
    fn warm_solve(&mut self, xs: &State, pred: &State, nominal: bool) -> SqpReport {
        let cap = if self.settings.real_time {
            1
        } else {
            self.settings.warm_max_iterations
        };
        if !nominal {
            let mut b = std::mem::take(&mut self.base_u);
            self.shift_plan_into(&mut b);
            self.base_u = b;
            self.ocp
                .model()
                .rollout_into(pred, &self.base_u, &mut self.base_x);
        }
        // a step that is not nominal adds the correction only if it is smooth (see
        // `CORRECTION_SMOOTHNESS`)
        self.resumed = self.resume;
        self.resume = false;
        // the SQP starts from xs moved onto C if it lies outside (within SET_TOL: used as it
        // is, see link 2), so that its OCP starts feasible; the result is certified from xs
        let ws = self.ocp.workspace();
        let mut start = *xs;
        if ws.max_constraint(&xs.xy()) > 0.0 {
            let p = ws.nearest_point(&xs.xy());
            start[0] = p[0];
            start[1] = p[1];
        }
        // close to x* a step starts from the leading-order prediction; a nominal one too
        // unless parked at x* (there the receding horizon asks for a new maneuver at every
        // step, which the shift of the last one predicts worse)
        let near = !self.resumed
            && self.settings.near_target_start
            && (!nominal || (start - *self.ocp.target()).amax() > self.settings.accept_tolerance)
            && self.near_target_start(&start);
        let predict = !self.resumed
            && !near
            && self.settings.warm_start_prediction
            && self.have_corr
            && (nominal || self.corr_smooth);
        if near {
            // guess_u, guess_x set by near_target_start
        } else if self.resumed {
            self.guess_u.copy_from_slice(&self.resume_u);
            self.guess_x.copy_from_slice(&self.resume_x);
        } else {
            self.guess_u.copy_from_slice(&self.base_u);
            self.guess_x.copy_from_slice(&self.base_x);
        }
        if predict {
            for (g, c) in self.guess_u.iter_mut().zip(&self.corr_u) {
                *g += c;
            }
            for (g, c) in self.guess_x.iter_mut().zip(&self.corr_x) {
                *g += c;
            }
        }
        let multipliers = if self.resumed {
            WarmMultipliers::Kept
        } else if near {
            WarmMultipliers::Estimated
        } else if predict {
            WarmMultipliers::Predicted
        } else {
            WarmMultipliers::Shifted
        };
        // real-time: a QP proved infeasible by its shortcut ends the step (the candidate)
        self.solver
            .set_elastic_after_shortcut(!self.settings.real_time);
        // the converged mode takes its QP steps in full (the result is applied only if
        // certified); the real-time mode's one step keeps the line search
        self.solver
            .set_full_warm_steps(self.settings.warm_full_steps && !self.settings.real_time);
        self.sqp_start_offset = start - xs;
        let report = self
            .solver
            .run(&start, &self.guess_u, Some(&self.guess_x), cap, multipliers);
        self.solver.set_elastic_after_shortcut(true);
        self.solver.set_full_warm_steps(false);
        report
    }

    /// The leading-order prediction near x* as the warm start of a warm step
    /// (into `guess_u`, with its rollout from `start` in `guess_x`; see
    /// [`ControllerSettings::near_target_start`]): true if it applies, that is if the
    /// leading-order problem was solved (a root of the secular equation or its hard case), the
    /// plan's heading stays within [`NEAR_TARGET_HEADING`] of the
    /// target's and the plan keeps every inequality of (18), the walls of C with a slack of at
    /// least the plan's extent about x* (the leading order knows no constraint), after its free
    /// inputs beyond U were scaled onto the boundary of U and, if any was, its terminal inputs
    /// corrected to end at x* ([`Ocp`]'s terminal correction).
    fn near_target_start(&mut self, start: &State) -> bool {
        let Some(near) = self.near.as_mut() else {
            return false;
        };
        if (start[2] - self.ocp.target()[2]).abs() > NEAR_TARGET_HEADING
            || near.predict(start, &mut self.guess_u).is_none()
        {
            return false;
        }
        let ocp = &self.ocp;
        let dt = ocp.model().dt();
        // the leading order knows no wheel-speed limit: free inputs beyond U are scaled onto
        // its boundary (a start on the face the optimum has active; U is linear in u, so the
        // QP holds it exactly), and the four terminal inputs are corrected by Gauss–Newton to
        // end the scaled plan at x* again (whether or not to tolerance: the SQP finishes it).
        // Refusing such predictions left those steps to the re-anchored shift of a much
        // smaller maneuver (N = 1, sigma = 1e-2: up to 10 SQP iterations, 27 of 885 steps 6
        // or more; scaled alone, without the correction, the start was worse in some)
        let uset = ocp.input_set();
        let mut scaled = false;
        for u in &mut self.guess_u[..ocp.horizon()] {
            if let Some(alpha) = uset.boundary_scaling(u).filter(|a| *a < 1.0) {
                *u *= alpha;
                scaled = true;
            }
        }
        // the heading test below, over the free inputs first: the correction leaves them as
        // they are, so a plan whose free inputs fail it is refused before the correction's
        // rollouts (the same decision as testing after it)
        let limit_crossed = |inputs: &[Input]| {
            let mut phi = start[2] - ocp.target()[2];
            inputs.iter().any(|u| {
                phi += dt * u[1];
                phi.abs() > NEAR_TARGET_HEADING
            })
        };
        if scaled && limit_crossed(&self.guess_u[..ocp.horizon()]) {
            return false;
        }
        if scaled {
            // (leaves guess_x the rollout of the corrected inputs, which stay finite)
            ocp.correct_terminal(
                start,
                &mut self.guess_u,
                &mut self.guess_x,
                TERMINAL_CORRECTIONS,
            );
        } else {
            ocp.model()
                .rollout_into(start, &self.guess_u, &mut self.guess_x);
        }
        // a non-finite prediction stays non-finite through the scaling (inf * 0 is NaN), and
        // NaN would pass the tests below (the set tests fold with max)
        if !self.guess_u.iter().all(|u| u.iter().all(|v| v.is_finite()))
            || !self.guess_x.iter().all(|x| x.iter().all(|v| v.is_finite()))
        {
            return false;
        }
        if limit_crossed(&self.guess_u) {
            return false;
        }
        // the plan's extent about x*: the walls must keep at least that much slack from every
        // state and every g of (12) (a target on or near a wall has inequality rows active
        // at the optimum, which the leading order knows nothing of)
        let target = ocp.target().xy();
        let extent = self
            .guess_x
            .iter()
            .fold(0.0_f64, |m, x| m.max((x.xy() - target).amax()));
        let ws = ocp.workspace();
        (0..ocp.steps()).all(|k| {
            let (x, u) = (&self.guess_x[k], &self.guess_u[k]);
            // (the free inputs are in U: scaled above, on its boundary up to rounding)
            ocp.turn_rate_set().violation(u) <= 0.0
                && aux_point_defined(dt, u)
                && ws.max_constraint(&aux_point_unchecked(dt, x, u)) <= -extent
                && ws.max_constraint(&self.guess_x[k + 1].xy()) <= -extent
                && ocp.heading_set().violation(&self.guess_x[k + 1]) <= 0.0
        })
    }

    /// Apply the SQP result if it is admissible and cheaper than the candidate (or converged and
    /// not more expensive), else the candidate; record the correction that predicts the next
    /// step's warm start.
    fn apply_warm(
        &mut self,
        xs: &State,
        nominal: bool,
        cand: &SequenceEval,
        rep: SqpReport,
    ) -> StepReport {
        // the result: the SQP's inputs, in real-time mode with the terminal correction
        self.result_u.copy_from_slice(self.solver.inputs());
        // (only after a QP step: IterationLimit at the one-iteration cap; after an infeasible QP,
        // a failed line search or the deadline the iterate is the warm start itself)
        let corrected = self.settings.real_time
            && rep.status == SqpStatus::IterationLimit
            && self.ocp.correct_terminal(
                xs,
                &mut self.result_u,
                &mut self.trial_x,
                REAL_TIME_CORRECTIONS,
            );
        let mut e = self.ocp.rollout_eval(xs, &self.result_u, &mut self.trial_x);
        let tol = self.settings.accept_tolerance;
        // the converged mode: an SQP cut off (cap or time budget) whose iterate misses only the
        // terminal equality gets the candidate's terminal repair (certified below like any result; not
        // `acceptable`, so no prediction is taken from it)
        if !self.settings.real_time
            && matches!(rep.status, SqpStatus::IterationLimit | SqpStatus::TimeLimit)
        {
            if let Some(r) = repair_terminal(
                &self.ocp,
                xs,
                &e,
                tol,
                [&mut self.result_u, &mut self.guess_u],
                [&mut self.trial_x, &mut self.guess_x],
            ) {
                e = r;
            }
        }
        let acceptable = rep.status == SqpStatus::Converged || corrected;
        // no less strict than the candidate: at a nominal step with an admissible candidate the
        // result must be admissible (so the plans of an undisturbed loop stay admissible, as
        // Theorem 6's shift needs); otherwise a continuation, as the candidate is
        let fits = if nominal && admissible(cand, tol) {
            admissible(&e, tol)
        } else {
            admissible_continuation(&e, tol)
        };
        let use_sqp = fits && (e.cost < cand.cost || (acceptable && e.cost <= cand.cost));
        // the correction of this step (result minus the warm start's base) predicts the next
        // one (only from a converged solve; in real-time mode also from a corrected one-QP
        // result, with its rollout as the states)
        let had_corr = self.have_corr;
        if had_corr {
            self.prev_corr_u.copy_from_slice(&self.corr_u);
        }
        self.have_corr = use_sqp && acceptable && !self.resumed;
        self.corr_smooth = false;
        if self.have_corr {
            for k in 0..self.base_u.len() {
                self.corr_u[k] = self.result_u[k] - self.base_u[k];
            }
            if had_corr {
                let size = self.corr_u.iter().fold(0.0_f64, |m, c| m.max(c.amax()));
                let change = self
                    .corr_u
                    .iter()
                    .zip(&self.prev_corr_u)
                    .fold(0.0_f64, |m, (a, b)| m.max((a - b).amax()));
                self.corr_smooth = change <= CORRECTION_SMOOTHNESS * size;
            }
            // the SQP's states start at its start (xs moved onto C), the unicycle's rollouts
            // are translation invariant: moved back by the offset they start from xs
            let (states, offset) = if corrected {
                (&self.trial_x[..], State::zeros())
            } else {
                (self.solver.states(), self.sqp_start_offset)
            };
            // the states relative to the base inputs rolled out from xs: a non-nominal base's
            // states start from the predicted state, and the plan the next step shifts already
            // carries the disturbance's effect, which the correction must not add again
            if !nominal {
                self.ocp
                    .model()
                    .rollout_into(xs, &self.base_u, &mut self.guess_x);
            }
            let reference = if nominal { &self.base_x } else { &self.guess_x };
            for ((c, s), x) in self.corr_x.iter_mut().zip(states).zip(reference) {
                *c = s - offset - x;
            }
        }
        // a fallback that waits (a guess (24)) where the budget left no time for a QP step:
        // nothing to resume, and the same would happen at every step (a robot whose shift an
        // offset carries over a wall stood still for good); the cheapest prompt guess instead
        let mut applied = *cand;
        if !use_sqp
            && rep.status == SqpStatus::TimeLimit
            && self.solver.steps() == 0
            && self.cand_u[0] == Input::zeros()
        {
            if let Some(p) = self.prompt_candidate(xs, cand.cost) {
                applied = p;
            }
        }
        let (path, value, viol) = if use_sqp {
            self.plan_u.copy_from_slice(&self.result_u);
            self.plan_x.copy_from_slice(&self.trial_x);
            (StepPath::Sqp, e.cost, e.max_violation)
        } else {
            self.plan_u.copy_from_slice(&self.cand_u);
            self.plan_x.copy_from_slice(&self.cand_x);
            (StepPath::Fallback, applied.cost, applied.max_violation)
        };
        // the robot waits and the SQP was cut off (cap or time budget): the next step goes on
        // from its iterate (same OCP up to the measured offset), so that its iterations add up
        self.resume = !use_sqp
            && matches!(rep.status, SqpStatus::IterationLimit | SqpStatus::TimeLimit)
            && self.plan_u[0] == Input::zeros();
        if self.resume {
            self.resume_u.copy_from_slice(self.solver.inputs());
            self.resume_x.copy_from_slice(self.solver.states());
        }
        StepReport {
            input: self.plan_u[0],
            value,
            candidate_cost: cand.cost,
            path,
            nominal,
            sqp: rep,
            max_violation: viol,
            heading_shift: 0.0,
            projection: 0.0,
            solve_time: Duration::ZERO,
            beta_satisfies_theorem: self.beta_ok(),
        }
    }
}

/// One phase-1 multistart run: the guess's own rollout, the SQP report, and the SQP result
/// (rollout, inputs, multiple-shooting states).
struct StartRun {
    guess: SequenceEval,
    report: SqpReport,
    result: SequenceEval,
    inputs: Vec<Input>,
    states: Vec<State>,
    /// Stopped near a minimum of a structured run (see [`Controller::phase_one`]).
    duplicate: bool,
}

/// Run the guesses `part.start, part.start + stride, ...` on `solver` (one multistart thread).
fn run_starts(
    solver: &mut SqpSolver,
    ocp: &Ocp,
    x: &State,
    guesses: &[Vec<Input>],
    part: Range<usize>,
    stride: usize,
    limits: RunLimits,
) -> Vec<(usize, Result<StartRun>)> {
    let RunLimits { cap, deadline } = limits;
    let mut out = Vec::with_capacity(part.len() / stride + 1);
    for i in part.step_by(stride) {
        let run = ocp.evaluate(x, &guesses[i]).and_then(|(guess, states)| {
            if past(deadline) {
                // out of time: the guess stands for itself (it is a candidate anyway)
                return Ok(StartRun {
                    guess,
                    report: SqpReport::not_run(guess.cost, guess.max_violation),
                    result: guess,
                    inputs: guesses[i].clone(),
                    states,
                    duplicate: false,
                });
            }
            let report = solver.run(x, &guesses[i], None, cap, WarmMultipliers::Zero);
            let (result, _) = ocp.evaluate(x, solver.inputs())?;
            Ok(StartRun {
                guess,
                report,
                result,
                inputs: solver.inputs().to_vec(),
                states: solver.states().to_vec(),
                duplicate: solver.stopped_as_duplicate(),
            })
        });
        out.push((i, run));
    }
    out
}

/// Iteration cap and deadline of the phase-1 multistart runs.
#[derive(Debug, Clone, Copy)]
struct RunLimits {
    cap: usize,
    deadline: Option<Instant>,
}

/// Whether `deadline` has passed.
fn past(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// The motions of a Lemma 2 maneuver as `(is_rotation, amount)` (rad or m), consecutive steps of
/// the same kind merged.
fn segments(m: &Maneuver, dt: f64) -> Vec<(bool, f64)> {
    let mut segs: Vec<(bool, f64)> = Vec::with_capacity(4);
    for u in &m.inputs {
        let (rot, amount) = if u[0] == 0.0 {
            (true, u[1] * dt)
        } else {
            (false, u[0] * dt)
        };
        if amount == 0.0 {
            continue;
        }
        match segs.last_mut() {
            Some((r, a)) if *r == rot => *a += amount,
            _ => segs.push((rot, amount)),
        }
    }
    segs
}

/// Relative size of the random perturbations of the multistart (fraction of the largest
/// speed and turn rate of U∩D).
pub(crate) const MULTISTART_NOISE: f64 = 0.5;

/// A multistart candidate: the rollout of its inputs, the inputs, the SQP report of the run that
/// produced it, and whether it is an initial guess itself (feasible by construction).
struct Candidate {
    eval: SequenceEval,
    inputs: Vec<Input>,
    report: SqpReport,
    from_guess: bool,
}

impl Candidate {
    /// The result of an SQP run.
    fn run(eval: SequenceEval, inputs: &[Input], report: SqpReport) -> Self {
        Self {
            eval,
            inputs: inputs.to_vec(),
            report,
            from_guess: false,
        }
    }
}

/// A phase-1 run stopped at its iteration cap, kept for phase 2.
struct Unfinished {
    /// Cost of its rollout (the measure the candidates are ranked by).
    cost: f64,
    /// Index of the guess it started from.
    guess: usize,
    inputs: Vec<Input>,
    states: Vec<State>,
}

/// The state of a multistart: the best candidate so far, which guess's run it is (None: a guess
/// or a later run), the unfinished runs, and counts.
struct Search {
    tol: f64,
    best: Option<Candidate>,
    best_run: Option<usize>,
    unfinished: Vec<Unfinished>,
    converged: usize,
    total_iterations: usize,
}

impl Search {
    fn new(tol: f64) -> Self {
        Self {
            tol,
            best: None,
            best_run: None,
            unfinished: Vec::new(),
            converged: 0,
            total_iterations: 0,
        }
    }

    /// Whether `e` is admissible (to `tol`) and cheaper than the best candidate so far by more
    /// than the value accuracy of the SQP ([`CONTINUATION_COST_SLACK`] relative): of two minima
    /// that tie to that accuracy (mirror images, such as driving forward or backward around
    /// the same obstacle-free path), the one found first stays, whatever rounding says. Purely
    /// relative, so that near x* (values far below 1) a cheaper minimum still wins.
    fn better(&self, e: &SequenceEval) -> bool {
        admissible(e, self.tol)
            && self
                .best
                .as_ref()
                .is_none_or(|b| e.cost < b.eval.cost - CONTINUATION_COST_SLACK * b.eval.cost.abs())
    }

    /// Merge the phase-1 run of guess `i`: its result and the guess itself compete, and a run
    /// stopped at its cap close to feasibility is kept for phase 2.
    fn merge_start(&mut self, i: usize, run: StartRun, guess: &[Input]) {
        let rep = run.report;
        self.total_iterations += rep.iterations;
        if rep.status == SqpStatus::Converged {
            self.converged += 1;
        }
        if self.better(&run.result) {
            self.best = Some(Candidate::run(run.result, &run.inputs, rep));
            self.best_run = Some(i);
        }
        // a feasible guess is itself a candidate (the fallback of the fallback)
        if self.better(&run.guess) {
            self.best = Some(Candidate {
                eval: run.guess,
                inputs: guess.to_vec(),
                report: rep,
                from_guess: true,
            });
            self.best_run = None;
        }
        // a duplicate's minimum is already known: nothing to continue
        if rep.status == SqpStatus::IterationLimit
            && !run.duplicate
            && rep.max_violation <= UNFINISHED_MAX_VIOLATION
        {
            self.unfinished.push(Unfinished {
                cost: run.result.cost,
                guess: i,
                inputs: run.inputs,
                states: run.states,
            });
        }
    }
}

/// Whether a rolled-out sequence may be applied: the inequality constraints (input sets, X∩E,
/// g ∈ C) hold to [`SET_TOL`], so the closed loop never leaves the set its next state is checked
/// against, and the terminal equality holds to `tol` (the accept tolerance).
fn admissible(e: &SequenceEval, tol: f64) -> bool {
    e.inequality_violation <= SET_TOL && e.max_violation <= tol
}

/// Admissible as the continuation of a plan from a measured state: the first step (what the
/// robot drives now) to [`SET_TOL`], the rest of the plan and the terminal equality to `tol`
/// (`accept_tolerance`).
fn admissible_continuation(e: &SequenceEval, tol: f64) -> bool {
    e.first_step_violation <= SET_TOL && e.max_violation <= tol
}

/// The terminal repair of a sequence (`seq[0]`, rolled out from `xs` into `states[0]`, with
/// evaluation `e`) that fails only its terminal equality: Gauss-Newton on the four terminal
/// inputs puts its end back on x*, first the full-rank correction ([`Ocp::correct_terminal`]),
/// and where that fails or leaves the sets (where J is near rank 2 it may succeed with a huge
/// step) the truncated one ([`Ocp::correct_terminal_truncated`]). If a repaired sequence is an
/// admissible continuation it replaces `seq[0]`/`states[0]` and its evaluation is returned;
/// `seq[1]`/`states[1]` are scratch. Without allocation.
fn repair_terminal(
    ocp: &Ocp,
    xs: &State,
    e: &SequenceEval,
    tol: f64,
    seq: [&mut [Input]; 2],
    states: [&mut [State]; 2],
) -> Option<SequenceEval> {
    if !(e.first_step_violation <= SET_TOL
        && e.inequality_violation <= tol
        && e.max_violation > tol)
    {
        return None;
    }
    let [u, trial_u] = seq;
    let [x, trial_x] = states;
    for correct in [Ocp::correct_terminal, Ocp::correct_terminal_truncated] {
        trial_u.copy_from_slice(u);
        if !correct(ocp, xs, trial_u, trial_x, TERMINAL_CORRECTIONS) {
            continue;
        }
        let r = ocp.rollout_eval(xs, trial_u, trial_x);
        if admissible_continuation(&r, tol) {
            u.copy_from_slice(trial_u);
            x.copy_from_slice(trial_x);
            return Some(r);
        }
    }
    None
}

/// A warm step that is not nominal (a measured state that is not the predicted one) adds the
/// previous step's correction to its warm start only if that correction changed by at most
/// this fraction of its size (max-norm over the inputs) since the step before. Along a smooth
/// stretch of the loop the correction is systematic and brings the start close to the solution
/// (steps at least 0.2 from x* under sigma = 1e-3 state noise: 2.3 SQP iterations at N = 1
/// with it, 3.2 without, measured before the full warm steps); parked near x* under noise every
/// step re-plans a small maneuver and the correction is as random as the noise, and adding it
/// made 45 of 885 warm steps at N = 5 run to the iteration cap (3 without it, with the line
/// search of that build; 1 with full warm steps).
pub(crate) const CORRECTION_SMOOTHNESS: f64 = 0.5;

/// Unfinished multistart runs whose (multiple-shooting) violation is below this are continued.
pub(crate) const UNFINISHED_MAX_VIOLATION: f64 = 1e-2;
/// Relative cost increase allowed when the converged continuation of an unfinished best run
/// replaces it (the value accuracy the SQP tolerances are chosen for), besides the first-order
/// gain of the unfinished run's violation (see `Controller::continue_unfinished`).
pub(crate) const CONTINUATION_COST_SLACK: f64 = 1e-8;
/// How many unfinished multistart runs are continued to full convergence.
pub(crate) const MULTISTART_CONTINUED: usize = 3;

/// Largest heading magnitude (rad) of a measured state that Remark 3 reduces into E; at 1e9 rad
/// the spacing of f64 is 1.2e-7 rad, beyond it the reduced heading loses accuracy.
pub const MAX_STATE_HEADING: f64 = 1e9;

/// A seed from a state rounded to 1e-9, so that states that differ by rounding only (e.g. after
/// the heading shift of Remark 3) get the same polishing perturbations. (The phase-1
/// perturbations are seeded by the exact bits of the state: deterministic for a given state, but
/// different for states that differ in the last bit; kept so, because changing it would change
/// every cold solution.)
fn state_seed(x: &State) -> u64 {
    let q = |v: f64| ((v * 1e9).round() as i64) as u64;
    q(x[0]) ^ q(x[1]).rotate_left(21) ^ q(x[2]).rotate_left(42)
}

/// Relative size of the perturbations of the polishing phase of the multistart.
pub(crate) const MULTISTART_POLISH_NOISE: f64 = 0.05;

/// SplitMix64 (Steele, Lea, Flood 2014): a small, seedable generator for the multistart
/// perturbations, so the crate needs no random-number dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn new(seed: u64) -> Self {
        Self(seed)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
    /// Add Gaussian noise of size `s1` to every `u1` and `s2` to every `u2`, keeping `u2` in D
    /// (`|u2| <= turn`; g of (12) is defined for `|dt u2 / 2| < pi / 2` only).
    fn perturb(&mut self, inputs: &mut [Input], s1: f64, s2: f64, turn: f64) {
        for u in inputs.iter_mut() {
            u[0] += s1 * self.normal();
            u[1] = (u[1] + s2 * self.normal()).clamp(-turn, turn);
        }
    }
}

/// Lemma 2 maneuvers of the OCP from `x` (in the OCP frame).
fn lemma2(ocp: &Ocp, x: &State) -> Result<Vec<Maneuver>> {
    maneuvers(
        x,
        ocp.target(),
        ocp.model().dt(),
        ocp.turn_rate_set(),
        ocp.workspace(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SQP's feasibility correction along noisy closed loops (state noise of 1e-2, the
    /// disturbance that makes every step a re-anchored, non-nominal one): a controller with it
    /// and one without, both fed the states of the first one's loop, take the same steps
    /// (paths, values within the SQP's value accuracy, inputs within the state tolerance's
    /// size) in fewer SQP iterations.
    #[test]
    fn the_feasibility_correction_saves_qps_along_noisy_loops_and_changes_no_step() {
        for n in [1, 5] {
            let mut with =
                Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
            let mut without =
                Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
            without.solver.set_feasibility_correction(false);
            let mut noise = SplitMix64::new(0x5eed);
            let (mut its_with, mut its_without, mut worst_v, mut worst_u) =
                (0, 0, 0.0_f64, 0.0_f64);
            let mut corrected = 0;
            for x0 in [
                State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2),
                State::new(-1.5, -1.5, std::f64::consts::PI),
                State::new(1.5, -1.5, 0.0),
            ] {
                with.reset();
                without.reset();
                let mut x = x0;
                for k in 0..60 {
                    let a = with.step_report(&x).unwrap();
                    let b = without.step_report(&x).unwrap();
                    assert_eq!(a.path, b.path, "N = {n}, step {k} from {x:?}");
                    assert!(!b.sqp.feasibility_corrected);
                    if k > 0 {
                        its_with += a.sqp.iterations;
                        its_without += b.sqp.iterations;
                        corrected += usize::from(a.sqp.feasibility_corrected);
                    }
                    worst_v = worst_v.max((a.value - b.value).abs() / b.value.abs().max(1.0));
                    worst_u = worst_u.max((a.input - b.input).amax());
                    x = with.ocp().model().f(&x, &a.input);
                    x += State::new(noise.normal(), noise.normal(), noise.normal()) * 1e-2;
                    let p = with.ocp().workspace().nearest_point(&x.xy());
                    x[0] = p[0];
                    x[1] = p[1];
                }
            }
            // measured (the noise of `examples/warm_step_stats.rs`, one pass): 10 / 3 steps
            // corrected at N = 1 / 5, 430 / 433 SQP iterations against 440 / 436, values within
            // 1.4e-15 relative, inputs within 8e-9
            assert!(corrected >= 3, "N = {n}: {corrected} steps corrected");
            assert!(
                its_with + 3 <= its_without,
                "N = {n}: {its_with} SQP iterations with the correction, {its_without} without"
            );
            assert!(
                worst_v <= 1e-8,
                "N = {n}: values differ by {worst_v:e} relative"
            );
            assert!(worst_u <= 1e-6, "N = {n}: inputs differ by {worst_u:e}");
        }
    }

    #[test]
    fn a_cold_solve_uses_at_most_as_many_threads_as_the_machine_runs() {
        let settings = ControllerSettings {
            multistart_threads: MAX_MULTISTART_THREADS,
            ..Default::default()
        };
        let mut c = Controller::new(OcpSpec::paper(1), settings).unwrap();
        c.solve(&State::new(-1.5, 1.5, 1.0)).unwrap();
        let parallel = std::thread::available_parallelism().map_or(1, |n| n.get());
        // one solver per extra thread: 63 requested helpers would be 63 SQP workspaces
        assert!(
            c.helpers.len() < parallel.max(2),
            "{} helpers",
            c.helpers.len()
        );
    }
}
