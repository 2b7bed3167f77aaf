//! An embedded controller loop driving the tmpc crate directly (no Python): the robot of
//! Section VI parks from three poses. Run with `cargo run --release --example embedded_loop`.
//!
//! In a real robot, `measure()` reads the pose estimate and `apply()` sends the wheel speeds to
//! the motor drivers; here both are the exact model.

use std::f64::consts::{FRAC_PI_2, PI};
use tmpc::{Controller, ControllerSettings, OcpSpec, State, StepPath};

fn main() -> Result<(), tmpc::Error> {
    let spec = OcpSpec::paper(5);
    let robot = spec.robot;
    let target = spec.target;
    // built once, before the loop: all solver memory is allocated here
    let mut ctrl = Controller::new(spec, ControllerSettings::default())?;
    let c = ctrl.constants();
    println!(
        "r = {:.4}, q = {:.4}, beta_min = q/r = {:.1} (beta = 10 {} the condition of Theorem 6)",
        c.r,
        c.q,
        c.beta_min,
        if c.beta_satisfies_theorem(10.0) {
            "meets"
        } else {
            "does not meet"
        }
    );
    for start in [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ] {
        ctrl.reset();
        let mut x = start;
        let (mut fallbacks, mut worst_us) = (0, 0.0_f64);
        let mut steps = 0;
        while (x - target).norm() > 1e-3 && steps < 100 {
            let report = ctrl.step_report(&x)?; // feedback (19)
            let omega = robot.wheel_speeds(&report.input); // (2): left/right wheel speeds
            assert!(omega.amax() <= robot.omega_max() + 1e-9);
            if report.path == StepPath::Fallback {
                fallbacks += 1;
            }
            if report.path != StepPath::Cold {
                worst_us = worst_us.max(report.solve_time.as_secs_f64() * 1e6);
            }
            x = ctrl.ocp().model().f(&x, &report.input); // apply for dt, measure again
            steps += 1;
        }
        println!(
            "start {:?}: parked in {steps} steps (error {:.1e}), fallbacks {fallbacks}, slowest warm step {worst_us:.0} us",
            start.as_slice(),
            (x - target).norm()
        );
    }
    Ok(())
}
