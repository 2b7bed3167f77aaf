//! The tolerance chain at the edges of C (issue: a robot parking against a wall must never get
//! stuck): targets on an edge and at a vertex, measured states on and slightly outside the
//! boundary, disturbances of the size of each tolerance, and the settings that would break the
//! chain.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::time::{Duration, Instant};
use tmpc::{
    simulate, xi, Controller, ControllerSettings, Error, Input, OcpSpec, SqpSettings, State,
    StepPath, SET_TOL,
};

fn spec(target: State, n: usize, beta: f64) -> OcpSpec {
    OcpSpec {
        target,
        beta,
        ..OcpSpec::paper(n)
    }
}

/// q/r of (21) for a specification.
fn beta_min(s: &OcpSpec) -> f64 {
    Controller::new(s.clone(), ControllerSettings::default())
        .unwrap()
        .constants()
        .beta_min
}

/// Independent check of a loop driven by hand: every input in U∩D, every arc (dense) in C to
/// `SET_TOL`, no error from `step`; returns the states.
fn drive(c: &mut Controller, x0: State, steps: usize) -> Vec<State> {
    let model = *c.ocp().model();
    let dt = model.dt();
    let mut xs = vec![x0];
    let mut x = x0;
    for k in 0..steps {
        let rep = c
            .step_report(&x)
            .unwrap_or_else(|e| panic!("step {k} from {x:?}: {e}"));
        let u = rep.input;
        let ocp = c.ocp();
        assert!(ocp.input_set().contains(&u, SET_TOL), "k={k} u={u:?}");
        assert!(ocp.turn_rate_set().contains(&u, SET_TOL), "k={k} u={u:?}");
        for i in 0..=64 {
            let p = xi(dt * i as f64 / 64.0, &x, &u);
            let v = ocp.workspace().max_constraint(&p.xy());
            assert!(v <= SET_TOL, "k={k}: arc leaves C by {v:e}");
        }
        x = model.f(&x, &u);
        xs.push(x);
    }
    xs
}

#[test]
fn target_on_the_top_edge_reproducer() {
    // issue reproducer 1: failed at step 49 with 1.845e-9 outside C
    let t = State::new(0.5, 2.0, 1.0);
    for beta in [10.0, 1.01 * beta_min(&spec(t, 3, 10.0))] {
        let mut c = Controller::new(spec(t, 3, beta), ControllerSettings::default()).unwrap();
        let xs = drive(&mut c, State::new(0.0, 0.0, 0.0), 80);
        assert!(
            (xs[80] - t).amax() < 1e-3,
            "beta {beta}: final {:?}",
            xs[80]
        );
        let cl = simulate(&mut c, &State::new(0.0, 0.0, 0.0), 80).expect("no failure");
        assert!(cl.max_violation <= SET_TOL);
    }
}

#[test]
fn target_at_a_corner_from_the_paper_starts() {
    let t = State::new(2.0, 2.0, FRAC_PI_4);
    for n in [3, 5] {
        let mut c = Controller::new(spec(t, n, 10.0), ControllerSettings::default()).unwrap();
        for x0 in [
            State::new(-1.5, 1.5, FRAC_PI_2),
            State::new(-1.5, -1.5, PI),
            State::new(1.5, -1.5, 0.0),
            State::new(-2.0, -2.0, FRAC_PI_4),
            State::new(2.0, -2.0, -3.0),
            State::new(0.0, 2.0, PI),
        ] {
            c.reset();
            let xs = drive(&mut c, x0, 80);
            let mut err = xs[80] - t;
            // the heading up to the shift of Remark 3
            err[2] = (err[2] + PI).rem_euclid(2.0 * PI) - PI;
            assert!(err.amax() < 1e-3, "N={n} x0={x0:?}: {:?}", xs[80]);
        }
    }
}

#[test]
fn a_disturbance_beyond_the_nominal_tolerance_keeps_the_driven_arcs_in_c() {
    // issue reproducer 2: (5e-7, 5e-7, 0) added after step 47 made step 51 apply a fallback
    // whose arc left C by 3.3e-7
    let t = State::new(2.0, 2.0, 0.0);
    let mut c = Controller::new(spec(t, 5, 10.0), ControllerSettings::default()).unwrap();
    let model = *c.ocp().model();
    let mut x = State::new(-1.5, -1.5, PI);
    for k in 0..80 {
        if k == 48 {
            x += State::new(5e-7, 5e-7, 0.0);
        }
        let rep = c
            .step_report(&x)
            .unwrap_or_else(|e| panic!("step {k}: {e}"));
        assert!(
            rep.max_violation <= c.settings().accept_tolerance,
            "k={k}: {rep:?}"
        );
        // the plan the controller applies is admissible from the state it planned from: every
        // state to SET_TOL along the undisturbed loop; from the disturbed step on at least an
        // admissible continuation (its first step, the arc the robot drives, to SET_TOL; the
        // rest to accept_tolerance), as every candidate and every applied SQP result is
        let (inputs, plan) = c.plan().unwrap();
        let ws = c.ocp().workspace();
        let rest = if k < 48 {
            SET_TOL
        } else {
            c.settings().accept_tolerance
        };
        for (j, s) in plan.iter().enumerate() {
            let tol = if j <= 1 { SET_TOL } else { rest };
            assert!(ws.max_constraint(&s.xy()) <= tol, "k={k}, state {j}");
        }
        for i in 0..=64 {
            let p = xi(model.dt() * i as f64 / 64.0, &plan[0], &inputs[0]);
            assert!(
                ws.max_constraint(&p.xy()) <= SET_TOL,
                "k={k}: the first arc"
            );
        }
        if k == 48 {
            assert!(!rep.nominal, "a 5e-7 disturbance is not nominal");
        }
        x = model.f(&plan[0], &rep.input);
    }
    assert!((x - t).amax() < 1e-3);
}

#[test]
fn states_slightly_outside_are_projected_and_reported() {
    let t = State::new(0.5, 2.0, 1.0);
    let mut c = Controller::new(spec(t, 1, 10.0), ControllerSettings::default()).unwrap();
    // within SET_TOL: used as it is
    let r = c
        .step_report(&State::new(0.0, 2.0 + 0.5 * SET_TOL, 0.0))
        .unwrap();
    assert_eq!(r.projection, 0.0);
    // beyond SET_TOL, within state_tolerance (1e-6): projected onto the edge
    for (x, want) in [
        (State::new(0.0, 2.0 + 5e-7, 0.0), 5e-7),
        (State::new(2.0 + 3e-7, 2.0 + 4e-7, 0.0), 4e-7), // a corner
        (State::new(-2.0 - 9e-7, 0.3, -2.0), 9e-7),
    ] {
        c.reset();
        let r = c.step_report(&x).unwrap();
        assert!(
            (r.projection - want).abs() < 1e-12,
            "{x:?}: {}",
            r.projection
        );
        let (_, plan) = c.plan().unwrap();
        assert!(c.ocp().workspace().max_constraint(&plan[0].xy()) <= 0.0 + 1e-15);
        // a warm step from the same measured state works too
        let r = c.step_report(&x).unwrap();
        assert!(r.projection > 0.0 && r.path != StepPath::Cold);
    }
    // clearly outside: an error naming x
    let e = c.step(&State::new(0.0, 2.0 + 2e-6, 0.0)).unwrap_err();
    assert!(matches!(e, Error::OutsideSet { name: "x", .. }), "{e:?}");
    // headings outside E with Remark 3 off
    let settings = ControllerSettings {
        normalize_heading: false,
        ..Default::default()
    };
    let mut c = Controller::new(spec(t, 1, 10.0), settings).unwrap();
    let r = c
        .step_report(&State::new(0.0, 0.0, 1.0 + PI + 5e-7))
        .unwrap();
    assert!((r.projection - 5e-7).abs() < 1e-12);
    let e = c.step(&State::new(0.0, 0.0, 1.0 + PI + 1e-5)).unwrap_err();
    assert!(matches!(e, Error::OutsideSet { name: "x", .. }), "{e:?}");
}

#[test]
fn settings_that_break_the_chain_are_rejected() {
    let bad = [
        (
            ControllerSettings {
                nominal_tolerance: 1.0,
                ..Default::default()
            },
            "nominal_tolerance",
        ),
        (
            ControllerSettings {
                accept_tolerance: 1.0,
                ..Default::default()
            },
            "accept_tolerance",
        ),
        (
            ControllerSettings {
                accept_tolerance: 1e-10,
                nominal_tolerance: 1e-11,
                ..Default::default()
            },
            "accept_tolerance",
        ),
        (
            ControllerSettings {
                state_tolerance: 1e-10,
                ..Default::default()
            },
            "state_tolerance",
        ),
        (
            ControllerSettings {
                state_tolerance: 1.0,
                ..Default::default()
            },
            "state_tolerance",
        ),
        (
            ControllerSettings {
                multistart_perturbations: 1 << 40,
                ..Default::default()
            },
            "multistart_perturbations",
        ),
        (
            ControllerSettings {
                multistart_polish: 1 << 40,
                ..Default::default()
            },
            "multistart_polish",
        ),
    ];
    for (s, name) in bad {
        match s.validate() {
            Err(Error::InvalidArgument { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
        assert!(Controller::new(OcpSpec::paper(1), s).is_err());
    }
}

#[test]
fn a_failed_step_leaves_no_report_and_simulate_keeps_the_partial_loop() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    c.step(&State::new(0.0, 0.0, 0.0)).unwrap();
    assert!(c.last_step().is_some());
    assert!(c.step(&State::new(5.0, 0.0, 0.0)).is_err());
    assert!(c.last_step().is_none());
    // an interruption after 7 steps: the error carries those steps
    let e =
        tmpc::simulate_with(&mut c, &State::new(-1.5, 1.5, 0.0), 50, &mut |k| k == 7).unwrap_err();
    assert_eq!(e.step, 7);
    assert_eq!(e.error, Error::Interrupted);
    assert_eq!(e.partial.states.len(), 8);
    assert_eq!(e.partial.inputs.len(), 7);
    assert_eq!(e.partial.values.len(), 7);
    assert_eq!(e.partial.decrease_margins.len(), 6);
    // the same steps as an uninterrupted loop
    let full = simulate(&mut c, &State::new(-1.5, 1.5, 0.0), 10).unwrap();
    assert_eq!(&full.states[..8], &e.partial.states[..]);
    // x0 rejected: step 0, the loop holds x0 only
    let e = simulate(&mut c, &State::new(0.0, 3.0, 0.0), 5).unwrap_err();
    assert_eq!(e.step, 0);
    assert!(matches!(e.error, Error::OutsideSet { name: "x0", .. }));
    assert_eq!(e.partial.states.len(), 1);
    // absurd step counts are an error at once (no reservation)
    let e = simulate(&mut c, &State::new(0.0, 0.0, 0.0), usize::MAX).unwrap_err();
    assert!(matches!(
        e.error,
        Error::InvalidArgument { name: "steps", .. }
    ));
}

#[test]
fn the_time_budget_bounds_a_cold_step() {
    let budget = Duration::from_millis(20);
    let settings = ControllerSettings {
        sqp: SqpSettings {
            time_budget: Some(budget),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut c = Controller::new(OcpSpec::paper(60), settings).unwrap();
    let t0 = Instant::now();
    let rep = c.step_report(&State::new(1.5, -1.5, 0.0)).unwrap();
    let took = t0.elapsed();
    // one SQP iteration of N = 60 takes a few ms: the step ends within the budget plus a few
    // iterations (generous bound: shared CI machines)
    assert!(took < budget * 10, "cold step took {took:?}");
    assert!(rep.max_violation <= c.settings().accept_tolerance);
    let u: Input = rep.input;
    assert!(c.ocp().input_set().contains(&u, SET_TOL));
}

/// A budget beyond the clock's range (`Duration::MAX`) is no deadline: the steps are those of
/// a controller without a budget (it used to overflow `Instant + Duration`, a panic).
#[test]
fn a_budget_beyond_the_clock_is_no_deadline() {
    let settings = ControllerSettings {
        sqp: SqpSettings {
            time_budget: Some(Duration::MAX),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut c = Controller::new(OcpSpec::paper(1), settings).unwrap();
    let mut free = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    let mut x = State::new(1.5, -1.5, 0.0);
    for _ in 0..5 {
        let (a, b) = (c.step_report(&x).unwrap(), free.step_report(&x).unwrap());
        assert_eq!(a.input, b.input);
        assert_eq!(a.sqp.status, b.sqp.status);
        x = c.ocp().model().f(&x, &a.input);
    }
}

#[test]
fn the_target_may_lie_on_c_to_half_of_set_tol() {
    let inside = State::new(0.5, 2.0 + 0.4 * SET_TOL, 1.0);
    let mut c = Controller::new(spec(inside, 1, 10.0), ControllerSettings::default()).unwrap();
    let cl = simulate(&mut c, &State::new(-1.0, 1.9, 0.0), 60).expect("no failure");
    assert!(cl.max_violation <= SET_TOL);
    assert!((cl.states[60] - inside).amax() < 1e-3);
    let outside = State::new(0.5, 2.0 + 0.6 * SET_TOL, 1.0);
    let e = tmpc::Ocp::new(spec(outside, 1, 10.0)).unwrap_err();
    assert!(
        matches!(e, Error::OutsideSet { name: "target", .. }),
        "{e:?}"
    );
}
