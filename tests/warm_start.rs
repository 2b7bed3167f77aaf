//! The warm step's shortcuts and starts: the active-set QP leaves the closed loops' values as
//! the interior-point QPs give them; a QP whose equality rows are infeasible (the linearized
//! nonholonomic model at rest cannot reach x* exactly) skips the interior-point QPs; a
//! non-nominal step warm-started from the re-anchored plan needs no more SQP iterations away
//! from x* than a nominal one. Counts, not times.

mod common;

use common::paper_starts;
use tmpc::{Controller, ControllerSettings, OcpSpec, SqpSettings, State, StepReport};

/// The warm-step reports of the three Section VI loops (60 steps), with seeded state noise of
/// size `sigma` after every step (projected back onto C).
fn loops(n: usize, settings: ControllerSettings, sigma: f64) -> Vec<(State, StepReport)> {
    let mut ctrl = Controller::new(OcpSpec::paper(n), settings).unwrap();
    let mut seed = 0x1234_5678u64;
    let mut noise = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * sigma
    };
    let mut out = Vec::new();
    for x0 in paper_starts() {
        ctrl.reset();
        let mut x = x0;
        for k in 0..60 {
            let r = ctrl.step_report(&x).unwrap();
            if k > 0 {
                out.push((x, r));
            }
            x = ctrl.ocp().model().f(&x, &r.input);
            if sigma > 0.0 {
                x += State::new(noise(), noise(), noise());
                let p = ctrl.ocp().workspace().nearest_point(&x.xy());
                x[0] = p[0];
                x[1] = p[1];
            }
        }
    }
    out
}

fn with_sqp(sqp: SqpSettings) -> ControllerSettings {
    ControllerSettings {
        sqp,
        ..ControllerSettings::default()
    }
}

#[test]
fn active_set_qp_keeps_the_closed_loop_values() {
    for n in [1, 5, 10] {
        let on = loops(n, ControllerSettings::default(), 0.0);
        let off = loops(
            n,
            with_sqp(SqpSettings {
                active_set_qp: false,
                ..SqpSettings::default()
            }),
            0.0,
        );
        let (mut qps, mut shortcut) = (0, 0);
        for ((xa, a), (xb, b)) in on.iter().zip(&off) {
            // the same loops: values to the SQP's tolerances, in the units of V; near x* the
            // OCP is degenerate (flat), so the inputs, and the states after them, may differ by
            // 1e-4 while the values agree
            assert!((xa - xb).amax() <= 1e-3, "N={n}: states {xa} vs {xb}");
            assert!(
                (a.value - b.value).abs() <= 1e-8 * b.value.abs().max(1.0),
                "N={n}: value {} with the active-set QP, {} without",
                a.value,
                b.value
            );
            qps += a.sqp.iterations;
            shortcut += a.sqp.active_set_qps;
        }
        // most QPs of a warm step keep the active set of the previous one
        assert!(
            shortcut * 10 >= qps * 8,
            "N={n}: {shortcut} of {qps} QPs by the active-set QP"
        );
    }
}

#[test]
fn infeasible_linearization_at_rest_skips_the_interior_point_qps() {
    // real-time mode at N = 10 from the parallel-parking start: the robot ends 5e-8 from x*,
    // where the linearized equality rows are infeasible by about 1e-8; the interior-point
    // method needed its 200-iteration cap twice per step there (416 iterations) before the
    // elastic QP. Now the active-set QP proves the infeasibility: the converged controller goes
    // on with the elastic QP, the real-time one applies its certified candidate.
    use tmpc::SqpStatus;
    for real_time in [true, false] {
        let settings = ControllerSettings {
            real_time,
            ..ControllerSettings::default()
        };
        let mut ctrl = Controller::new(OcpSpec::paper(10), settings).unwrap();
        let mut x = State::new(1.5, -1.5, 0.0);
        let (mut most, mut elastic, mut infeasible) = (0, 0, 0);
        for k in 0..60 {
            let r = ctrl.step_report(&x).unwrap();
            if k > 0 {
                most = most.max(r.sqp.qp_iterations);
                elastic += r.sqp.elastic_qps;
                infeasible += usize::from(r.sqp.status == SqpStatus::InfeasibleSubproblem);
            }
            x = ctrl.ocp().model().f(&x, &r.input);
        }
        if real_time {
            assert!(
                infeasible > 0,
                "the case no longer reaches the infeasible linearization"
            );
            assert_eq!(elastic, 0, "real-time mode solved elastic QPs");
        }
        assert!(
            most <= 60,
            "real_time={real_time}: a warm step took {most} interior-point iterations"
        );
    }
}

#[test]
fn reanchored_noisy_steps_need_no_more_iterations_than_nominal_ones_away_from_x_star() {
    let target = State::new(1.5, 1.5, 0.0);
    for n in [1, 5] {
        let mean_far = |reports: &[(State, StepReport)]| {
            let far: Vec<_> = reports
                .iter()
                .filter(|(x, _)| (x - target).amax() >= 0.2)
                .collect();
            far.iter().map(|(_, r)| r.sqp.iterations).sum::<usize>() as f64 / far.len() as f64
        };
        let nominal = mean_far(&loops(n, ControllerSettings::default(), 0.0));
        let noisy = mean_far(&loops(n, ControllerSettings::default(), 1e-3));
        assert!(
            noisy <= nominal + 0.25,
            "N={n}: {noisy:.2} SQP iterations per noisy step, {nominal:.2} per nominal one"
        );
    }
}
