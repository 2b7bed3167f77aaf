//! The Rust table of `docs/bad_input.md`: one case per row (same id), and a check that the
//! document lists exactly these ids.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::PI;
use std::time::Duration;
use tmpc::{
    aux_point, constants, guess_24, maneuvers, simulate, xi, Controller, ControllerSettings,
    Discretization, Error, HeadingSet, Input, Ocp, OcpSpec, Robot, SqpSettings, SqpSolver,
    StageCost, StageKind, State, TurnRateSet, Workspace, MAX_HORIZON,
};
#[cfg(feature = "navigation")]
use tmpc::{simulate_navigator, Map, Navigator, NavigatorSettings, NavigatorSpec};

fn invalid<T: std::fmt::Debug>(r: Result<T, Error>, want: &str) {
    match r {
        Err(Error::InvalidArgument { name, .. }) if name == want => {}
        other => panic!("expected InvalidArgument {{ name: {want:?} }}, got {other:?}"),
    }
}

fn outside<T: std::fmt::Debug>(r: Result<T, Error>, want: &str) {
    match r {
        Err(Error::OutsideSet { name, .. }) if name == want => {}
        other => panic!("expected OutsideSet {{ name: {want:?} }}, got {other:?}"),
    }
}

fn v(p: &[(f64, f64)]) -> Vec<Vector2<f64>> {
    p.iter().map(|&(x, y)| Vector2::new(x, y)).collect()
}

fn box2() -> Workspace {
    Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap()
}

fn q() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2))
}

fn r() -> Matrix2<f64> {
    Matrix2::from_diagonal(&Vector2::new(1.5, 0.5))
}

fn rs_robot() {
    invalid(Robot::new(0.1, -0.1, 5.0), "track_width");
    invalid(Robot::new(f64::NAN, 0.1, 5.0), "wheel_diameter");
    invalid(Robot::new(0.1, 0.1, f64::INFINITY), "omega_max");
    invalid(Robot::new(0.0, 0.1, 5.0), "wheel_diameter");
}

fn rs_robot_rates() {
    // d omega_max overflowing or underflowing: named by the robot's parameters, not by R
    invalid(Robot::new(1e300, 0.1, 1e300), "wheel_diameter, omega_max");
    invalid(Robot::new(1e-300, 0.1, 1e-300), "wheel_diameter, omega_max");
    invalid(Robot::new(0.1, 1e-300, 5.0), "track_width");
    invalid(Robot::new(0.1, 1e300, 5.0), "track_width");
}

fn rs_robot_radius() {
    let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        invalid(robot.with_radius(bad), "radius");
    }
}

fn rs_shrink() {
    for bad in [-0.1, f64::NAN, f64::INFINITY, 2.0, 2.5] {
        invalid(box2().shrink(bad), "distance");
    }
}

fn rs_ocp_footprint() {
    let mut spec = OcpSpec::paper(1);
    spec.robot = spec.robot.with_radius(2.0).unwrap();
    invalid(Ocp::new(spec.clone()), "radius");
    invalid(
        constants(&spec.robot, &box2(), &spec.target, &q(), &r()),
        "radius",
    );
    invalid(tmpc::auto_beta(&spec), "radius");
    spec.robot = spec.robot.with_radius(0.6).unwrap();
    outside(Ocp::new(spec.clone()), "target");
    spec.robot = spec.robot.with_radius(0.3).unwrap();
    let mut c = Controller::new(spec, ControllerSettings::default()).unwrap();
    outside(c.step(&State::new(1.9, 0.0, 0.0)), "x");
}

fn rs_sides() {
    let n = tmpc::MAX_SIDES + 1;
    let ring: Vec<Vector2<f64>> = (0..n)
        .map(|i| {
            let a = 2.0 * PI * i as f64 / n as f64;
            Vector2::new(a.cos(), a.sin())
        })
        .collect();
    invalid(Workspace::polygon(&ring), "vertices");
    let b = vec![1.0; n];
    invalid(Workspace::from_halfspaces(&ring, &b), "a");
    // the largest accepted size is quick
    let ok = &ring[..tmpc::MAX_SIDES];
    let t = std::time::Instant::now();
    Workspace::polygon(ok).unwrap();
    Workspace::from_halfspaces(ok, &b[..tmpc::MAX_SIDES]).unwrap();
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
}

fn rs_evaluate_into() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    let mut few = vec![State::zeros(); 3];
    invalid(
        ocp.evaluate_into(&State::zeros(), &[Input::zeros(); 5], &mut few),
        "states",
    );
    let mut states = vec![State::zeros(); 6];
    invalid(
        ocp.evaluate_into(&State::zeros(), &[Input::zeros(); 7], &mut states),
        "inputs",
    );
    invalid(
        ocp.evaluate_into(
            &State::new(f64::NAN, 0.0, 0.0),
            &[Input::zeros(); 5],
            &mut states,
        ),
        "x0",
    );
    assert!(ocp
        .evaluate_into(&State::zeros(), &[Input::zeros(); 5], &mut states)
        .is_ok());
}

fn rs_sqp_solve() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = State::new(0.0, 0.0, 0.0);
    invalid(s.solve(&x0, &[Input::zeros(); 2], None), "inputs");
    invalid(s.solve(&x0, &[Input::zeros(); 6], None), "inputs");
    invalid(
        s.solve(&x0, &[Input::zeros(); 5], Some(&[State::zeros(); 2])),
        "states",
    );
    invalid(
        s.solve(&State::new(f64::NAN, 0.0, 0.0), &[Input::zeros(); 5], None),
        "x0",
    );
    invalid(
        s.solve_limited(
            &x0,
            &[Input::new(0.0, f64::INFINITY); 5],
            None,
            3,
            tmpc::WarmMultipliers::Zero,
        ),
        "inputs",
    );
}

fn rs_guess_24() {
    let d = TurnRateSet::new(0.75, 0.5).unwrap();
    let x0 = State::new(-1.0, 0.0, 0.0);
    let m = &maneuvers(&x0, &State::new(1.5, 1.5, 0.0), 0.5, &d, &box2()).unwrap()[0];
    invalid(guess_24(&x0, usize::MAX, m), "horizon");
    invalid(guess_24(&x0, 1 << 40, m), "horizon");
    invalid(guess_24(&State::new(0.0, 0.0, 0.0), 3, m), "x0");
    assert_eq!(guess_24(&x0, 3, m).unwrap().len(), 7);
}

fn rs_simulate_steps() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    for steps in [tmpc::MAX_SIMULATION_STEPS + 1, 1 << 62, usize::MAX] {
        let e = simulate(&mut c, &State::zeros(), steps).unwrap_err();
        assert_eq!(e.step, 0);
        invalid(Err::<(), _>(e.error), "steps");
    }
}

fn rs_rectangle() {
    invalid(Workspace::rectangle(1.0, 1.0, 0.0, 1.0), "xmax");
    invalid(Workspace::rectangle(0.0, 1.0, 1.0, 0.5), "ymax");
    invalid(Workspace::rectangle(f64::NAN, 1.0, 0.0, 1.0), "xmin");
    invalid(Workspace::rectangle(-1e300, 1e300, 0.0, 1.0), "xmin");
}

fn rs_polygon() {
    invalid(Workspace::polygon(&[]), "vertices");
    invalid(
        Workspace::polygon(&v(&[(0., 0.), (1., 0.), (2., 0.)])),
        "vertices",
    );
    invalid(
        Workspace::polygon(&v(&[(0., 0.), (2., 0.), (1., 0.5), (1., 2.)])),
        "vertices",
    );
    invalid(
        Workspace::polygon(&v(&[(0., 0.), (1., 1.), (1., 0.), (0., 1.)])),
        "vertices",
    );
    invalid(
        Workspace::polygon(&v(&[(0., 0.), (1., f64::NAN), (0., 1.)])),
        "vertices",
    );
    invalid(
        Workspace::polygon(&v(&[(0., 0.), (1e7, 0.), (0., 1.)])),
        "vertices",
    );
}

fn rs_halfspaces() {
    let a = v(&[(1., 0.), (0., 1.), (-1., -1.)]);
    invalid(Workspace::from_halfspaces(&a, &[1.0, 1.0]), "b");
    invalid(
        Workspace::from_halfspaces(&v(&[(1., 0.), (0., 1.), (-1., 0.)]), &[1.0; 3]),
        "a",
    );
    invalid(Workspace::from_halfspaces(&a, &[-1.0; 3]), "b");
    invalid(
        Workspace::from_halfspaces(&v(&[(0., 0.), (0., 1.), (-1., -1.)]), &[1.0; 3]),
        "a",
    );
    // found by hypothesis: a vertex beyond MAX_COORDINATE was reported as `vertices`, an
    // argument the caller never passed
    let six = v(&[(0., 1.), (0., 1.), (0., 1.), (0., -1.), (1., 0.), (-1., 0.)]);
    invalid(
        Workspace::from_halfspaces(&six, &[0.0, 0.0, 0.0, 1.3407807929942597e154, 0.0, 1e308]),
        "b",
    );
}

fn rs_discretization() {
    for dt in [0.0, -1.0, f64::NAN] {
        invalid(Discretization::new(dt), "dt");
    }
}

fn rs_turn_rate_set() {
    invalid(TurnRateSet::new(0.4, 0.5), "eta");
    invalid(TurnRateSet::new(1.0, 0.5), "eta");
    invalid(TurnRateSet::new(0.75, 0.0), "dt");
}

fn rs_heading_set() {
    assert!(matches!(
        HeadingSet::new(f64::NAN),
        Err(Error::InvalidArgument { .. })
    ));
}

fn rs_aux_point() {
    let x = State::zeros();
    invalid(aux_point(0.5, &x, &Input::new(0.0, 2.0 * PI)), "u");
    invalid(aux_point(-1.0, &x, &Input::new(0.1, 0.2)), "dt");
    invalid(
        aux_point(0.5, &State::new(f64::NAN, 0.0, 0.0), &Input::zeros()),
        "x",
    );
}

fn rs_stage_cost() {
    let t = State::new(1.5, 1.5, 0.0);
    let singular = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    invalid(StageCost::new(singular, r(), 0.5, 10.0, t), "Q");
    invalid(
        StageCost::new(q(), Matrix2::new(1.0, 0.1, 0.0, 1.0), 0.5, 10.0, t),
        "R",
    );
    invalid(StageCost::new(q(), r(), 0.0, 10.0, t), "dt");
    invalid(StageCost::new(q(), r(), 0.5, 0.0, t), "beta");
    invalid(
        StageCost::new(q(), r(), 0.5, 10.0, State::new(f64::NAN, 0.0, 0.0)),
        "target",
    );
}

fn rs_constants() {
    let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
    outside(
        constants(&robot, &box2(), &State::new(5.0, 0.0, 0.0), &q(), &r()),
        "target",
    );
    invalid(
        constants(
            &robot,
            &box2(),
            &State::new(1.5, 1.5, 0.0),
            &Matrix3::zeros(),
            &r(),
        ),
        "Q",
    );
}

fn rs_maneuvers() {
    let d = TurnRateSet::new(0.75, 0.5).unwrap();
    let t = State::new(1.5, 1.5, 0.0);
    outside(
        maneuvers(&State::new(2.5, 0.0, 0.0), &t, 0.5, &d, &box2()),
        "x_tilde",
    );
    outside(
        maneuvers(&State::new(0.0, 0.0, 4.0), &t, 0.5, &d, &box2()),
        "x_tilde",
    );
    invalid(maneuvers(&State::zeros(), &t, 0.25, &d, &box2()), "dt");
}

fn rs_ocp() {
    let good = OcpSpec::paper(1);
    for n in [0, MAX_HORIZON + 1, usize::MAX] {
        invalid(
            Ocp::new(OcpSpec {
                horizon: n,
                ..good.clone()
            }),
            "horizon",
        );
    }
    invalid(
        Ocp::new(OcpSpec {
            dt: -0.5,
            ..good.clone()
        }),
        "dt",
    );
    invalid(
        Ocp::new(OcpSpec {
            eta: 1.0,
            ..good.clone()
        }),
        "eta",
    );
    invalid(
        Ocp::new(OcpSpec {
            beta: 0.0,
            ..good.clone()
        }),
        "beta",
    );
    invalid(
        Ocp::new(OcpSpec {
            q: -q(),
            ..good.clone()
        }),
        "Q",
    );
    invalid(
        Ocp::new(OcpSpec {
            r: Matrix2::zeros(),
            ..good.clone()
        }),
        "R",
    );
    outside(
        Ocp::new(OcpSpec {
            target: State::new(3.0, 0.0, 0.0),
            ..good.clone()
        }),
        "target",
    );
    invalid(
        Ocp::new(OcpSpec {
            target: State::new(1.5, 1.5, 1e7),
            ..good.clone()
        }),
        "target",
    );
    invalid(
        Ocp::new(OcpSpec {
            q: q() * 1e200,
            ..good.clone()
        }),
        "Q, R, beta, dt",
    );
    invalid(
        Ocp::new(OcpSpec {
            dt: 1e-300,
            ..good.clone()
        }),
        "Q, R, beta, dt",
    );
    invalid(
        Ocp::new(OcpSpec {
            beta: 1e300,
            ..good
        }),
        "Q, R, beta, dt",
    );
}

fn rs_ocp_evaluate() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    invalid(
        ocp.evaluate(&State::zeros(), &[Input::zeros(); 4]),
        "inputs",
    );
    invalid(
        ocp.evaluate(&State::new(0.0, f64::NAN, 0.0), &[Input::zeros(); 5]),
        "x0",
    );
    invalid(
        ocp.evaluate(&State::zeros(), &[Input::new(f64::NAN, 0.0); 5]),
        "inputs",
    );
}

fn rs_sqp_settings() {
    let ok = SqpSettings::default();
    invalid(
        SqpSettings {
            max_iterations: 0,
            ..ok
        }
        .validate(),
        "max_iterations",
    );
    invalid(
        SqpSettings {
            kkt_tolerance: f64::NAN,
            ..ok
        }
        .validate(),
        "kkt_tolerance",
    );
    invalid(SqpSettings { armijo: 0.7, ..ok }.validate(), "armijo");
    invalid(
        SqpSettings {
            time_budget: Some(Duration::ZERO),
            ..ok
        }
        .validate(),
        "time_budget",
    );
}

fn rs_controller_settings() {
    let ok = ControllerSettings::default();
    let spec = OcpSpec::paper(1);
    invalid(
        Controller::new(
            spec.clone(),
            ControllerSettings {
                nominal_tolerance: 0.0,
                ..ok
            },
        )
        .map(|_| ()),
        "nominal_tolerance",
    );
    invalid(
        Controller::new(
            spec.clone(),
            ControllerSettings {
                warm_max_iterations: 0,
                ..ok
            },
        )
        .map(|_| ()),
        "warm_max_iterations",
    );
    invalid(
        Controller::new(
            spec.clone(),
            ControllerSettings {
                multistart_speeds: [0.0, 1.0],
                ..ok
            },
        )
        .map(|_| ()),
        "multistart_speeds",
    );
    // settings that would open the tolerance chain, and absurd multistart sizes
    let cases: [(ControllerSettings, &str); 7] = [
        (
            ControllerSettings {
                nominal_tolerance: 1.0,
                ..ok
            },
            "nominal_tolerance",
        ),
        (
            ControllerSettings {
                accept_tolerance: 1.0,
                ..ok
            },
            "accept_tolerance",
        ),
        (
            ControllerSettings {
                accept_tolerance: 1e-12,
                nominal_tolerance: 1e-13,
                ..ok
            },
            "accept_tolerance",
        ),
        (
            ControllerSettings {
                state_tolerance: 1e-12,
                ..ok
            },
            "state_tolerance",
        ),
        (
            ControllerSettings {
                state_tolerance: 0.1,
                ..ok
            },
            "state_tolerance",
        ),
        (
            ControllerSettings {
                multistart_perturbations: 1 << 40,
                ..ok
            },
            "multistart_perturbations",
        ),
        (
            ControllerSettings {
                multistart_polish: 1 << 40,
                ..ok
            },
            "multistart_polish",
        ),
    ];
    for (settings, name) in cases {
        invalid(Controller::new(spec.clone(), settings).map(|_| ()), name);
    }
    for threads in [0, tmpc::MAX_MULTISTART_THREADS + 1] {
        invalid(
            Controller::new(
                spec.clone(),
                ControllerSettings {
                    multistart_threads: threads,
                    ..ok
                },
            )
            .map(|_| ()),
            "multistart_threads",
        );
    }
}

fn rs_controller_state() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    invalid(c.step(&State::new(f64::NAN, 0.0, 0.0)), "x");
    outside(c.step(&State::new(2.5, 0.0, 0.0)), "x");
    outside(c.solve(&State::new(0.0, -3.0, 0.0)), "x0");
    outside(
        simulate(&mut c, &State::new(0.0, 2.1, 0.0), 3).map_err(Error::from),
        "x0",
    );
    let strict = ControllerSettings {
        normalize_heading: false,
        ..Default::default()
    };
    let mut s = Controller::new(OcpSpec::paper(1), strict).unwrap();
    outside(s.step(&State::new(0.0, 0.0, 4.0)), "x");
}

fn rs_controller_heading() {
    let mut c = Controller::new(OcpSpec::paper(1), ControllerSettings::default()).unwrap();
    let rep = c.step_report(&State::new(0.0, 0.0, 1e6)).unwrap();
    let j = (1e6 / (2.0 * PI)).round();
    assert!((rep.heading_shift - 2.0 * PI * j).abs() < 1e-6);
    assert!(c.ocp().input_set().contains(&rep.input, 1e-9));
    // beyond MAX_STATE_HEADING f64 cannot reduce the heading by 2 pi j accurately
    for h in [1e16, -1e16, 1e300] {
        invalid(c.step(&State::new(0.0, 0.0, h)), "x");
    }
}

fn rs_no_result() {
    for a in [f64::NAN, f64::INFINITY, 1e308, -1e308] {
        let x = State::new(a, 0.0, a);
        let u = Input::new(a, a);
        let _ = xi(a, &x, &u);
        let _ = Discretization::new(0.5).unwrap().f_jacobians(&x, &u);
        let _ = Discretization::new(0.5).unwrap().f(&x, &u);
        let _ = Robot::new(0.1, 3.0, 5.0).unwrap().wheel_speeds(&u);
        let c = StageCost::new(q(), r(), 0.5, 10.0, State::zeros()).unwrap();
        let _ = c.value(&x, &u, StageKind::Terminal);
    }
    // finite for moderate arguments
    let y = xi(0.5, &State::new(1.0, 2.0, 3.0), &Input::new(0.2, 0.3));
    assert!(y.iter().all(|c| c.is_finite()));
}

type Case = (&'static str, fn());

#[cfg(feature = "navigation")]
fn rs_map() {
    let sq = v(&[(0., 0.), (4., 0.), (4., 4.), (0., 4.)]);
    for room in [
        v(&[(0., 0.), (4., 4.), (4., 0.), (0., 4.)]),
        v(&[(0., 0.), (2., 2.), (4., 0.), (4., 4.), (2., 2.), (0., 4.)]),
        v(&[(0., 0.), (1., 0.)]),
        v(&[(0., 0.), (2., 0.), (4., 0.), (4., 4.)]),
        v(&[(0., 0.), (f64::NAN, 0.), (4., 4.)]),
        v(&[(0., 0.), (1e7, 0.), (4., 4.)]),
        (0..300)
            .map(|i| Vector2::new((i as f64).cos(), (i as f64).sin()))
            .collect(),
    ] {
        invalid(Map::new(&room, &[]), "room");
    }
    let square = v(&[(1., 1.), (2., 1.), (2., 2.), (1., 2.)]);
    for obstacles in [
        vec![v(&[(5., 1.), (6., 1.), (6., 2.)])],
        vec![v(&[(-1., -1.), (5., -1.), (5., 5.), (-1., 5.)])],
        vec![v(&[(3., 1.), (5., 1.), (5., 2.)])],
        vec![v(&[(3., 1.), (4., 1.), (3.5, 2.)])],
        vec![square.clone(), v(&[(1.5, 1.5), (2.5, 1.5), (2.5, 2.5)])],
        vec![square.clone(), v(&[(2., 1.), (3., 1.), (3., 2.)])],
        vec![v(&[(1., 1.), (3., 1.), (2., 1.5), (2., 3.)])],
        vec![v(&[(1., 1.), (2., 1.), (3., 1.)])],
        vec![v(&[(1., 1.), (1.01, 1.), (1., 1.01)]); 65],
    ] {
        invalid(Map::new(&sq, &obstacles), "obstacles");
    }
}

#[cfg(feature = "navigation")]
fn rs_navigator() {
    let sq = v(&[(0., 0.), (4., 0.), (4., 4.), (0., 4.)]);
    let map = Map::new(&sq, &[v(&[(1., 1.), (2., 1.), (2., 2.), (1., 2.)])]).unwrap();
    let spec = |target: State, radius: f64| NavigatorSpec {
        robot: Robot::new(0.1, 0.1, 5.0).unwrap(),
        radius,
        target,
        dt: 0.5,
        horizon: 1,
        eta: 0.75,
        q: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2)),
        r: Matrix2::from_diagonal(&Vector2::new(1.5, 0.5)),
        beta: 10.0,
    };
    let d = NavigatorSettings::default;
    let t = State::new(3.0, 3.0, 0.0);
    for bad in [State::new(1.5, 1.5, 0.0), State::new(3.95, 3.0, 0.0)] {
        outside(Navigator::new(spec(bad, 0.1), map.clone(), d()), "target");
    }
    invalid(Navigator::new(spec(t, -0.1), map.clone(), d()), "radius");
    invalid(Navigator::new(spec(t, 3.0), map.clone(), d()), "radius");
    let mut two = spec(t, 0.1);
    two.robot = two.robot.with_radius(0.2).unwrap();
    invalid(Navigator::new(two, map.clone(), d()), "radius");
    let mut s = d();
    s.controller.normalize_heading = false;
    invalid(Navigator::new(spec(t, 0.1), map.clone(), s), "settings");
    let mut nav = Navigator::new(spec(t, 0.1), map.clone(), d()).unwrap();
    outside(nav.step(&State::new(1.5, 1.5, 0.0)), "x");
    outside(
        simulate_navigator(&mut nav, &State::new(0.05, 0.05, 0.0), 3),
        "x0",
    );
    let dumbbell = Map::new(
        &v(&[
            (0., 0.),
            (2., 0.),
            (2., 0.9),
            (3., 0.9),
            (3., 0.),
            (5., 0.),
            (5., 2.),
            (3., 2.),
            (3., 1.05),
            (2., 1.05),
            (2., 2.),
            (0., 2.),
        ]),
        &[],
    )
    .unwrap();
    let mut nav = Navigator::new(spec(State::new(4.0, 1.0, 0.0), 0.1), dumbbell, d()).unwrap();
    outside(nav.step(&State::new(1.0, 1.0, 0.0)), "x");
}

const CASES: &[Case] = &[
    ("rs-robot", rs_robot),
    ("rs-robot-rates", rs_robot_rates),
    ("rs-sides", rs_sides),
    ("rs-evaluate-into", rs_evaluate_into),
    ("rs-sqp-solve", rs_sqp_solve),
    ("rs-guess-24", rs_guess_24),
    ("rs-simulate-steps", rs_simulate_steps),
    ("rs-rectangle", rs_rectangle),
    ("rs-polygon", rs_polygon),
    ("rs-halfspaces", rs_halfspaces),
    ("rs-discretization", rs_discretization),
    ("rs-turn-rate-set", rs_turn_rate_set),
    ("rs-heading-set", rs_heading_set),
    ("rs-aux-point", rs_aux_point),
    ("rs-stage-cost", rs_stage_cost),
    ("rs-constants", rs_constants),
    ("rs-maneuvers", rs_maneuvers),
    ("rs-ocp", rs_ocp),
    ("rs-ocp-evaluate", rs_ocp_evaluate),
    ("rs-sqp-settings", rs_sqp_settings),
    ("rs-controller-settings", rs_controller_settings),
    ("rs-controller-state", rs_controller_state),
    ("rs-robot-radius", rs_robot_radius),
    ("rs-shrink", rs_shrink),
    ("rs-ocp-footprint", rs_ocp_footprint),
    ("rs-controller-heading", rs_controller_heading),
    ("rs-no-result", rs_no_result),
    #[cfg(feature = "navigation")]
    ("rs-map", rs_map),
    #[cfg(feature = "navigation")]
    ("rs-navigator", rs_navigator),
];

#[test]
fn every_row_of_the_rust_table() {
    for (id, case) in CASES {
        let r = std::panic::catch_unwind(case);
        assert!(r.is_ok(), "row {id} failed");
    }
}

#[test]
fn the_document_lists_exactly_these_rows() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/bad_input.md"))
        .expect("docs/bad_input.md");
    let section = doc.split("## Rust API").nth(1).expect("a Rust API section");
    let ids: Vec<&str> = section
        .lines()
        .filter_map(|l| l.strip_prefix("| rs-"))
        .filter_map(|l| l.split(' ').next())
        .collect();
    let mut doc_ids: Vec<String> = ids.iter().map(|s| format!("rs-{s}")).collect();
    let mut ours: Vec<String> = CASES.iter().map(|(id, _)| id.to_string()).collect();
    // the rows of the cargo feature `navigation` (on by default)
    if cfg!(not(feature = "navigation")) {
        doc_ids.retain(|id| id != "rs-map" && id != "rs-navigator");
    }
    doc_ids.sort();
    ours.sort();
    assert_eq!(doc_ids, ours);
}
