//! A custom robot in a custom room: not `OcpSpec::paper`. A differential-drive robot with
//! 0.12 m wheels, a 0.32 m track, wheels limited to 10 rad/s and a round body of radius 0.22 m
//! parks in a five-sided room (a 4 m x 3 m room with one corner cut off), from three poses.
//! The terminal weight is `beta = 1.01 q/r` ([`OcpSpec::with_auto_beta`]), which Theorem 6
//! covers.
//!
//! Run with `cargo run --release --example custom_robot`. `cargo test --release` runs the same
//! code through the test at the bottom of this file (`[[example]] test = true` in Cargo.toml),
//! which checks the summary.
//!
//! In a robot, `measure()` below is the odometry (or localization) pose at a fixed rate of
//! `1/dt`, and the command goes out as a ROS `geometry_msgs/Twist` (`linear.x = u1` in m/s,
//! `angular.z = u2` in rad/s) or as wheel speeds (rad/s) to the motor driver; here the exact
//! model (6) plays the robot.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use tmpc::{xi, Controller, ControllerSettings, OcpSpec, Robot, State, Workspace};

/// What one parking run did.
#[derive(Debug, Clone, Copy)]
struct Run {
    /// Steps until the pose was within 1 mm / 1 mrad of the target (`None`: not reached).
    steps_to_target: Option<usize>,
    /// Smallest distance (m) of the reference point to a wall of the room along the whole
    /// continuous-time path (64 samples per step), minus the body radius: >= 0 means the body
    /// never touched a wall.
    wall_margin: f64,
    /// Largest wheel speed used, as a fraction of `omega_max`.
    wheel_load: f64,
    /// Steps that applied the certified fallback instead of the SQP result.
    fallbacks: usize,
}

/// Largest number of control steps of one run.
const MAX_STEPS: usize = 200;

/// The room C, the robot and the OCP of this example.
fn spec() -> Result<OcpSpec, tmpc::Error> {
    // d = 0.12 m, b = 0.32 m, omega_max = 10 rad/s: top speed d omega_max / 2 = 0.6 m/s, top
    // turn rate d omega_max / b = 3.75 rad/s; a round body of radius 0.22 m
    let robot = Robot::new(0.12, 0.32, 10.0)?.with_radius(0.22)?;
    // the room, counter-clockwise (either orientation is accepted), in metres
    let room = Workspace::polygon(&[
        Vector2::new(0.0, 0.0),
        Vector2::new(4.0, 0.0),
        Vector2::new(4.0, 2.2),
        Vector2::new(3.2, 3.0),
        Vector2::new(0.0, 3.0),
    ])?;
    let spec = OcpSpec {
        robot,
        workspace: room,
        // park facing the wall x1 = 4 m, its body 3 cm from it
        target: State::new(4.0 - 0.22 - 0.03, 1.0, 0.0),
        dt: 0.2,
        horizon: 5,
        eta: 0.7,
        q: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.3)),
        r: Matrix2::from_diagonal(&Vector2::new(1.0, 0.1)),
        beta: 1.0, // replaced by 1.01 q/r below
    };
    spec.with_auto_beta()
}

/// Distance of `p` to the nearest wall of `room` (positive inside): the smallest
/// `b_i - a_i . p` over the room's own edges, not the shrunk set the controller uses.
fn wall_distance(room: &Workspace, p: &Vector2<f64>) -> f64 {
    room.normals()
        .iter()
        .zip(room.offsets())
        .map(|(a, b)| b - a.dot(p))
        .fold(f64::INFINITY, f64::min)
}

/// Park from each start; the exact model plays the robot.
fn run() -> Result<Vec<Run>, tmpc::Error> {
    let spec = spec()?;
    let (robot, room, target, dt) = (spec.robot, spec.workspace.clone(), spec.target, spec.dt);
    let mut ctrl = Controller::new(spec, ControllerSettings::default())?;
    let starts = [
        State::new(0.5, 0.5, 0.0),                  // near a corner
        State::new(1.0, 2.7, std::f64::consts::PI), // body 8 cm from the far wall
        State::new(3.0, 2.5, -1.0),                 // under the cut corner
    ];
    let mut runs = Vec::new();
    for start in starts {
        ctrl.reset(); // a new run: the next step solves cold
        let mut x = start;
        let mut run = Run {
            steps_to_target: None,
            wall_margin: f64::INFINITY,
            wheel_load: 0.0,
            fallbacks: 0,
        };
        for k in 0..MAX_STEPS {
            let measured = x; // measure(): the odometry pose (x1 [m], x2 [m], x3 [rad])
            if (measured - target).amax() <= 1e-3 {
                run.steps_to_target = Some(k);
                break;
            }
            let report = ctrl.step_report(&measured)?; // feedback (19)
            let u = report.input;
            // a ROS Twist: linear.x = u[0] (m/s), angular.z = u[1] (rad/s); or wheel speeds
            let (_linear_x, _angular_z) = (u[0], u[1]);
            let omega = robot.wheel_speeds(&u); // (2), rad/s (left, right)
            run.wheel_load = run.wheel_load.max(omega.amax() / robot.omega_max());
            if report.path == tmpc::StepPath::Fallback {
                run.fallbacks += 1;
            }
            // the body between the samples: the reference point's arc (6), densely
            for i in 0..=64 {
                let p = xi(dt * i as f64 / 64.0, &measured, &u).xy();
                run.wall_margin = run
                    .wall_margin
                    .min(wall_distance(&room, &p) - robot.radius());
            }
            x = ctrl.ocp().model().f(&measured, &u); // the robot moves for dt
        }
        runs.push(run);
    }
    Ok(runs)
}

fn main() -> Result<(), tmpc::Error> {
    let spec = spec()?;
    let k = tmpc::constants(&spec.robot, &spec.workspace, &spec.target, &spec.q, &spec.r)?;
    println!(
        "custom robot: radius {} m, {} walls ({} after shrinking by the radius), beta = {:.2} \
         = 1.01 q/r (Theorem 6 {})",
        spec.robot.radius(),
        spec.workspace.len(),
        spec.workspace.shrink(spec.robot.radius())?.len(),
        spec.beta,
        if k.beta_satisfies_theorem(spec.beta) {
            "applies"
        } else {
            "does not apply"
        }
    );
    for (i, r) in run()?.iter().enumerate() {
        println!(
            "start {i}: parked after {} steps ({:.1} s), closest body-to-wall distance {:.3} m, \
             peak wheel speed {:.0}% of omega_max, {} fallback steps",
            r.steps_to_target.map_or("-".into(), |s| s.to_string()),
            r.steps_to_target.map_or(f64::NAN, |s| s as f64 * spec.dt),
            r.wall_margin,
            100.0 * r.wheel_load,
            r.fallbacks
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The example parks from every start, its body never leaves the room (dense check against
    /// the room's own walls), its wheels stay within their limit, and beta is covered by
    /// Theorem 6.
    #[test]
    fn the_custom_robot_parks_with_its_body_inside_the_room() {
        let spec = spec().unwrap();
        let k =
            tmpc::constants(&spec.robot, &spec.workspace, &spec.target, &spec.q, &spec.r).unwrap();
        assert!(k.beta_satisfies_theorem(spec.beta));
        for (i, r) in run().unwrap().iter().enumerate() {
            assert!(r.steps_to_target.is_some(), "start {i}: {r:?}");
            assert!(r.wall_margin >= -1e-9, "start {i}: {r:?}");
            assert!(r.wheel_load <= 1.0 + 1e-9, "start {i}: {r:?}");
        }
    }
}
