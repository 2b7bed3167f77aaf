//! The navigator: one tailored controller per phase of a route, switched by the rule of the
//! module docs of [`crate::Navigator`].

use super::cells::{Cover, Route};
use super::map::Map;
use crate::controller::{Controller, ControllerSettings, StepReport};
use crate::error::{check_all_finite, Error, Result};
use crate::model::{xi, Input, Robot, State};
use crate::ocp::{Ocp, OcpSpec};
use crate::sets::aux_point;
use crate::simulation::{ClosedLoop, DENSE_SAMPLES_PER_STEP, MAX_SIMULATION_STEPS};
use nalgebra::{Matrix2, Matrix3};
use std::time::{Duration, Instant};

/// Everything that defines a navigation task except the map: the robot, its footprint radius,
/// the parking pose x* and the parameters of every phase's OCP (18) (as in [`OcpSpec`]).
#[derive(Debug, Clone, PartialEq)]
pub struct NavigatorSpec {
    /// The robot.
    pub robot: Robot,
    /// Footprint radius (m): the robot occupies the disk of this radius about its reference
    /// point `(x1, x2)`. 0 takes the robot's own ([`Robot::radius`]); two different nonzero
    /// radii are an error. [`Navigator::spec`] holds the radius used, and the robot with it.
    pub radius: f64,
    /// The parking pose x*.
    pub target: State,
    /// Sampling period.
    pub dt: f64,
    /// Prediction horizon `N` of every phase.
    pub horizon: usize,
    /// `eta` of D (11).
    pub eta: f64,
    /// State weight `Q`.
    pub q: Matrix3<f64>,
    /// Input weight `R`.
    pub r: Matrix2<f64>,
    /// Terminal input weight `beta`.
    pub beta: f64,
}

/// Settings of a [`Navigator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavigatorSettings {
    /// Settings of every phase's controller. `normalize_heading` (Remark 3) must be true: the
    /// heading at a switch is arbitrary relative to the next phase's waypoint heading.
    pub controller: ControllerSettings,
    /// Smallest depth (m) of the overlap of two shrunk cells for the cover to join them (the
    /// waypoint's distance to the overlap's sides). Default 0.01 m.
    pub min_overlap: f64,
}

impl Default for NavigatorSettings {
    fn default() -> Self {
        Self {
            controller: ControllerSettings::default(),
            min_overlap: 0.01,
        }
    }
}

/// What one [`Navigator::step_report`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavigatorReport {
    /// The step of the phase's controller (its `solve_time` includes a switch's cold solve).
    pub step: StepReport,
    /// The phase that produced the input (0-based).
    pub phase: usize,
    /// Number of phases of the route.
    pub phases: usize,
    /// Whether this step switched to a new phase (its controller then solved cold).
    pub switched: bool,
    /// Wall time of the switch's cold step (zero when no switch).
    pub switch_time: Duration,
    /// Wall time of planning the route and building the phases' controllers (first step after
    /// construction or [`Navigator::reset`]; zero otherwise).
    pub plan_time: Duration,
    /// Wall time of the whole step (plan, switch test and the controller's step).
    pub total_time: Duration,
}

/// One tailored controller per phase of a route through a [`Cover`], switched so that the
/// robot never stops at a waypoint.
///
/// # The phases
/// The route (planned from the first measured state, see [`Cover::route`]) is a chain of cells
/// `c_0, ..., c_m` with waypoints `w_i` in the overlap of the shrunk cells of `c_i` and
/// `c_{i+1}` (its Chebyshev centre, at depth >= `min_overlap`). Phase `i`'s controller solves
/// OCP (18) on the workspace C = shrunk `c_i` with target `(w_i, theta_i)` (the last phase with
/// x*), where `theta_i` is the direction from `w_i` to the next goal, so that the robot need
/// not stop to turn. Its heading set E is centred on `theta_i`.
///
/// # The switch
/// At a step in phase `i`, the navigator moves to the latest phase `j > i` whose shrunk cell
/// contains the measured position and the whole arc of the last sampling period (the three
/// corners of its Lemma 1 triangle `x_{k-1}, g(x_{k-1}, u_{k-1}), f(x_{k-1}, u_{k-1})`, hence
/// the arc, by convexity). The heading needs no test: with Remark 3 a heading is shifted by
/// `2 pi j` into E of the new phase, so the state is in that phase's X∩E and, by Lemma 2, the
/// guess (24) is admissible: the new controller's cold solve (at most one per step) always
/// returns an admissible input. Its time is [`NavigatorReport::switch_time`].
///
/// # Guarantees (with their conditions)
/// * *Collision-free*: every applied input is the first of a plan whose first step is
///   admissible in the phase's shrunk cell (the chain of [`crate::Controller`]'s tolerances:
///   the first step always to [`crate::SET_TOL`]): by Lemma 1 the arc between the
///   samples lies in the shrunk cell (to [`crate::SET_TOL`]), so the footprint disk lies in
///   the cell, a subset of the free space: out of every obstacle and inside the room, at the
///   samples and between them, with clearance `>= radius - SET_TOL` (up to the rounding of
///   the cells, see [`Cover`]). This holds for every state the controller accepts: a measured
///   state off the plan is planned from as it is (or projected onto the shrunk cell if it is
///   at most `state_tolerance` outside, the robot's arc then moves by as much), and a state
///   further out is an error, never an unchecked input.
/// * *Parking*: if each phase's controller converges to its goal (Theorem 6 with
///   `beta >= q/r` of that phase, [`NavigatorReport::step`]`.beta_satisfies_theorem`; checked
///   numerically otherwise), the robot reaches x*: the goal `w_i` lies at depth `>= min_overlap`
///   inside the next shrunk cell and the inputs tend to zero with the stage cost, so the switch
///   condition holds after finitely many steps, in every phase; the last phase converges to x*
///   (its heading modulo `2 pi`, Remark 3).
pub struct Navigator {
    spec: NavigatorSpec,
    settings: NavigatorSettings,
    map: Map,
    cover: Cover,
    route: Option<Route>,
    phases: Vec<Controller>,
    phase: usize,
    /// The last measured state and applied input.
    last: Option<(State, Input)>,
    last_report: Option<NavigatorReport>,
}

impl std::fmt::Debug for Navigator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Navigator")
            .field("spec", &self.spec)
            .field("cells", &self.cover.cells().len())
            .field("overlaps", &self.cover.overlaps().len())
            .field("route", &self.route)
            .field("phase", &self.phase)
            .finish_non_exhaustive()
    }
}

impl Navigator {
    /// Build a navigator: the cover of `map` for `spec.radius`, and a check of every parameter
    /// by a controller for the target's cell.
    ///
    /// # Errors
    /// Invalid parameters (naming them as [`Controller::new`] does), `settings` with
    /// `normalize_heading` off (naming `settings`), a radius too large for every cell, a
    /// target in no shrunk cell (naming `target`).
    pub fn new(mut spec: NavigatorSpec, map: Map, settings: NavigatorSettings) -> Result<Self> {
        check_all_finite("target", spec.target.as_slice())?;
        // the footprint: `radius`, or the robot's own (Robot::with_radius); not two different
        let own = spec.robot.radius();
        if own > 0.0 && spec.radius > 0.0 && own != spec.radius {
            return Err(Error::InvalidArgument {
                name: "radius",
                reason: format!(
                    "{} differs from the robot's footprint radius {own} (give one of them)",
                    spec.radius
                ),
            });
        }
        if spec.radius == 0.0 {
            spec.radius = own;
        }
        crate::error::check_finite("radius", spec.radius)?;
        if spec.radius < 0.0 {
            return Err(Error::InvalidArgument {
                name: "radius",
                reason: format!("must be >= 0, got {}", spec.radius),
            });
        }
        if !settings.controller.normalize_heading {
            return Err(Error::InvalidArgument {
                name: "settings",
                reason: "normalize_heading must be true for a navigator (Remark 3: at a switch \
                         the heading is brought into the next phase's heading set E)"
                    .into(),
            });
        }
        let cover = Cover::new(&map, spec.radius, settings.min_overlap)?;
        spec.robot = spec.robot.with_radius(spec.radius)?;
        let t = spec.target.xy();
        let Some(&c) = cover.cells_containing(&t, 0.0).first() else {
            return Err(Error::OutsideSet {
                name: "target",
                set: "the shrunk cells of the cover",
                reason: format!(
                    "position ({}, {}) lies in no cell (inside an obstacle, outside the room or \
                     closer than the footprint radius {} to a wall or an obstacle)",
                    t[0], t[1], spec.radius
                ),
            });
        };
        // check the parameters once (errors name them)
        Controller::new(
            phase_spec(&spec, &cover, c, spec.target),
            settings.controller,
        )?;
        Ok(Self {
            spec,
            settings,
            map,
            cover,
            route: None,
            phases: Vec::new(),
            phase: 0,
            last: None,
            last_report: None,
        })
    }

    /// The specification.
    pub fn spec(&self) -> &NavigatorSpec {
        &self.spec
    }
    /// The settings.
    pub fn settings(&self) -> &NavigatorSettings {
        &self.settings
    }
    /// The map.
    pub fn map(&self) -> &Map {
        &self.map
    }
    /// The cover of the free space.
    pub fn cover(&self) -> &Cover {
        &self.cover
    }
    /// The route (after the first step).
    pub fn route(&self) -> Option<&Route> {
        self.route.as_ref()
    }
    /// The current phase (0 before the first step).
    pub fn phase(&self) -> usize {
        self.phase
    }
    /// The controller of phase `i` of the route (after the first step).
    pub fn phase_controller(&self, i: usize) -> Option<&Controller> {
        self.phases.get(i)
    }
    /// The OCP of the current phase (after the first step).
    pub fn ocp(&self) -> Option<&Ocp> {
        self.phases.get(self.phase).map(|c| c.ocp())
    }
    /// The target pose of phase `i` (waypoint with its heading; x* for the last).
    pub fn phase_target(&self, i: usize) -> Option<State> {
        self.phases.get(i).map(|c| *c.ocp().target())
    }
    /// Report of the last step.
    pub fn last_step(&self) -> Option<&NavigatorReport> {
        self.last_report.as_ref()
    }
    /// Forget the route and the warm starts: the next step plans anew from its state.
    pub fn reset(&mut self) {
        self.route = None;
        self.phases.clear();
        self.phase = 0;
        self.last = None;
        self.last_report = None;
    }

    /// The feedback: the input of the current phase's controller at `x` (after a switch, if
    /// the switch rule allows one).
    ///
    /// # Errors
    /// As [`Controller::step`]; at the first step also a start in no cell or from which the
    /// target cannot be reached ([`Error::OutsideSet`] naming `x`).
    pub fn step(&mut self, x: &State) -> Result<Input> {
        self.step_report(x).map(|r| r.step.input)
    }

    /// Plan the route from `x` and build the phases' controllers.
    fn plan(&mut self, x: &State) -> Result<()> {
        let route = self.cover.route("x", &x.xy(), &self.spec.target.xy())?;
        let m = route.cells.len();
        let mut phases = Vec::with_capacity(m);
        for i in 0..m {
            let target = if i + 1 == m {
                self.spec.target
            } else {
                let w = route.goals[i];
                // heading towards the next goal (or the previous direction if they coincide)
                let mut d = route.goals[i + 1] - w;
                let mut back = i;
                while d.norm() <= self.cover.min_overlap() * 1e-3 && back > 0 {
                    back -= 1;
                    d = w - route.goals[back];
                }
                let heading = if d.norm() > 0.0 {
                    d[1].atan2(d[0])
                } else {
                    0.0
                };
                State::new(w[0], w[1], heading)
            };
            phases.push(Controller::new(
                phase_spec(&self.spec, &self.cover, route.cells[i], target),
                self.settings.controller,
            )?);
        }
        self.phases = phases;
        self.route = Some(route);
        self.phase = 0;
        Ok(())
    }

    /// Whether the position of `x` and the last sampling period's arc lie in phase `j`'s
    /// shrunk cell.
    fn may_enter(&self, j: usize, x: &State) -> bool {
        let ws = self.phases[j].ocp().workspace();
        if ws.max_constraint(&x.xy()) > 0.0 {
            return false;
        }
        match &self.last {
            None => true,
            Some((xp, up)) => {
                let dt = self.spec.dt;
                let xn = self.phases[j].ocp().model().f(xp, up);
                let g = aux_point(dt, xp, up);
                ws.max_constraint(&xp.xy()) <= 0.0
                    && ws.max_constraint(&xn.xy()) <= 0.0
                    && g.is_ok_and(|g| ws.max_constraint(&g) <= 0.0)
            }
        }
    }

    /// Like [`Navigator::step`], with the full report.
    ///
    /// # Errors
    /// As [`Navigator::step`].
    pub fn step_report(&mut self, x: &State) -> Result<NavigatorReport> {
        let start = Instant::now();
        self.last_report = None;
        check_all_finite("x", x.as_slice())?;
        let mut plan_time = Duration::ZERO;
        let mut switched = false;
        if self.route.is_none() {
            self.plan(x)?;
            plan_time = start.elapsed();
            // the latest phase the start may begin in
            let m = self.phases.len();
            if let Some(j) = (1..m).rev().find(|&j| self.may_enter(j, x)) {
                self.phase = j;
            }
        } else if let Some(j) = (self.phase + 1..self.phases.len())
            .rev()
            .find(|&j| self.may_enter(j, x))
        {
            self.phase = j;
            switched = true;
        }
        let step = self.phases[self.phase].step_report(x)?;
        self.last = Some((*x, step.input));
        let report = NavigatorReport {
            step,
            phase: self.phase,
            phases: self.phases.len(),
            switched,
            switch_time: if switched {
                step.solve_time
            } else {
                Duration::ZERO
            },
            plan_time,
            total_time: start.elapsed(),
        };
        self.last_report = Some(report);
        Ok(report)
    }
}

/// The OCP of a phase: cell `c`'s shrunk polygon and the phase's target.
/// The robot carries the footprint radius ([`Robot::with_radius`], set by [`Navigator::new`]),
/// so the OCP shrinks the cell itself (`C ⊖ disk`, which is the cover's shrunk cell up to
/// rounding); the switch tests use the OCP's own shrunk set ([`Ocp::workspace`]).
fn phase_spec(spec: &NavigatorSpec, cover: &Cover, c: usize, target: State) -> OcpSpec {
    OcpSpec {
        robot: spec.robot,
        workspace: cover.cells()[c].polygon.clone(),
        target,
        dt: spec.dt,
        horizon: spec.horizon,
        eta: spec.eta,
        q: spec.q,
        r: spec.r,
        beta: spec.beta,
    }
}

/// A simulated navigation: the closed loop and the phase of each step.
#[derive(Debug, Clone, PartialEq)]
pub struct NavigationLoop {
    /// The closed loop (states, inputs, values and stage costs of the active phase's OCP, the
    /// dense check of the active phase's X∩E, U and D, paths, step times including switches).
    /// `decrease_margins[k]` is (25) within one phase; at `k + 1` in `switch_steps` it compares
    /// the values of two different OCPs and is meaningless.
    pub closed_loop: ClosedLoop,
    /// The phase of each step (`K` entries: the phase that produced `u_k`).
    pub phases: Vec<usize>,
    /// The steps at which a switch happened.
    pub switch_steps: Vec<usize>,
    /// Wall time of each switch's cold step (same order as `switch_steps`).
    pub switch_times: Vec<Duration>,
    /// Wall time of planning the route (first step).
    pub plan_time: Duration,
    /// The route followed.
    pub route: Route,
}

/// Simulate `steps` steps of the navigator from `x0` with the exact model (the navigator is
/// reset first): `steps` applied inputs (and one more step at `x_K` for its value, as
/// [`crate::simulate`] does; a switch there is recorded), with the dense check of every arc against the active
/// phase's X∩E ([`DENSE_SAMPLES_PER_STEP`] points per step).
///
/// # Errors
/// `steps` above [`MAX_SIMULATION_STEPS`]; a step that fails (the first names `x0`).
pub fn simulate_navigator(nav: &mut Navigator, x0: &State, steps: usize) -> Result<NavigationLoop> {
    simulate_navigator_with(nav, x0, steps, &mut |_| false)
}

/// [`simulate_navigator`] with an interruption hook: `interrupt(k)` is called before step `k`;
/// when it returns true the loop stops with [`Error::Interrupted`] (the Python bindings use it
/// to react to Ctrl-C).
///
/// # Errors
/// As [`simulate_navigator`], plus [`Error::Interrupted`].
pub fn simulate_navigator_with(
    nav: &mut Navigator,
    x0: &State,
    steps: usize,
    interrupt: &mut dyn FnMut(usize) -> bool,
) -> Result<NavigationLoop> {
    if steps > MAX_SIMULATION_STEPS {
        return Err(Error::InvalidArgument {
            name: "steps",
            reason: format!("must be at most {MAX_SIMULATION_STEPS}, got {steps}"),
        });
    }
    nav.reset();
    let mut cl = ClosedLoop {
        states: vec![*x0],
        inputs: Vec::new(),
        values: Vec::new(),
        stage_costs: Vec::new(),
        decrease_margins: Vec::new(),
        wheel_speeds: Vec::new(),
        paths: Vec::new(),
        solve_times: Vec::new(),
        max_violation: 0.0,
        predicted_inputs: Vec::new(),
        predicted_states: Vec::new(),
    };
    let mut phases = Vec::new();
    let mut switch_steps = Vec::new();
    let mut switch_times = Vec::new();
    let mut plan_time = Duration::ZERO;
    let mut x = *x0;
    for k in 0..=steps {
        if interrupt(k) {
            return Err(Error::Interrupted);
        }
        let rep = nav.step_report(&x).map_err(|e| rename_x(e, k))?;
        if k == 0 {
            plan_time = rep.plan_time;
        }
        if rep.switched {
            switch_steps.push(k);
            switch_times.push(rep.switch_time);
        }
        if k == steps {
            // the value at x_K (as simulate records it)
            cl.values.push(rep.step.value);
            break;
        }
        let ocp = nav.ocp().expect("planned");
        let u = rep.step.input;
        let xs = State::new(x[0], x[1], x[2] - rep.step.heading_shift);
        let mut v = ocp
            .input_set()
            .violation(&u)
            .max(ocp.turn_rate_set().violation(&u));
        for i in 0..=DENSE_SAMPLES_PER_STEP {
            let t = nav.spec.dt * i as f64 / DENSE_SAMPLES_PER_STEP as f64;
            v = v.max(ocp.state_violation(&xi(t, &xs, &u)));
        }
        cl.max_violation = cl.max_violation.max(v);
        cl.values.push(rep.step.value);
        cl.stage_costs.push(ocp.cost().l(&xs, &u));
        let w = nav.spec.robot.wheel_speeds(&u);
        cl.wheel_speeds.push([w[0], w[1]]);
        cl.paths.push(rep.step.path);
        cl.solve_times.push(rep.total_time);
        cl.inputs.push(u);
        phases.push(rep.phase);
        x = ocp.model().f(&x, &u);
        cl.states.push(x);
    }
    for k in 0..cl.inputs.len() {
        cl.decrease_margins
            .push(cl.values[k] - cl.stage_costs[k] - cl.values[k + 1]);
    }
    Ok(NavigationLoop {
        closed_loop: cl,
        phases,
        switch_steps,
        switch_times,
        plan_time,
        route: nav.route().cloned().expect("planned"),
    })
}

/// Name a rejected state `x0` at step 0, `x_k` later.
fn rename_x(e: Error, k: usize) -> Error {
    let name = if k == 0 { "x0" } else { "x_k" };
    match e {
        Error::InvalidArgument { name: "x", reason } => Error::InvalidArgument { name, reason },
        Error::OutsideSet {
            name: "x",
            set,
            reason,
        } => Error::OutsideSet {
            name,
            set,
            reason: if k == 0 {
                reason
            } else {
                format!("closed-loop state at step {k}: {reason}")
            },
        },
        other => other,
    }
}
