//! Closed loops of Section VI, the certified fallback under faults, Remark 3 and bad input.

use std::f64::consts::PI;
use std::time::Duration;
use tmpc::{
    simulate, Controller, ControllerSettings, Error, OcpSpec, SqpSettings, State, StepPath, SET_TOL,
};

mod common;
use common::paper_starts;

/// Every applied input in U∩D, every state in X∩E, the loop reaches x*.
fn check_loop(c: &mut Controller, x0: &State, steps: usize, tol_final: f64) -> tmpc::ClosedLoop {
    let cl = simulate(c, x0, steps).unwrap();
    let ocp = c.ocp();
    for u in &cl.inputs {
        assert!(ocp.input_set().contains(u, 1e-9), "input {u:?} outside U");
        assert!(
            ocp.turn_rate_set().contains(u, 1e-9),
            "input {u:?} outside D"
        );
    }
    assert!(
        cl.max_violation <= 1e-9,
        "dense violation {}",
        cl.max_violation
    );
    let err = (cl.states.last().unwrap() - ocp.target()).norm();
    assert!(err <= tol_final, "final error {err}");
    cl
}

#[test]
fn section_vi_closed_loops_converge_with_value_decrease() {
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        for x0 in paper_starts() {
            let cl = check_loop(&mut c, &x0, 60, 1e-3);
            for (k, m) in cl.decrease_margins.iter().enumerate() {
                assert!(
                    *m >= -1e-9 * cl.values[k].max(1.0),
                    "N={n} x0={x0:?}: (25) fails at k={k}: margin {m}"
                );
            }
            // the value is the cost of the sequence the controller applied
            assert!(cl.values[0] > 0.0 && cl.values[60] < 1e-3 * cl.values[0]);
        }
    }
}

#[test]
fn one_sqp_iteration_still_gives_admissible_inputs_and_convergence() {
    let settings = ControllerSettings {
        sqp: SqpSettings {
            max_iterations: 1,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut c = Controller::new(OcpSpec::paper(1), settings).unwrap();
    let cl = check_loop(&mut c, &paper_starts()[0], 80, 1e-3);
    for (k, m) in cl.decrease_margins.iter().enumerate() {
        assert!(*m >= -1e-9 * cl.values[k].max(1.0), "k={k} margin {m}");
    }
}

/// A warm SQP cut off by a cap of two iterations stops at an iterate that misses x* by about
/// the square of its last step (the terminal equality is linearized), above `accept_tolerance`:
/// it fell back to the certified candidate at 84 and 64 of the 180 steps of the Section VI loops
/// at N = 1 and 5. Repaired like the shifted candidate (Gauss-Newton on the four terminal
/// inputs) and certified like any result, it is applied: 3 and 0 fallbacks, and (25) holds at
/// every step as along the converged loops (without the repair it failed at step 3 at N = 1:
/// with the paper's beta < q/r the shifted candidate alone does not guarantee it).
#[test]
fn a_warm_sqp_cut_off_by_its_cap_applies_its_repaired_iterate() {
    for n in [1usize, 5] {
        let settings = ControllerSettings {
            warm_max_iterations: 2,
            ..Default::default()
        };
        let mut c = Controller::new(OcpSpec::paper(n), settings).unwrap();
        let mut fallbacks = 0;
        let mut unconverged = 0;
        for x0 in paper_starts() {
            let cl = check_loop(&mut c, &x0, 60, 1e-3);
            for (k, m) in cl.decrease_margins.iter().enumerate() {
                assert!(
                    *m >= -1e-9 * cl.values[k].max(1.0),
                    "N={n} x0={x0:?}: (25) fails at k={k}: margin {m}"
                );
            }
            fallbacks += cl.fallbacks();
            // the same loop step by step: applied results of capped runs
            c.reset();
            let mut x = x0;
            for _ in 0..60 {
                let rep = c.step_report(&x).unwrap();
                unconverged += usize::from(
                    rep.path == StepPath::Sqp && rep.sqp.status == tmpc::SqpStatus::IterationLimit,
                );
                x = c.ocp().model().f(&x, &rep.input);
            }
        }
        assert!(fallbacks <= 6, "N={n}: {fallbacks} of 180 steps fell back");
        assert!(
            unconverged >= 60,
            "N={n}: {unconverged} capped results applied"
        );
    }
}

#[test]
fn tiny_time_budget_falls_back_and_converges() {
    let settings = ControllerSettings {
        sqp: SqpSettings {
            time_budget: Some(Duration::from_nanos(1)),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut c = Controller::new(OcpSpec::paper(5), settings).unwrap();
    // with no QP allowed, every warm step applies the certified candidate: as the fallback, or
    // as the SQP result when the candidate already satisfies the KKT test with the shifted
    // multipliers of the previous step; a candidate that waits (a guess (24) or its shift)
    // gives way to a cheaper prompt guess, which moves
    let mut x = paper_starts()[2];
    let _ = c.step(&x).map(|u| x = c.ocp().model().f(&x, &u));
    let mut prompt = 0;
    for _ in 0..40 {
        let rep = c.step_report(&x).unwrap();
        assert_eq!(rep.sqp.iterations, 0);
        assert!(rep.path == StepPath::Fallback || rep.sqp.status == tmpc::SqpStatus::Converged);
        let tol = 1e-12 * rep.value.max(1.0);
        assert!(rep.value <= rep.candidate_cost + tol);
        if rep.value < rep.candidate_cost - tol {
            assert!(rep.path == StepPath::Fallback && rep.input != tmpc::Input::zeros());
            prompt += 1;
        }
        // (before the prompt guess the robot stood still at the fifth step)
        let far = (x - c.ocp().target()).amax() > 0.1;
        assert!(
            !far || rep.input != tmpc::Input::zeros(),
            "stood still at {x:?}"
        );
        x = c.ocp().model().f(&x, &rep.input);
    }
    assert!(prompt >= 1, "{prompt} prompt guesses applied");
    let cl = check_loop(&mut c, &paper_starts()[2], 80, 1e-3);
    for (k, m) in cl.decrease_margins.iter().enumerate() {
        assert!(*m >= -1e-9 * cl.values[k].max(1.0), "k={k} margin {m}");
    }
}

/// Forced QP failures (fault injection): with every QP failing, the SQP reports
/// `numerical_failure`, every warm step applies the certified candidate, and the loop still
/// converges with admissible inputs; with every third QP failing (the elastic QP takes over) the
/// same holds.
#[test]
fn forced_qp_failures_fall_back_and_converge() {
    for period in [1usize, 3] {
        let settings = ControllerSettings {
            sqp: SqpSettings {
                faults: tmpc::FaultInjection {
                    qp_failure_period: period,
                },
                ..Default::default()
            },
            ..Default::default()
        };
        let mut c = Controller::new(OcpSpec::paper(1), settings).unwrap();
        let x0 = paper_starts()[0];
        if period == 1 {
            // the cold solve returns the best guess itself: admissible, not optimal
            let sol = c.solve(&x0).unwrap();
            assert_eq!(sol.sqp.status, tmpc::SqpStatus::NumericalFailure);
            assert_eq!(sol.sqp.iterations, 1);
            assert_eq!(sol.sqp.qp_iterations, 0);
            assert!(sol.max_violation <= c.settings().accept_tolerance);
            let mut x = x0;
            let _ = c.step(&x).map(|u| x = c.ocp().model().f(&x, &u));
            for _ in 0..20 {
                let rep = c.step_report(&x).unwrap();
                assert!(rep.sqp.iterations <= 1);
                assert!(
                    rep.path == StepPath::Fallback || rep.sqp.status == tmpc::SqpStatus::Converged,
                    "{rep:?}"
                );
                x = c.ocp().model().f(&x, &rep.input);
            }
        }
        let cl = check_loop(&mut c, &x0, 80, 1e-3);
        assert!(cl.fallbacks() > 0, "period {period}: no fallback used");
    }
}

#[test]
fn perturbed_states_keep_inputs_admissible() {
    let mut c = Controller::new(OcpSpec::paper(3), ControllerSettings::default()).unwrap();
    let ocp = c.ocp().clone();
    let mut x = paper_starts()[1];
    for k in 0..70 {
        let u = c.step(&x).unwrap();
        assert!(ocp.input_set().contains(&u, 1e-9) && ocp.turn_rate_set().contains(&u, 1e-9));
        x = ocp.model().f(&x, &u);
        if k % 7 == 3 && k < 40 {
            // a disturbance that keeps the robot inside the workspace
            let d = State::new(0.01, -0.01, 0.02);
            let xp = x + d;
            if ocp.workspace().contains(&xp.xy(), 0.0) {
                x = xp;
            }
            let rep = c.step_report(&x).unwrap();
            assert!(!rep.nominal);
            x = ocp.model().f(&x, &rep.input);
        }
    }
    assert!((x - ocp.target()).norm() <= 1e-3, "final state {x:?}");
}

#[test]
fn remark_3_shifts_headings_outside_e() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    let base = State::new(-1.0, 0.5, 0.7);
    let u0 = c.solve(&base).unwrap();
    for j in [-3.0, 2.0, 160.0] {
        let x = State::new(base[0], base[1], base[2] + 2.0 * PI * j);
        let s = c.solve(&x).unwrap();
        // same local minimum; values agree to the solver accuracy (feasibility 1e-8 times the
        // multipliers), not to rounding
        assert!(
            (s.cost - u0.cost).abs() <= 1e-7 * u0.cost,
            "j={j}: {} vs {}",
            s.cost,
            u0.cost
        );
        assert!((s.heading_shift - 2.0 * PI * j).abs() < 1e-6);
        assert!((s.inputs[0] - u0.inputs[0]).amax() < 1e-5);
    }
    let strict = ControllerSettings {
        normalize_heading: false,
        ..Default::default()
    };
    let mut c = Controller::new(OcpSpec::paper(1), strict).unwrap();
    let err = c.solve(&State::new(0.0, 0.0, 4.0)).unwrap_err();
    assert!(matches!(err, Error::OutsideSet { name: "x0", .. }), "{err}");
}

#[test]
fn bad_states_are_errors() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    for x in [
        State::new(f64::NAN, 0.0, 0.0),
        State::new(0.0, f64::INFINITY, 0.0),
        State::new(0.0, 0.0, f64::NEG_INFINITY),
    ] {
        assert!(matches!(
            c.step(&x),
            Err(Error::InvalidArgument { name: "x", .. })
        ));
    }
    // beyond SET_TOL but within state_tolerance: projected onto C, not an error
    let r = c
        .step_report(&State::new(2.0 + 10.0 * SET_TOL, 0.0, 0.0))
        .unwrap();
    assert!((r.projection - 10.0 * SET_TOL).abs() < 1e-15);
    let outside = State::new(2.0 + 10.0 * c.settings().state_tolerance, 0.0, 0.0);
    assert!(matches!(
        c.step(&outside),
        Err(Error::OutsideSet { name: "x", .. })
    ));
    assert!(matches!(
        c.solve(&outside),
        Err(Error::OutsideSet { name: "x0", .. })
    ));
}

#[test]
fn bad_specifications_are_errors() {
    let good = OcpSpec::paper(1);
    let s = ControllerSettings::default();
    let cases: Vec<(OcpSpec, &str)> = vec![
        (
            OcpSpec {
                horizon: 0,
                ..good.clone()
            },
            "horizon",
        ),
        (
            OcpSpec {
                dt: 0.0,
                ..good.clone()
            },
            "dt",
        ),
        (
            OcpSpec {
                dt: -0.5,
                ..good.clone()
            },
            "dt",
        ),
        (
            OcpSpec {
                eta: 0.4,
                ..good.clone()
            },
            "eta",
        ),
        (
            OcpSpec {
                eta: 1.0,
                ..good.clone()
            },
            "eta",
        ),
        (
            OcpSpec {
                beta: 0.0,
                ..good.clone()
            },
            "beta",
        ),
        (
            OcpSpec {
                q: -good.q,
                ..good.clone()
            },
            "Q",
        ),
        (
            OcpSpec {
                r: nalgebra::Matrix2::new(1.0, 2.0, 0.0, 1.0),
                ..good.clone()
            },
            "R",
        ),
        (
            OcpSpec {
                target: State::new(3.0, 0.0, 0.0),
                ..good.clone()
            },
            "target",
        ),
        (
            OcpSpec {
                target: State::new(0.0, f64::NAN, 0.0),
                ..good.clone()
            },
            "target",
        ),
    ];
    for (spec, name) in cases {
        match Controller::new(spec, s) {
            Err(Error::InvalidArgument { name: n, .. })
            | Err(Error::OutsideSet { name: n, .. }) => {
                assert_eq!(n, name)
            }
            Err(e) => panic!("{name}: unexpected error {e}"),
            Ok(_) => panic!("{name}: accepted"),
        }
    }
}

/// The predicted warm start changes where the SQP starts, not what it finds: along the paper's
/// closed loops (N = 1 and 5) every converged step has the same value as with the plain shifted
/// warm start, and the prediction needs fewer SQP iterations in total.
#[test]
fn predicted_warm_start_finds_the_same_values_with_fewer_iterations() {
    for n in [1usize, 5] {
        let plain = ControllerSettings {
            warm_start_prediction: false,
            ..ControllerSettings::default()
        };
        let mut with = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let mut without = Controller::new(OcpSpec::paper(n), plain).unwrap();
        let (mut its_with, mut its_without, mut compared) = (0, 0, 0);
        for x0 in paper_starts() {
            with.reset();
            without.reset();
            let mut x = x0;
            // the first 25 steps: the robot is still far from x* (values >= 1e-2)
            for k in 0..25 {
                let a = with.step_report(&x).unwrap();
                let b = without.step_report(&x).unwrap();
                if k > 0 {
                    its_with += a.sqp.iterations;
                    its_without += b.sqp.iterations;
                }
                if a.path == StepPath::Sqp && b.path == StepPath::Sqp {
                    let rel = (a.value - b.value).abs() / b.value.abs().max(1.0);
                    assert!(
                        rel <= 1e-8,
                        "N={n} step {k}: {} vs {} ({:?} / {:?})",
                        a.value,
                        b.value,
                        a.sqp,
                        b.sqp
                    );
                    compared += 1;
                }
                // both loops follow the same state (the inputs agree to the SQP tolerance)
                x = with.ocp().model().f(&x, &b.input);
            }
        }
        assert!(compared >= 60, "N={n}: only {compared} steps compared");
        assert!(
            its_with < its_without,
            "N={n}: {its_with} SQP iterations with prediction, {its_without} without"
        );
    }
}

/// The multistart's first phase on two threads returns exactly the solution of one thread
/// (bit for bit), for random states and N = 1 and 3.
#[test]
fn multistart_threads_do_not_change_the_solution() {
    let mut rng = 0x9e37_79b9_7f4a_7c15_u64;
    let mut next = move || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    for n in [1usize, 3] {
        let two = ControllerSettings {
            multistart_threads: 2,
            ..ControllerSettings::default()
        };
        let mut c1 = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let mut c2 = Controller::new(OcpSpec::paper(n), two).unwrap();
        // random states, and x* and a state beside it, where there are fewer structured
        // guesses than threads (a helper thread then first runs in the perturbation part)
        let target = *c1.ocp().target();
        let mut states: Vec<State> = (0..6)
            .map(|_| {
                State::new(
                    -1.9 + 3.8 * next(),
                    -1.9 + 3.8 * next(),
                    -3.1 + 6.2 * next(),
                )
            })
            .collect();
        states.push(target);
        states.push(target + State::new(1e-3, -2e-3, 0.01));
        for x in states {
            let a = c1.solve(&x).unwrap();
            let b = c2.solve(&x).unwrap();
            assert_eq!(a.cost.to_bits(), b.cost.to_bits(), "N={n} x={x:?}");
            assert_eq!(a.inputs, b.inputs);
            assert_eq!(a.starts, b.starts);
            assert_eq!(a.total_iterations, b.total_iterations);
            // and the closed loops that follow are the same
            let (mut xa, mut xb) = (x, x);
            for _ in 0..5 {
                let ua = c1.step(&xa).unwrap();
                let ub = c2.step(&xb).unwrap();
                assert_eq!(ua, ub);
                xa = c1.ocp().model().f(&xa, &ua);
                xb = c2.ocp().model().f(&xb, &ub);
            }
        }
    }
}

/// The certified real-time mode (one QP per warm step, terminal-corrected, certified): every
/// input admissible, the loops converge, (25) holds at every step, and the closed-loop cost is
/// within 0.5 % of the converged controller's.
#[test]
fn real_time_mode_is_certified_and_close_to_the_converged_controller() {
    for n in [1usize, 5] {
        let rt = ControllerSettings {
            real_time: true,
            ..Default::default()
        };
        let mut c = Controller::new(OcpSpec::paper(n), rt).unwrap();
        let mut full = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        for x0 in paper_starts() {
            let cl = check_loop(&mut c, &x0, 60, 1e-3);
            for (k, m) in cl.decrease_margins.iter().enumerate() {
                assert!(
                    *m >= -1e-9 * cl.values[k].max(1.0),
                    "N={n} x0={x0:?}: (25) fails at k={k}: margin {m}"
                );
            }
            let reference = check_loop(&mut full, &x0, 60, 1e-3);
            let (a, b): (f64, f64) = (
                cl.stage_costs.iter().sum(),
                reference.stage_costs.iter().sum(),
            );
            assert!(
                (a - b).abs() <= 5e-3 * b,
                "N={n} x0={x0:?}: real-time cost {a}, converged {b}"
            );
            // at most one QP per warm step
            assert!(cl.paths[1..].iter().all(|p| *p != StepPath::Cold));
        }
        // the SQP of a warm step solved at most one QP (plus an elastic one if it failed)
        let r = c.step_report(&paper_starts()[0]).unwrap();
        assert!(r.sqp.iterations <= 1 || r.path == StepPath::Cold);
    }
}

/// A robot started with its position within `accept_tolerance` of x* (the tolerance chain's
/// link 7): with its heading 1e-6 off, the cold solve's plan is the turn on the spot to x3* in
/// equal parts over all N + 4 steps (no drive: the cheapest admissible plan), and the robot rests
/// with its position offset as it was; with its heading 0.3 off, the optimal plan's turn also
/// drives (about 5e-7 m/s) and removes the position offset.
#[test]
fn a_start_within_the_acceptance_tolerance_turns_on_the_spot_and_rests() {
    for n in [1, 3, 5] {
        for dh in [1e-6, 0.3] {
            let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
            let t = *c.ocp().target();
            let x0 = State::new(t[0] + 3e-8, t[1] - 5e-8, t[2] + dh);
            let dt = c.ocp().model().dt();
            let first = c.step_report(&x0).unwrap();
            let mut x = c.ocp().model().f(&x0, &first.input);
            let mut drive: f64 = first.input[0].abs();
            for _ in 0..40 {
                let u = c.step(&x).unwrap();
                drive = drive.max(u[0].abs());
                x = c.ocp().model().f(&x, &u);
            }
            let d = x - t;
            if dh < 0.1 {
                let omega = -dh / ((n + 4) as f64 * dt);
                assert!(
                    first.input[0] == 0.0 && (first.input[1] - omega).abs() <= 1e-15,
                    "N = {n}: first input {:?}, the turn on the spot is {omega}",
                    first.input
                );
                assert_eq!(drive, 0.0, "N = {n}: a drive of {drive:e}");
                assert_eq!((x[0], x[1]), (x0[0], x0[1]), "N = {n}: the position moved");
                assert!(d[2].abs() <= 1e-15, "N = {n}: heading off by {:e}", d[2]);
            } else {
                assert!(drive > 1e-8, "N = {n}: no drive");
                assert!(
                    d[0].abs().max(d[1].abs()) <= 1e-9 && d[2].abs() <= 1e-4,
                    "N = {n}: ends off x* by {d:?}"
                );
            }
        }
    }
}

/// The edges study's target 1e-5 inside the north-east corner of the box, heading along the
/// diagonal, from the corner itself: the cold multistart's winner stops short of convergence
/// (`NumericalFailure`) with its rollout 2.9e-8 (N = 1) and 9.2e-8 (N = 5) beside x*, within
/// `accept_tolerance`, so the robot comes to rest beside x*. There the warm SQP meets an
/// indefinite reduced Hessian at every iteration; with the inertia correction
/// (`tmpc::INERTIA_CORRECTION_AFTER`) some of them converge and drive the robot onto x*: it ends
/// 1.1e-9 and 8.5e-10 from x*, after 57 and 4 fallback steps of 80 (at N = 1 mostly after
/// converged SQPs whose result was no cheaper than the candidate). The build before crawled
/// along the blockwise PSD projection: at N = 1 to the cap of 10 iterations at every step at
/// rest (200-480 interior-point iterations each), applying the candidate at 79 steps, the robot
/// parked 2.9e-8 beside x* for good; at N = 5 15 fallback steps (the distance bound alone does
/// not tell the builds apart there). At N = 3 the edges study counts more fallback steps now:
/// 27 against 1.
#[test]
fn a_robot_parked_beside_the_target_by_a_short_cold_plan_gets_onto_it() {
    for (n, most_fallbacks) in [(1, 60), (5, 6)] {
        let spec = OcpSpec {
            target: State::new(1.99999, 1.99999, 0.25 * PI),
            ..OcpSpec::paper(n)
        };
        let settings = ControllerSettings {
            state_tolerance: 1e-6,
            ..ControllerSettings::default()
        };
        let mut c = Controller::new(spec, settings).unwrap();
        let t = *c.ocp().target();
        let mut x = State::new(2.0, 2.0, -0.8343883936407139);
        let first = c.step_report(&x).unwrap();
        let (_, plan) = c.plan().unwrap();
        let miss = (plan[plan.len() - 1] - t).amax();
        // the premise: a cold plan that ends beside x* by more than the SQP's tolerances
        assert!(
            miss > 1e-8 && first.sqp.status != tmpc::SqpStatus::Converged,
            "N = {n}: the cold plan ({:?}) ends {miss:e} from x*",
            first.sqp.status
        );
        x = c.ocp().model().f(&x, &first.input);
        let mut fallbacks = 0;
        for _ in 0..79 {
            let r = c.step_report(&x).unwrap();
            fallbacks += usize::from(r.path == StepPath::Fallback);
            x = c.ocp().model().f(&x, &r.input);
        }
        let d = (x - t).amax();
        assert!(
            fallbacks <= most_fallbacks && d <= 1e-8,
            "N = {n}: {fallbacks} fallback steps, the robot ends {d:e} from x*"
        );
    }
}
