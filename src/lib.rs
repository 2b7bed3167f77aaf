//! # tmpc — tailored MPC for differential-drive mobile robots
//!
//! An implementation of M. Schulze Darup and K. Worthmann, *Tailored MPC for mobile robots with
//! very short prediction horizons*: the exact zero-order-hold model (6)/(7) of the unicycle, the
//! exactly integrated stage cost (8), the sets U, D, X, E and the auxiliary point g of Lemma 1,
//! the four-step terminal maneuver of Lemma 2, the terminal cost via `l_phi` and `beta`, the
//! optimal control problem (18) over `N + 4` steps with terminal equality, an SQP solver whose QP
//! subproblems are solved by Clarabel, and the MPC feedback (19) with a certified fallback that
//! keeps every applied input admissible (the value decrease (25) is guaranteed at nominal steps
//! when `beta >= q/r`, Lemma 5, and is checked along every simulated loop otherwise).
//!
//! Beyond the paper, [`Navigator`] parks the robot in a room with static obstacles by
//! composing tailored controllers over overlapping convex cells of the free space ([`Map`],
//! [`Cover`]; cargo feature `navigation`, on by default).
//!
//! Variables of one step are ordered `(x1, x2, x3, u1, u2)`: position (m), heading (rad, from the
//! x1 axis), forward speed (m/s), turn rate (rad/s).
//!
//! **Units and meaning.** The state `x = (x1, x2, x3)` is the pose of the robot's reference
//! point, the midpoint of the wheel axle: `x1`, `x2` in metres, heading `x3` in radians,
//! counter-clockwise from the x1 axis. The input `u = (u1, u2)` is the forward speed (m/s) and
//! the turn rate (rad/s); in ROS conventions `u1` is `linear.x` and `u2` is `angular.z` of a
//! `geometry_msgs/Twist`. The wheel speeds of (2) ([`Robot::wheel_speeds`], left and right)
//! are in rad/s; the sampling period `dt` is in seconds.
//!
//! **Footprint.** [`Robot::with_radius`] gives the robot a round body: a disk around the
//! reference point that must stay inside the workspace C, at the samples and between them. The
//! OCP works on `C ⊖ disk` ([`Workspace::shrink`]; [`Ocp::workspace`], while
//! `OcpSpec::workspace` stays C), a convex polygon, so Lemmas 1, 2 and Theorem 6 apply to it
//! unchanged, and [`simulate`]'s dense check measures the disk against C.
//!
//! **Parameters.** [`OcpSpec`] documents what `dt`, `N`, `eta`, `Q`, `R` and `beta` trade;
//! [`auto_beta`] / [`OcpSpec::with_auto_beta`] give `beta = 1.01 q/r`, which Theorem 6 covers.
//! `docs/guide.md` in the repository goes from a robot's data sheet to a running loop, and
//! `examples/custom_robot.rs` is its Rust code.
//!
//! The public API is what this page lists; the modules themselves are private. Building an
//! [`OcpSpec`] by hand needs nalgebra's `Matrix3`/`Matrix2`: use the re-exported [`nalgebra`]
//! (`tmpc::nalgebra::Matrix3`), so an embedder needs no second copy of it.
//!
//! ```
//! use tmpc::{Controller, ControllerSettings, OcpSpec, State};
//! let mut ctrl = Controller::new(OcpSpec::paper(1), ControllerSettings::default())?;
//! let u = ctrl.step(&State::new(1.5, -1.5, 0.0))?;
//! assert!(ctrl.ocp().input_set().contains(&u, tmpc::SET_TOL));
//! # Ok::<(), tmpc::Error>(())
//! ```
#![warn(missing_docs)]

mod controller;
mod cost;
mod error;
mod maneuver;
mod model;
#[cfg(feature = "navigation")]
mod navigation;
mod near_target;
mod ocp;
mod sets;
mod simulation;
mod sqp;
#[cfg(test)]
mod test_support;
mod theory;

#[cfg(feature = "python")]
mod python;

pub use nalgebra;

pub use controller::{
    Controller, ControllerSettings, Solution, StepPath, StepReport, MAX_ACCEPT_TOLERANCE,
    MAX_MULTISTART_STARTS, MAX_MULTISTART_THREADS, MAX_STATE_HEADING, MAX_STATE_TOLERANCE,
    NEAR_TARGET_HEADING,
};
pub use cost::{CostEval, StageCost, StageKind};
pub use error::{Error, Result};
pub use maneuver::{guess_24, maneuvers, Direction, Maneuver, Split, TERMINAL_TOL};
pub use model::{xi, Discretization, Input, Robot, State, MAX_ROBOT_RATE, MIN_ROBOT_RATE};
#[cfg(feature = "navigation")]
pub use navigation::{
    simulate_navigator, simulate_navigator_with, Cell, CellKind, Cover, Map, NavigationLoop,
    Navigator, NavigatorReport, NavigatorSettings, NavigatorSpec, Overlap, Route, MAX_OBSTACLES,
    VERTEX_TOL,
};
pub use ocp::{Ocp, OcpSpec, SequenceEval, MAX_HORIZON, MAX_STAGE_COST, MAX_TARGET_HEADING};
pub use sets::{
    aux_point, HeadingSet, InputSet, TurnRateSet, Workspace, MAX_COORDINATE, MAX_SIDES, SET_TOL,
    TARGET_TOL,
};
pub use simulation::{
    simulate, simulate_with, ClosedLoop, SimulationError, DENSE_SAMPLES_PER_STEP,
    MAX_SIMULATION_STEPS,
};
pub use sqp::{
    FaultInjection, HessianMode, SqpReport, SqpSettings, SqpSolver, SqpStatus, WarmMultipliers,
    INERTIA_CORRECTION_AFTER, MAX_ITERATIONS, SCREEN_MARGIN, STALLED_STEP, WARM_QP_MAX_ITERATIONS,
};
pub use theory::{auto_beta, constants, Constants, AUTO_BETA_FACTOR};
