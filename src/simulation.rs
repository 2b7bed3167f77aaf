//! Closed-loop simulation (20) of the controller with the exact model, with the check of the
//! value decrease (25) and a dense continuous-time check of the constraints between samples.

use crate::controller::{Controller, StepPath};
use crate::error::Error;
use crate::model::{xi, Input, State};
use std::time::Duration;

/// Points per sampling period at which the continuous-time trajectory is checked.
pub const DENSE_SAMPLES_PER_STEP: usize = 64;

/// A simulated closed loop `x_{k+1} = f(x_k, mu(x_k))`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    /// States `x_0 .. x_K`.
    pub states: Vec<State>,
    /// Applied inputs `u_0 .. u_{K-1}`.
    pub inputs: Vec<Input>,
    /// `V_N(x_k)` for `k = 0 .. K` (cost of the sequence the controller certified at `x_k`).
    pub values: Vec<f64>,
    /// `l(x_k, u_k)`.
    pub stage_costs: Vec<f64>,
    /// `V_N(x_k) - l(x_k, u_k) - V_N(x_{k+1})`: non-negative when (25) holds.
    pub decrease_margins: Vec<f64>,
    /// Wheel speeds `(omega_1, omega_2)` of (2) of the applied inputs.
    pub wheel_speeds: Vec<[f64; 2]>,
    /// Which sequence each step applied.
    pub paths: Vec<StepPath>,
    /// Wall time of each step.
    pub solve_times: Vec<Duration>,
    /// Largest continuous-time violation of C, E, U and D along the loop, sampled
    /// [`DENSE_SAMPLES_PER_STEP`] times per step. For C it is the footprint's: how far the disk
    /// of radius [`crate::Robot::radius`] around the sampled reference point reaches out of the
    /// room C (its distance to every edge of C must be at least the radius); for radius 0,
    /// how far the point is outside C.
    pub max_violation: f64,
    /// The prediction at `k = 0`: inputs (`N + 4`) and states (`N + 5`).
    pub predicted_inputs: Vec<Input>,
    /// States of the prediction at `k = 0`.
    pub predicted_states: Vec<State>,
}

impl ClosedLoop {
    /// Number of steps where the applied sequence was the certified fallback.
    pub fn fallbacks(&self) -> usize {
        self.paths
            .iter()
            .filter(|p| **p == StepPath::Fallback)
            .count()
    }
}

/// Name the state of a rejected step: `x0` at the start, `x_k` (with the step) later.
fn name_state(e: Error, k: usize) -> Error {
    let name = if k == 0 { "x0" } else { "x_k" };
    let at = |reason: String| {
        if k == 0 {
            reason
        } else {
            format!("closed-loop state at step {k}: {reason}")
        }
    };
    match e {
        Error::InvalidArgument { name: "x", reason } => Error::InvalidArgument {
            name,
            reason: at(reason),
        },
        Error::OutsideSet {
            name: "x",
            set,
            reason,
        } => Error::OutsideSet {
            name,
            set,
            reason: at(reason),
        },
        other => other,
    }
}

/// Largest number of steps of one [`simulate`] call (a typo guard: `10^7` steps of the Section VI
/// controller take about an hour; the loop's storage grows with the steps done, it is never
/// reserved up front beyond the first 4096 steps).
pub const MAX_SIMULATION_STEPS: usize = 10_000_000;

/// Steps whose storage [`simulate`] reserves up front (it grows as needed beyond).
pub(crate) const RESERVED_STEPS: usize = 4096;

/// A closed loop that stopped early: the step that failed, why, and the loop up to there.
///
/// The partial loop holds the states `x_0 .. x_k` and the inputs `u_0 .. u_{k-1}` applied before
/// step `k` failed (`values` has one entry per state whose step succeeded). Converts into
/// [`Error`] (dropping the partial loop), so `?` works in functions returning [`crate::Result`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationError {
    /// The step `k` that failed (0: `x0` itself was rejected).
    pub step: usize,
    /// Why it failed (a rejected state is named `x0` at step 0 and `x_k` later).
    pub error: Error,
    /// The loop up to the failed step.
    pub partial: Box<ClosedLoop>,
}

impl std::fmt::Display for SimulationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (after {} steps)", self.error, self.step)
    }
}

impl std::error::Error for SimulationError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

impl From<SimulationError> for Error {
    fn from(e: SimulationError) -> Self {
        e.error
    }
}

/// Simulate `steps` steps from `x0` (the controller's warm start is reset first).
///
/// # Errors
/// `steps` above [`MAX_SIMULATION_STEPS`] (step 0, empty loop). A step that fails ends the loop:
/// the [`SimulationError`] carries the loop up to there. `x0` rejected by [`Controller::step`]
/// (not finite, outside X∩E beyond [`crate::ControllerSettings::state_tolerance`], ...) is named
/// `x0`; a later state rejected (which the loop of the exact model never produces) is named
/// `x_k`, with its step.
pub fn simulate(
    ctrl: &mut Controller,
    x0: &State,
    steps: usize,
) -> std::result::Result<ClosedLoop, SimulationError> {
    simulate_with(ctrl, x0, steps, &mut |_| false)
}

/// [`simulate`] with an interruption hook: `interrupt(k)` is called before step `k`; when it
/// returns true the loop stops with [`Error::Interrupted`] and the steps done so far (the Python
/// bindings use it to react to Ctrl-C during a long simulation).
///
/// # Errors
/// As [`simulate`], plus [`Error::Interrupted`].
pub fn simulate_with(
    ctrl: &mut Controller,
    x0: &State,
    steps: usize,
    interrupt: &mut dyn FnMut(usize) -> bool,
) -> std::result::Result<ClosedLoop, SimulationError> {
    ctrl.reset();
    let reserve = steps.min(RESERVED_STEPS);
    let mut cl = ClosedLoop {
        states: Vec::with_capacity(reserve + 1),
        inputs: Vec::with_capacity(reserve),
        values: Vec::with_capacity(reserve + 1),
        stage_costs: Vec::with_capacity(reserve),
        decrease_margins: Vec::with_capacity(reserve),
        wheel_speeds: Vec::with_capacity(reserve),
        paths: Vec::with_capacity(reserve),
        solve_times: Vec::with_capacity(reserve),
        max_violation: 0.0,
        predicted_inputs: Vec::new(),
        predicted_states: Vec::new(),
    };
    cl.states.push(*x0);
    if steps > MAX_SIMULATION_STEPS {
        return Err(SimulationError {
            step: 0,
            error: Error::InvalidArgument {
                name: "steps",
                reason: format!("must be at most {MAX_SIMULATION_STEPS}, got {steps}"),
            },
            partial: Box::new(cl),
        });
    }
    match run_loop(ctrl, &mut cl, steps, interrupt) {
        Ok(()) => Ok(cl),
        Err((step, error)) => {
            finish_margins(&mut cl);
            Err(SimulationError {
                step,
                error,
                partial: Box::new(cl),
            })
        }
    }
}

/// `V_N(x_k) - l(x_k, u_k) - V_N(x_{k+1})` for every step whose successor has a value.
fn finish_margins(cl: &mut ClosedLoop) {
    cl.decrease_margins.clear();
    for k in 0..cl.inputs.len().min(cl.values.len().saturating_sub(1)) {
        cl.decrease_margins
            .push(cl.values[k] - cl.stage_costs[k] - cl.values[k + 1]);
    }
}

/// How far the footprint disk of radius `radius` around the reference point `p` reaches out of
/// the room C (m, 0 when it is inside): `max(0, max_i (radius - dist_i))` with
/// `dist_i = b_i - a_i . p` the signed distance of `p` to the line of edge `i` of C (positive
/// inside). For a convex polygon, the disk lies in C iff it lies on the inner side of every
/// edge line, i.e. iff every `dist_i >= radius`. Computed from C's own half-planes, independent
/// of the shrunk set the controller works on; for radius 0 it is the violation of C.
fn footprint_violation(room: &crate::sets::Workspace, radius: f64, p: &State) -> f64 {
    let q = p.xy();
    room.normals()
        .iter()
        .zip(room.offsets())
        .map(|(a, b)| radius - (b - a.dot(&q)))
        .fold(0.0, f64::max)
}

/// The loop of [`simulate_with`]; on failure, the step and the error.
fn run_loop(
    ctrl: &mut Controller,
    cl: &mut ClosedLoop,
    steps: usize,
    interrupt: &mut dyn FnMut(usize) -> bool,
) -> std::result::Result<(), (usize, Error)> {
    let robot = ctrl.ocp().spec().robot;
    let dt = ctrl.ocp().model().dt();
    // the dense check uses the room C and the footprint radius, not the controller's C ⊖ disk
    let room = ctrl.ocp().spec().workspace.clone();
    let room = &room;
    let radius = robot.radius();
    let mut x = cl.states[0];
    for k in 0..=steps {
        if interrupt(k) {
            return Err((k, Error::Interrupted));
        }
        let rep = ctrl.step_report(&x).map_err(|e| (k, name_state(e, k)))?;
        cl.values.push(rep.value);
        if k == 0 {
            if let Some((u, s)) = ctrl.plan() {
                cl.predicted_inputs = u.to_vec();
                cl.predicted_states = s
                    .iter()
                    .map(|p| State::new(p[0], p[1], p[2] + rep.heading_shift))
                    .collect();
            }
        }
        if k == steps {
            break;
        }
        let u = rep.input;
        let ocp = ctrl.ocp();
        // the state the controller planned from (projected onto X∩E if it was slightly outside),
        // in the OCP's heading frame
        let xs = State::new(x[0], x[1], x[2] - rep.heading_shift);
        let l = ocp.cost().l(&xs, &u);
        // dense check of the arc between x_k and x_{k+1}
        let mut v = ocp
            .input_set()
            .violation(&u)
            .max(ocp.turn_rate_set().violation(&u));
        for i in 0..=DENSE_SAMPLES_PER_STEP {
            let t = dt * i as f64 / DENSE_SAMPLES_PER_STEP as f64;
            let p = xi(t, &xs, &u);
            v = v
                .max(footprint_violation(room, radius, &p))
                .max(ocp.heading_set().violation(&p));
        }
        cl.max_violation = cl.max_violation.max(v);
        let xn = ocp.model().f(&x, &u);
        cl.inputs.push(u);
        cl.stage_costs.push(l);
        let w = robot.wheel_speeds(&u);
        cl.wheel_speeds.push([w[0], w[1]]);
        cl.paths.push(rep.path);
        cl.solve_times.push(rep.solve_time);
        cl.states.push(xn);
        x = xn;
    }
    finish_margins(cl);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejected_states_are_named_by_their_step() {
        let e = Error::OutsideSet {
            name: "x",
            set: "X",
            reason: "constraint 0 violated by 1".into(),
        };
        match name_state(e.clone(), 0) {
            Error::OutsideSet { name, reason, .. } => {
                assert_eq!(name, "x0");
                assert_eq!(reason, "constraint 0 violated by 1");
            }
            other => panic!("{other:?}"),
        }
        match name_state(e, 7) {
            Error::OutsideSet { name, reason, .. } => {
                assert_eq!(name, "x_k");
                assert!(reason.contains("step 7"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // errors about other arguments keep their names
        let other = Error::InvalidArgument {
            name: "steps",
            reason: "r".into(),
        };
        assert_eq!(name_state(other.clone(), 3), other);
    }
}
