//! The optimal control problem (18): `N + 4` input steps, stage cost `l` for `k < N` and `l_phi`
//! for the four terminal steps, `u_k ∈ U∩D` for `k < N` and `u_k ∈ D` afterwards, states
//! `x_1 .. x_{N+3}` in `X∩E`, `g(x_k, u_k) ∈ C` for every step, and `x_{N+4} = x*`.

use crate::cost::{StageCost, StageKind};
use crate::error::{check_all_finite, check_positive, Error, Result};
use crate::model::{Discretization, Input, Robot, State};
use crate::sets::{
    aux_point_defined, aux_point_unchecked, HeadingSet, InputSet, TurnRateSet, Workspace,
    TARGET_TOL,
};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Largest horizon accepted (the QP grows linearly with it; beyond this it is a typo).
pub const MAX_HORIZON: usize = 10_000;

/// Largest admissible magnitude of the target heading `x3*` (rad). Beyond it the heading
/// rounding (ulp ~ 1e-10 rad at 1e6 rad) approaches the controller's absolute tolerances; wrap
/// the target heading into `(-pi, pi]` instead.
pub const MAX_TARGET_HEADING: f64 = 1e6;

/// Largest admissible bound on one stage cost (see [`Ocp::new`]): weights, `beta` and `dt` whose
/// costs could exceed it would make the cost of (18) overflow (every sequence "infeasible").
pub const MAX_STAGE_COST: f64 = 1e100;

/// Relative eigenvalue cutoff of [`Ocp::correct_terminal_truncated`]: an eigen-direction of
/// `J J^T` is inverted only if its eigenvalue is at least this times the largest, so one
/// correction step asks for at most `1e4 |r| / sigma_max(J)` (singular values of `J` down to
/// 1e-4 of the largest); a direction below it (the lateral one at rest, where it is exactly
/// zero) is left alone.
pub const TERMINAL_RANK_CUTOFF: f64 = 1e-8;

/// Target of the terminal corrections ([`Ocp::correct_terminal`],
/// [`Ocp::correct_terminal_truncated`]), relative to `max(1, |x*|∞)`: `x_{N+4}` on x* to about
/// rounding, far below any acceptance tolerance (at least the SQP's feasibility tolerance,
/// 1e-9 by default).
pub const TERMINAL_CORRECTION_TOL: f64 = 1e-13;

/// Everything that defines OCP (18).
///
/// Units: lengths in metres, angles in radians, times in seconds; the state is
/// `(x1, x2, x3)` = position of the reference point (midpoint of the wheel axle) and heading
/// from the x1 axis (counter-clockwise), the input `(u1, u2)` = forward speed (m/s) and turn rate
/// (rad/s).
///
/// **Which set is which.** `workspace` is C, the room: the robot's footprint disk (radius
/// [`Robot::radius`]) must stay inside it. [`Ocp::workspace`] is the set (18) actually
/// constrains the reference point (and g of (12)) to: `C ⊖ disk` ([`Workspace::shrink`] by the
/// radius), which is C itself, bit for bit, for radius 0.
///
/// **Choosing the parameters** (docs/guide.md has a worked example):
/// - `dt`: the control period of the robot's loop (typically 0.05 to 0.5 s). Each step of (18)
///   spans `dt`; the terminal maneuver turns at most `eta pi / dt`.
/// - `horizon` `N`: 1 to 10 is the intended range (the paper's point: very short horizons
///   work). Longer horizons give cheaper closed loops, at a solve time that grows with `N`.
/// - `eta ∈ [0.5, 1)`: D of (11) bounds the turn rate of the four terminal steps by
///   `eta pi / dt`, i.e. `eta pi` rad per step (Lemma 2 needs a quarter turn, `eta >= 0.5`;
///   Lemma 1 needs `eta < 1`). The point g of (12) lies `(dt u1 / 2) tanc(dt u2 / 2)` ahead,
///   which grows without bound as `eta` nears 1: a large `eta` makes `g ∈ C` restrictive near
///   walls. 0.6 to 0.75 is a good start.
/// - `q` (`Q`, 3x3 SPD): weight of the pose error `x - x*` in the stage cost (5); its heading
///   entry trades heading against position errors (m² vs rad²).
/// - `r` (`R`, 2x2 SPD): weight of the input (speed in (m/s)², turn rate in (rad/s)²); larger
///   values give slower, smoother motion.
/// - `beta > 0`: the extra weight of the inputs of the four terminal steps (`l_phi`). Theorem 6
///   (the value decrease (25), hence convergence) is proven for `beta >= q/r` of (21)
///   ([`crate::auto_beta`] gives `1.01 q/r`); smaller values (the paper uses 10) often work
///   and are checked along every simulated loop, but carry no proof.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpSpec {
    /// The robot (wheel diameter, track width, wheel-speed limit, footprint radius).
    pub robot: Robot,
    /// The workspace C (the room; the footprint disk must stay in it).
    pub workspace: Workspace,
    /// Target `x*` (m, m, rad): its position must lie in `C ⊖ disk` (the footprint disk at the
    /// target inside C), up to [`TARGET_TOL`].
    pub target: State,
    /// Sampling period `dt > 0` (s).
    pub dt: f64,
    /// Prediction horizon `N >= 1` (the OCP has `N + 4` steps).
    pub horizon: usize,
    /// `eta ∈ [0.5, 1)` of D (11).
    pub eta: f64,
    /// State weight `Q` (symmetric positive definite).
    pub q: Matrix3<f64>,
    /// Input weight `R` (symmetric positive definite).
    pub r: Matrix2<f64>,
    /// Terminal input weight `beta > 0` of `l_phi`.
    pub beta: f64,
}

impl OcpSpec {
    /// The setup of Section VI of the paper with horizon `n`.
    pub fn paper(horizon: usize) -> Self {
        Self {
            robot: Robot::new(0.1, 0.1, 5.0).expect("valid robot"),
            workspace: Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).expect("valid box"),
            target: State::new(1.5, 1.5, 0.0),
            dt: 0.5,
            horizon,
            eta: 0.75,
            q: Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, 0.2)),
            r: Matrix2::from_diagonal(&Vector2::new(1.5, 0.5)),
            beta: 10.0,
        }
    }

    /// The same specification with `beta` replaced by [`crate::auto_beta`] (`1.01 q/r`, which
    /// Theorem 6 covers).
    ///
    /// # Errors
    /// As [`crate::auto_beta`].
    pub fn with_auto_beta(self) -> Result<Self> {
        let beta = crate::theory::auto_beta(&self)?;
        Ok(Self { beta, ..self })
    }

    /// The second setup of the studies (not from the paper; the peer comparison and the
    /// multistart check use it with `N = 3`): wheel diameter `d = 0.15` m, track width
    /// `b = 0.3` m, `omega_max = 8` rad/s, `dt = 0.3` s, `eta = 0.6`, the convex pentagon with
    /// vertices `(-3, -1), (1, -1), (1.5, 0.8), (0, 2), (-3, 1.5)`, target
    /// `x* = (0.5, 0.5, pi/4)`, `Q = diag(1, 2, 0.3)`, `R = diag(1, 0.2)`, `beta = 20`.
    pub fn pentagon(horizon: usize) -> Self {
        let v = [
            (-3.0, -1.0),
            (1.0, -1.0),
            (1.5, 0.8),
            (0.0, 2.0),
            (-3.0, 1.5),
        ]
        .map(|(x, y)| Vector2::new(x, y));
        Self {
            robot: Robot::new(0.15, 0.3, 8.0).expect("valid robot"),
            workspace: Workspace::polygon(&v).expect("valid pentagon"),
            target: State::new(0.5, 0.5, 0.25 * std::f64::consts::PI),
            dt: 0.3,
            horizon,
            eta: 0.6,
            q: Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 2.0, 0.3)),
            r: Matrix2::from_diagonal(&Vector2::new(1.0, 0.2)),
            beta: 20.0,
        }
    }
}

/// `C ⊖ disk(robot.radius)` (C itself for radius 0), with a too large radius named `"radius"`.
pub(crate) fn reference_workspace(robot: &Robot, c: &Workspace) -> Result<Workspace> {
    c.shrink(robot.radius()).map_err(|e| match e {
        Error::InvalidArgument { reason, .. } => Error::InvalidArgument {
            name: "radius",
            reason: format!("the robot's footprint does not fit in the workspace: {reason}"),
        },
        other => other,
    })
}

/// The name of [`Ocp::workspace`] in errors.
fn reference_set_name(robot: &Robot) -> &'static str {
    if robot.radius() > 0.0 {
        "C ⊖ disk, the workspace C shrunk by the robot's footprint radius (the disk around the \
         position would leave C)"
    } else {
        "the workspace C"
    }
}

/// A validated OCP (18) with its sets and costs.
#[derive(Debug, Clone, PartialEq)]
pub struct Ocp {
    spec: OcpSpec,
    /// `C ⊖ disk(robot.radius)`: the set (18) constrains the reference point to.
    reference: Workspace,
    model: Discretization,
    u_set: InputSet,
    d_set: TurnRateSet,
    e_set: HeadingSet,
    cost: StageCost,
}

/// A single-shooting evaluation of an input sequence from a start state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceEval {
    /// Cost of (18) along the rollout.
    pub cost: f64,
    /// Largest constraint violation of (18) along the rollout (input sets, X∩E, g ∈ C, and the
    /// terminal equality in the max-norm), in the units of each constraint.
    pub max_violation: f64,
    /// Largest violation of the inequality constraints alone (input sets, X∩E, g ∈ C): what
    /// the applied trajectory itself would violate.
    pub inequality_violation: f64,
    /// The same for the first step alone (`u_0`, `g(x_0, u_0)` and `x_1`): what the robot
    /// drives if the sequence is applied now.
    pub first_step_violation: f64,
}

impl SequenceEval {
    /// An infeasible sequence of infinite cost (every comparison of costs ranks it last).
    pub(crate) const INFEASIBLE: SequenceEval = SequenceEval {
        cost: f64::INFINITY,
        max_violation: f64::INFINITY,
        inequality_violation: f64::INFINITY,
        first_step_violation: f64::INFINITY,
    };
}

impl Ocp {
    /// Validate a specification.
    ///
    /// # Errors
    /// Bad parameters (see [`OcpSpec`]), horizon 0 or above [`MAX_HORIZON`], a target outside X
    /// (its position outside C by more than [`crate::TARGET_TOL`])
    /// or with a heading above [`MAX_TARGET_HEADING`] in magnitude, and weights, `beta` and `dt`
    /// whose stage costs could exceed [`MAX_STAGE_COST`] (named `"Q, R, beta, dt"`).
    pub fn new(spec: OcpSpec) -> Result<Self> {
        if spec.horizon == 0 || spec.horizon > MAX_HORIZON {
            return Err(Error::InvalidArgument {
                name: "horizon",
                reason: format!("must be in 1..={MAX_HORIZON}, got {}", spec.horizon),
            });
        }
        check_positive("dt", spec.dt)?;
        check_positive("beta", spec.beta)?;
        check_all_finite("target", spec.target.as_slice())?;
        if spec.target[2].abs() > MAX_TARGET_HEADING {
            return Err(Error::InvalidArgument {
                name: "target",
                reason: format!(
                    "heading {:e} exceeds {MAX_TARGET_HEADING:e} rad in magnitude (wrap it \
                     into (-pi, pi])",
                    spec.target[2]
                ),
            });
        }
        let model = Discretization::new(spec.dt)?;
        let d_set = TurnRateSet::new(spec.eta, spec.dt)?;
        let e_set = HeadingSet::new(spec.target[2])?;
        let cost = StageCost::new(spec.q, spec.r, spec.dt, spec.beta, spec.target)?;
        let reference = reference_workspace(&spec.robot, &spec.workspace)?;
        reference.check_point_in(
            "target",
            &spec.target.xy(),
            TARGET_TOL,
            reference_set_name(&spec.robot),
        )?;
        // Overflow guard: a bound on l_phi over X∩E and over the inputs a Lemma 2 maneuver can
        // use (drives up to diam/dt, turns up to eta pi/dt) must be representable.
        let diam = spec
            .workspace
            .vertices()
            .iter()
            .flat_map(|a| {
                spec.workspace
                    .vertices()
                    .iter()
                    .map(move |b| (a - b).norm())
            })
            .fold(0.0_f64, f64::max);
        let lq = spec.q.symmetric_eigenvalues().max();
        let lr = spec.r.symmetric_eigenvalues().max();
        let (u1, u2) = (diam / spec.dt, spec.eta * std::f64::consts::PI / spec.dt);
        let pi2 = std::f64::consts::PI * std::f64::consts::PI;
        let worst =
            spec.dt * (lq * (diam * diam + pi2) + (1.0 + spec.beta) * lr * (u1 * u1 + u2 * u2));
        if worst.is_nan() || worst > MAX_STAGE_COST {
            return Err(Error::InvalidArgument {
                name: "Q, R, beta, dt",
                reason: format!(
                    "a stage cost can reach {worst:e} > {MAX_STAGE_COST:e} (the cost of (18) \
                     would overflow); rescale the weights, beta or the sampling period"
                ),
            });
        }
        Ok(Self {
            u_set: InputSet::new(&spec.robot),
            reference,
            spec,
            model,
            d_set,
            e_set,
            cost,
        })
    }

    /// The specification.
    pub fn spec(&self) -> &OcpSpec {
        &self.spec
    }
    /// Horizon `N`.
    pub fn horizon(&self) -> usize {
        self.spec.horizon
    }
    /// Number of input steps `N + 4`.
    pub fn steps(&self) -> usize {
        self.spec.horizon + 4
    }
    /// The exact discrete-time model.
    pub fn model(&self) -> &Discretization {
        &self.model
    }
    /// U.
    pub fn input_set(&self) -> &InputSet {
        &self.u_set
    }
    /// D.
    pub fn turn_rate_set(&self) -> &TurnRateSet {
        &self.d_set
    }
    /// E.
    pub fn heading_set(&self) -> &HeadingSet {
        &self.e_set
    }
    /// The workspace of the reference point, `C ⊖ disk`: C shrunk by the robot's footprint
    /// radius ([`Workspace::shrink`]), the set that X of (3) and the constraints `g ∈ C` of (18)
    /// use (so Lemma 1, Lemma 2 and Theorem 6 apply to it as to any convex polygon). Equal to C,
    /// bit for bit, for radius 0. The room C itself is `spec().workspace`.
    pub fn workspace(&self) -> &Workspace {
        &self.reference
    }

    /// Check that a position lies in [`Ocp::workspace`] to `tol`, naming the set by what it is
    /// (C, or C shrunk by the footprint radius).
    pub(crate) fn check_position(
        &self,
        name: &'static str,
        p: &Vector2<f64>,
        tol: f64,
    ) -> Result<()> {
        self.reference
            .check_point_in(name, p, tol, reference_set_name(&self.spec.robot))
    }
    /// The stage costs.
    pub fn cost(&self) -> &StageCost {
        &self.cost
    }
    /// Target `x*`.
    pub fn target(&self) -> &State {
        &self.spec.target
    }
    /// Stage kind of step `k`: `l` for `k < N`, `l_phi` for the terminal steps.
    pub fn stage_kind(&self, k: usize) -> StageKind {
        if k < self.spec.horizon {
            StageKind::Regular
        } else {
            StageKind::Terminal
        }
    }

    /// Check that `x` is in X∩E (finite, position in C, `|x3 - x3*| <= pi`), with `tol`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for NaN/inf, [`Error::OutsideSet`] otherwise.
    pub fn check_start(&self, name: &'static str, x: &State, tol: f64) -> Result<()> {
        check_all_finite(name, x.as_slice())?;
        self.check_position(name, &x.xy(), tol)?;
        if !self.e_set.contains(x, tol) {
            return Err(Error::OutsideSet {
                name,
                set: "the heading set E = {|x3 - x3*| <= pi}",
                reason: format!(
                    "heading {} differs from the target heading {} by more than pi",
                    x[2],
                    self.target()[2]
                ),
            });
        }
        Ok(())
    }

    /// Violation of the step constraints of (18) for input `u` applied at state `x` in step `k`:
    /// the input sets, and g of (12) in C.
    pub fn step_violation(&self, k: usize, x: &State, u: &Input) -> f64 {
        let mut v = self.d_set.violation(u);
        if k < self.spec.horizon {
            v = v.max(self.u_set.violation(u));
        }
        if aux_point_defined(self.spec.dt, u) {
            v = v.max(
                self.workspace()
                    .violation(&aux_point_unchecked(self.spec.dt, x, u)),
            );
        } else {
            v = f64::INFINITY;
        }
        v
    }

    /// Violation of the state constraint X∩E.
    pub fn state_violation(&self, x: &State) -> f64 {
        self.workspace()
            .violation(&x.xy())
            .max(self.e_set.violation(x))
    }

    /// Cost and constraint violation of an input sequence of length `N + 4` applied from `x0`
    /// (the states are obtained by rolling out the exact model into `states`, which receives the
    /// `N + 5` states). The inequality part covers the input sets, `g ∈ C` for every step and
    /// `x_1 .. x_{N+4}` in X∩E: the last state is included, although the terminal equality
    /// implies it up to its tolerance, so that a plan that ends slightly off a target on the
    /// boundary of C is not admissible (its shift would leave C; the controller accepts such a
    /// shift only as a continuation, whose first step must hold to `SET_TOL`).
    ///
    /// # Errors
    /// `inputs` not of length `N + 4`, `states` not of length `N + 5`, or non-finite entries.
    pub fn evaluate_into(
        &self,
        x0: &State,
        inputs: &[Input],
        states: &mut [State],
    ) -> Result<SequenceEval> {
        self.check_sequence(x0, inputs)?;
        if states.len() != inputs.len() + 1 {
            return Err(Error::InvalidArgument {
                name: "states",
                reason: format!(
                    "need N + 5 = {} states, got {}",
                    self.steps() + 1,
                    states.len()
                ),
            });
        }
        Ok(self.rollout_eval(x0, inputs, states))
    }

    /// [`Ocp::evaluate_into`] without argument checks (hot path: the caller passes `N + 4`
    /// finite inputs and `N + 5` states).
    pub(crate) fn rollout_eval(
        &self,
        x0: &State,
        inputs: &[Input],
        states: &mut [State],
    ) -> SequenceEval {
        // without a bound the rollout runs to the end
        self.rollout_eval_until(x0, inputs, states, None)
            .unwrap_or(SequenceEval::INFEASIBLE)
    }

    /// [`Ocp::rollout_eval`] of a sequence that matters only if it costs less than `bound`:
    /// `None` as soon as the partial cost reaches `bound` (where every computed stage value is
    /// `>= 0`, [`StageCost::values_nonnegative`], the whole cost as `rollout_eval` computes it
    /// would reach it too), else exactly `rollout_eval`'s result (the same sums in the same
    /// order). `states` is scratch in the `None` case.
    pub(crate) fn rollout_eval_below(
        &self,
        x0: &State,
        inputs: &[Input],
        states: &mut [State],
        bound: f64,
    ) -> Option<SequenceEval> {
        let bound = (self.cost.values_nonnegative() && bound < f64::INFINITY).then_some(bound);
        self.rollout_eval_until(x0, inputs, states, bound)
    }

    /// The rollout and evaluation of [`Ocp::rollout_eval`], stopped (`None`) once the partial
    /// cost reaches `bound`.
    fn rollout_eval_until(
        &self,
        x0: &State,
        inputs: &[Input],
        states: &mut [State],
        bound: Option<f64>,
    ) -> Option<SequenceEval> {
        debug_assert_eq!(inputs.len() + 1, states.len());
        states[0] = *x0;
        let mut cost = 0.0;
        let mut viol: f64 = 0.0;
        let mut first: f64 = 0.0;
        for (k, u) in inputs.iter().enumerate() {
            let x = states[k];
            cost += self.cost.value(&x, u, self.stage_kind(k));
            if bound.is_some_and(|b| cost >= b) {
                return None;
            }
            viol = viol.max(self.step_violation(k, &x, u));
            states[k + 1] = self.model.f(&x, u);
            viol = viol.max(self.state_violation(&states[k + 1]));
            if k == 0 {
                first = viol;
            }
        }
        let terminal = (states[inputs.len()] - self.spec.target).amax();
        if !cost.is_finite() {
            // overflow (or NaN from inf - inf): an infeasible sequence of infinite cost, so
            // that every comparison of costs ranks it last
            return Some(SequenceEval::INFEASIBLE);
        }
        Some(SequenceEval {
            cost,
            max_violation: viol.max(terminal),
            inequality_violation: viol,
            first_step_violation: first,
        })
    }

    /// Check a start state and an input sequence of length `N + 4` (finite entries).
    fn check_sequence(&self, x0: &State, inputs: &[Input]) -> Result<()> {
        if inputs.len() != self.steps() {
            return Err(Error::InvalidArgument {
                name: "inputs",
                reason: format!("need N + 4 = {} inputs, got {}", self.steps(), inputs.len()),
            });
        }
        check_all_finite("x0", x0.as_slice())?;
        for u in inputs {
            check_all_finite("inputs", u.as_slice())?;
        }
        Ok(())
    }

    /// Put the rollout's last state on `x*`: Gauss–Newton steps of minimum norm on the inputs of
    /// the four terminal steps, `du = J^T (J J^T)^{-1} (x* - x_{N+4})` with `J` the 3x8 Jacobian
    /// of `x_{N+4}` with respect to `u_N .. u_{N+3}` (the product of the step Jacobians of (6)),
    /// until `|x_{N+4} - x*|∞ <=` [`TERMINAL_CORRECTION_TOL`]` max(1, |x*|∞)` or `iterations`
    /// steps. `states` receives the rollout of the corrected `inputs`. Returns whether the tolerance was reached; the
    /// corrected sequence still has to pass the admissibility test (the correction may leave
    /// the sets). Without allocation (hot path of the real-time mode).
    pub(crate) fn correct_terminal(
        &self,
        x0: &State,
        inputs: &mut [Input],
        states: &mut [State],
        iterations: usize,
    ) -> bool {
        let tol = TERMINAL_CORRECTION_TOL * self.spec.target.amax().max(1.0);
        for it in 0..=iterations {
            let r = self.terminal_residual(x0, inputs, states);
            if r.amax() <= tol {
                return true;
            }
            if it == iterations || !r.iter().all(|v| v.is_finite()) {
                return false;
            }
            let jac = self.terminal_jacobian(inputs, states);
            let jjt = jac * jac.transpose();
            let Some(inv) = jjt.try_inverse() else {
                return false;
            };
            if !self.add_terminal_step(inputs, &(jac.transpose() * (inv * r))) {
                return false;
            }
        }
        false
    }

    /// Roll `inputs` out from `x0` into `states`; returns the terminal residual
    /// `x* - x_{N+4}`.
    fn terminal_residual(&self, x0: &State, inputs: &[Input], states: &mut [State]) -> State {
        states[0] = *x0;
        for k in 0..inputs.len() {
            states[k + 1] = self.model.f(&states[k], &inputs[k]);
        }
        self.spec.target - states[inputs.len()]
    }

    /// Add the Gauss–Newton step `du` (stacked `u_N .. u_{N+3}`) to the four terminal inputs;
    /// `false` (nothing added) if it is not finite.
    fn add_terminal_step(&self, inputs: &mut [Input], du: &SVector<f64, 8>) -> bool {
        if !du.iter().all(|v| v.is_finite()) {
            return false;
        }
        let n = self.spec.horizon;
        for k in n..inputs.len() {
            inputs[k] += Input::new(du[2 * (k - n)], du[2 * (k - n) + 1]);
        }
        true
    }

    /// `J = [Phi_{M,N+1} B_N, ..., Phi_{M,M} B_{M-1}]`, the 3x8 Jacobian of `x_{N+4}` with
    /// respect to `u_N .. u_{N+3}` along the rollout `states` of `inputs` (M = N + 4; the step
    /// Jacobians of (6), from the last step backwards).
    fn terminal_jacobian(&self, inputs: &[Input], states: &[State]) -> SMatrix<f64, 3, 8> {
        let n = self.spec.horizon;
        let mut jac = SMatrix::<f64, 3, 8>::zeros();
        let mut phi = Matrix3::identity();
        for k in (n..inputs.len()).rev() {
            let (_, a, b) = self.model.f_jacobians(&states[k], &inputs[k]);
            let block = phi * b;
            jac.fixed_view_mut::<3, 2>(0, 2 * (k - n)).copy_from(&block);
            phi *= a;
        }
        jac
    }

    /// The terminal correction for a Jacobian of deficient rank, where [`Ocp::correct_terminal`]
    /// fails: the same Gauss–Newton steps with the pseudo-inverse of `J J^T` truncated to its
    /// eigen-directions of eigenvalue at least [`TERMINAL_RANK_CUTOFF`] times the largest.
    ///
    /// At rest (the four terminal inputs zero) the terminal steps cannot move x_{N+4} sideways to
    /// first order (`d/d omega` of the position of (6) vanishes at `v = 0`, and every `d/d v`
    /// points along the one heading), so `J` has rank 2 and the lateral part of the residual is
    /// not reachable by a small correction; this removes the longitudinal and heading parts and
    /// leaves the lateral one. Turning, `J` has rank 3 with a small third singular value (0.11 of
    /// the largest at `omega = 0.2`); the directions are chosen anew at every step, so once a
    /// step has put a turn into the terminal inputs the lateral direction may pass the cutoff
    /// and be inverted, by a larger correction (about 2.4e-3 for a lateral miss of 1e-6 and a
    /// heading miss of 1e-3). Either way the caller's admissibility test decides. Runs until the
    /// residual in the inverted directions is at most [`TERMINAL_CORRECTION_TOL`]` max(1,
    /// |x*|∞)` or for `iterations` steps; `states` receives the rollout of the corrected
    /// `inputs`. Returns `false` if the residual or a step is not finite or `J` vanishes (the
    /// inputs are then not to be used), `true` otherwise (whether x* is reached is for the
    /// caller's test). Without allocation.
    pub(crate) fn correct_terminal_truncated(
        &self,
        x0: &State,
        inputs: &mut [Input],
        states: &mut [State],
        iterations: usize,
    ) -> bool {
        let tol = TERMINAL_CORRECTION_TOL * self.spec.target.amax().max(1.0);
        let mut step = 0;
        loop {
            let r = self.terminal_residual(x0, inputs, states);
            if !r.iter().all(|v| v.is_finite()) {
                return false;
            }
            if step == iterations || r.amax() <= tol {
                return true;
            }
            let jac = self.terminal_jacobian(inputs, states);
            let eig = (jac * jac.transpose()).symmetric_eigen();
            let cutoff = TERMINAL_RANK_CUTOFF * eig.eigenvalues.max();
            if cutoff.is_nan() || cutoff <= 0.0 {
                return false;
            }
            // (J J^T)^+ r on the kept directions; the residual there decides convergence
            let mut w = Vector3::zeros();
            let mut kept_residual: f64 = 0.0;
            for i in 0..3 {
                let lambda = eig.eigenvalues[i];
                if lambda >= cutoff {
                    let v = eig.eigenvectors.column(i);
                    let c = v.dot(&r);
                    kept_residual = kept_residual.max(c.abs());
                    w += v * (c / lambda);
                }
            }
            if kept_residual <= tol {
                return true;
            }
            if !self.add_terminal_step(inputs, &(jac.transpose() * w)) {
                return false;
            }
            step += 1;
        }
    }

    /// Like [`Ocp::evaluate_into`], allocating the states.
    ///
    /// # Errors
    /// Wrong sequence length or non-finite entries.
    pub fn evaluate(&self, x0: &State, inputs: &[Input]) -> Result<(SequenceEval, Vec<State>)> {
        self.check_sequence(x0, inputs)?;
        let mut states = vec![State::zeros(); inputs.len() + 1];
        let e = self.rollout_eval(x0, inputs, &mut states);
        Ok((e, states))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{guess_24_unchecked, maneuvers};

    /// At rest the four terminal steps cannot move x_{N+4} sideways: from a parked plan measured
    /// off x* by (longitudinal a, lateral b, heading h), the truncated correction removes a and h
    /// and leaves b as it is (checked on an independent rollout in the target's frame), with a
    /// correction of the order of the residual; the full-rank one inverts a near-singular
    /// `J J^T` there and asks for inputs 1e5 times larger (0.1-0.3, which leave C at a vertex).
    #[test]
    fn truncated_terminal_correction_leaves_the_lateral_miss() {
        let ocp = Ocp::new(OcpSpec::paper(3)).unwrap();
        let t = *ocp.target();
        let (c, s) = (t[2].cos(), t[2].sin());
        for (a, b, h) in [
            (3e-8, 2e-8, 1.5e-7),
            (-1e-6, 4e-8, -2e-7),
            (0.0, -5e-8, 1e-6),
        ] {
            let x0 = t + State::new(a * c - b * s, a * s + b * c, h);
            let mut u = vec![Input::zeros(); ocp.steps()];
            let mut xs = vec![State::zeros(); u.len() + 1];
            assert!(ocp.correct_terminal_truncated(&x0, &mut u, &mut xs, 3));
            let end = ocp.model().rollout(&x0, &u)[u.len()];
            let d = end - t;
            let (along, side) = (d[0] * c + d[1] * s, -d[0] * s + d[1] * c);
            assert!(along.abs() <= 1e-13 && d[2].abs() <= 1e-13, "{d:?}");
            // up to second order: driving `a` back while the heading turns by `h` moves the
            // side by about `a h / 2` (bounded here by `|a h|` plus rounding)
            assert!(
                (side - b).abs() <= (a * h).abs() + 1e-15,
                "side {side} vs {b}"
            );
            let du = u.iter().map(|v| v.amax()).fold(0.0, f64::max);
            assert!(
                du <= 10.0 * (a.abs() + h.abs()) / ocp.model().dt(),
                "du {du}"
            );
            // the first three steps (the shift's part before the maneuver) are untouched
            assert!(u[..3].iter().all(|v| *v == Input::zeros()));
            // the full-rank correction reaches x* (or fails) only by inputs 1e5 times larger
            let mut uf = vec![Input::zeros(); ocp.steps()];
            ocp.correct_terminal(&x0, &mut uf, &mut xs, 3);
            let duf = uf.iter().map(|v| v.amax()).fold(0.0, f64::max);
            assert!(
                duf > 1e4 * du,
                "full-rank correction {duf:e}, truncated {du:e}"
            );
        }
    }

    /// The terminal correction of the real-time mode puts the rollout's last state on x* (checked
    /// by an independent rollout), from terminal inputs disturbed by up to 1e-2.
    #[test]
    fn terminal_correction_reaches_the_target() {
        let ocp = Ocp::new(OcpSpec::paper(3)).unwrap();
        let mut reached = 0;
        for (i, x0) in [
            State::new(-1.5, 1.5, 1.0),
            State::new(1.5, -1.5, 0.0),
            State::new(0.3, -0.7, -2.5),
        ]
        .iter()
        .enumerate()
        {
            let ms = maneuvers(
                x0,
                ocp.target(),
                ocp.model().dt(),
                ocp.turn_rate_set(),
                ocp.workspace(),
            )
            .unwrap();
            for (j, m) in ms.iter().enumerate() {
                let mut u = guess_24_unchecked(3, m);
                for (k, v) in u.iter_mut().enumerate().skip(3) {
                    let s = ((i * 7 + j * 3 + k) % 5) as f64 - 2.0;
                    *v += Input::new(2e-3 * s, 5e-3 * s);
                }
                let mut xs = vec![State::zeros(); u.len() + 1];
                if ocp.correct_terminal(x0, &mut u, &mut xs, 3) {
                    let roll = ocp.model().rollout(x0, &u);
                    assert!((roll[u.len()] - ocp.target()).amax() <= 1e-12);
                    reached += 1;
                }
            }
        }
        assert!(reached >= 10, "reached the target {reached} times");
    }

    /// `rollout_eval_below` is `rollout_eval` where it returns (bit for bit) and returns `None`
    /// only where `rollout_eval`'s cost reaches the bound: random sequences from random states,
    /// bounds at random fractions of the true cost (0.2 ... 1.5) and exactly at it; with a `Q`
    /// of condition 1e14 (whose forms may round below zero) it never stops early.
    #[test]
    fn a_bounded_rollout_stops_only_where_the_cost_reaches_the_bound() {
        let mut uniform = crate::test_support::uniform_source(0x0b0du64);
        let ill = OcpSpec {
            q: Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1e-14, 0.2)),
            ..OcpSpec::paper(2)
        };
        for (spec, prunes) in [
            (OcpSpec::paper(2), true),
            (OcpSpec::pentagon(3), true),
            (ill, false),
        ] {
            let ocp = Ocp::new(spec).unwrap();
            assert_eq!(ocp.cost().values_nonnegative(), prunes);
            let m = ocp.steps();
            let (mut xs, mut ys) = (vec![State::zeros(); m + 1], vec![State::zeros(); m + 1]);
            let (mut stopped, mut kept) = (0, 0);
            for _ in 0..300 {
                let x0 = State::new(
                    2.0 * uniform() - 1.0,
                    2.0 * uniform() - 1.0,
                    4.0 * uniform() - 2.0,
                );
                let u: Vec<Input> = (0..m)
                    .map(|_| Input::new(0.5 * uniform() - 0.25, 2.0 * uniform() - 1.0))
                    .collect();
                let full = ocp.rollout_eval(&x0, &u, &mut xs);
                let f = 0.2 + 1.3 * uniform();
                for bound in [f * full.cost, full.cost] {
                    match ocp.rollout_eval_below(&x0, &u, &mut ys, bound) {
                        None => {
                            assert!(prunes && full.cost >= bound, "{} vs {bound}", full.cost);
                            stopped += 1;
                        }
                        Some(e) => {
                            assert_eq!(e, full);
                            assert_eq!(xs, ys);
                            kept += 1;
                        }
                    }
                }
            }
            assert!(
                !prunes || (stopped >= 100 && kept >= 100),
                "{stopped} stopped, {kept} kept"
            );
        }
    }
}
