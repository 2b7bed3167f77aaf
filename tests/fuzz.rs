//! Fuzzing the public API with arbitrary `f64` (NaN, ±inf, ±0, subnormals, huge and tiny
//! magnitudes, arbitrary bit patterns, and ordinary values): no call panics or hangs; every
//! constructor either returns `Err` or an object whose data is finite; every input the
//! controller returns is finite and lies in U ∩ D.
//!
//! The number of cases of each property is `TMPC_FUZZ_CASES` (default 64, so CI is short);
//! the properties that solve OCPs run a quarter of that. A longer local run:
//! `TMPC_FUZZ_CASES=20000 cargo test --release --test fuzz`.

use nalgebra::{Matrix2, Matrix3, Vector2};
use proptest::prelude::*;
use std::f64::consts::PI;
use std::time::{Duration, Instant};
use tmpc::{
    aux_point, constants, guess_24, maneuvers, simulate, xi, Controller, ControllerSettings,
    Discretization, Error, HeadingSet, Input, InputSet, Ocp, OcpSpec, Robot, SqpSettings,
    StageCost, StageKind, State, TurnRateSet, Workspace, MAX_HORIZON,
};

mod common;
use common::fuzz_cases as cases;

fn config(divisor: u32) -> ProptestConfig {
    ProptestConfig {
        cases: (cases() / divisor).max(1),
        failure_persistence: None,
        max_shrink_iters: 200,
        ..ProptestConfig::default()
    }
}

/// Wall-time bound of one call (generous: CI machines are slow and shared).
const CALL_BOUND: Duration = Duration::from_secs(60);

/// Arbitrary f64: special values, powers of ten of either sign, ordinary values, any bits.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0..10.0f64,
        1 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-0.0),
            Just(f64::MAX),
            Just(f64::MIN),
            Just(f64::MIN_POSITIVE),
            Just(5e-324),
            Just(-5e-324),
            Just(f64::EPSILON),
            Just(PI),
            Just(1e6),
            Just(1e16),
        ],
        1 => (-320i32..308, any::<bool>())
            .prop_map(|(e, neg)| if neg { -(10f64.powi(e)) } else { 10f64.powi(e) }),
        1 => any::<f64>(),
    ]
}

/// A value that is the paper's `base` most of the time and wild otherwise.
fn near(base: f64) -> impl Strategy<Value = f64> {
    let w = base.abs().max(1.0);
    prop_oneof![3 => Just(base), 1 => base - 0.5 * w..base + 0.5 * w, 1 => wild()]
}

fn moderate(v: &[f64], bound: f64) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= bound)
}

fn timed<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    let el = t.elapsed();
    assert!(el <= CALL_BOUND, "{what} took {el:?}");
    out
}

/// Bad input is an `Err` of a documented kind, never a panic (checked by the harness).
fn is_documented(e: &Error) -> bool {
    match e {
        Error::InvalidArgument { name, reason } | Error::OutsideSet { name, reason, .. } => {
            !name.is_empty() && !reason.is_empty()
        }
        Error::NoAdmissibleInput(m) => !m.is_empty(),
        // only a caller's interruption hook produces it
        Error::Interrupted => false,
    }
}

fn check_workspace(c: &Workspace) {
    assert!(c.len() >= 3 && c.len() == c.vertices().len());
    for (a, b) in c.normals().iter().zip(c.offsets()) {
        assert!(a.iter().all(|v| v.is_finite()) && b.is_finite());
        assert!((a.norm() - 1.0).abs() < 1e-12);
    }
    let scale = c.vertices().iter().fold(1.0_f64, |m, v| m.max(v.amax()));
    for v in c.vertices() {
        assert!(v.iter().all(|x| x.is_finite()));
        assert!(c.contains(v, 1e-9 * scale), "vertex {v:?} outside");
    }
    // counter-clockwise and convex: every vertex strictly left of every edge but its own
    let n = c.len();
    let vs = c.vertices();
    for i in 0..n {
        let (a, b) = (vs[i], vs[(i + 1) % n]);
        let e = b - a;
        for (j, p) in vs.iter().enumerate() {
            if j != i && j != (i + 1) % n {
                let d = p - a;
                assert!(
                    e[0] * d[1] - e[1] * d[0] > 0.0,
                    "not convex/CCW at edge {i}"
                );
            }
        }
    }
}

fn check_input(ctrl: &Controller, u: &Input) {
    let ocp = ctrl.ocp();
    assert!(u.iter().all(|v| v.is_finite()), "non-finite input {u:?}");
    let lim = ocp.input_set().limit();
    let tol = 1e-9 * lim.max(1.0);
    assert!(ocp.input_set().contains(u, tol), "u = {u:?} outside U");
    let dmax = ocp.turn_rate_set().max_turn_rate();
    assert!(
        ocp.turn_rate_set().contains(u, 1e-9 * dmax.max(1.0)),
        "u = {u:?} outside D"
    );
}

fn paper_controller(n: usize) -> Controller {
    Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap()
}

fn horizon() -> impl Strategy<Value = usize> {
    prop_oneof![
        4 => 1usize..=3,
        1 => Just(0usize),
        1 => Just(MAX_HORIZON + 1),
        1 => Just(usize::MAX),
    ]
}

fn spec_strategy() -> impl Strategy<Value = SpecParts> {
    (
        (near(0.1), near(0.1), near(5.0)),
        (near(-2.0), near(2.0), near(-2.0), near(2.0)),
        (near(1.5), near(1.5), near(0.0)),
        (near(0.5), horizon(), near(0.75), near(10.0)),
        (near(1.0), near(1.0), near(0.2), near(0.0)),
        (near(1.5), near(0.5), near(0.0)),
    )
}

type SpecParts = (
    (f64, f64, f64),
    (f64, f64, f64, f64),
    (f64, f64, f64),
    (f64, usize, f64, f64),
    (f64, f64, f64, f64),
    (f64, f64, f64),
);

/// Build a spec from the parts (Err if the robot or the workspace is rejected).
fn build_spec(p: SpecParts) -> Result<OcpSpec, Error> {
    let (
        (d, b, w),
        (x0, x1, y0, y1),
        (t1, t2, t3),
        (dt, n, eta, beta),
        (q1, q2, q3, qo),
        (r1, r2, ro),
    ) = p;
    let robot = Robot::new(d, b, w)?;
    let workspace = Workspace::rectangle(x0, x1, y0, y1)?;
    Ok(OcpSpec {
        robot,
        workspace,
        target: State::new(t1, t2, t3),
        dt,
        horizon: n,
        eta,
        q: Matrix3::new(q1, qo, 0.0, qo, q2, 0.0, 0.0, 0.0, q3),
        r: Matrix2::new(r1, ro, ro, r2),
        beta,
    })
}

// --- constructors and pure functions ---------------------------------------------------------

proptest! {
    #![proptest_config(config(1))]

    #[test]
    fn robot_new(d in wild(), b in wild(), w in wild(), u1 in wild(), u2 in wild()) {
        match Robot::new(d, b, w) {
            Ok(r) => {
                prop_assert!(d.is_finite() && d > 0.0 && b.is_finite() && b > 0.0);
                prop_assert!(w.is_finite() && w > 0.0);
                // (2) and its inverse: IEEE arithmetic, no panic; finite for moderate data
                let ws = r.wheel_speeds(&Input::new(u1, u2));
                let back = r.input_from_wheel_speeds(&ws);
                if moderate(&[d, b, w, u1, u2, 1.0 / d, 1.0 / b], 1e6) {
                    prop_assert!(ws.iter().chain(back.iter()).all(|v| v.is_finite()));
                }
                let _ = InputSet::new(&r).boundary_scaling(&Input::new(u1, u2));
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn workspace_polygon(v in proptest::collection::vec((wild(), wild()), 0..8)) {
        let pts: Vec<Vector2<f64>> = v.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        match Workspace::polygon(&pts) {
            Ok(c) => check_workspace(&c),
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn workspace_polygon_near_a_hexagon(
        jitter in proptest::collection::vec((wild(), wild()), 6),
        scale in wild(),
    ) {
        // nearly valid polygons: a regular hexagon, scaled, with some vertices moved
        let pts: Vec<Vector2<f64>> = (0..6)
            .map(|i| {
                let a = i as f64 * PI / 3.0;
                let (jx, jy) = jitter[i];
                let j = if i % 2 == 0 { Vector2::new(jx, jy) * 1e-3 } else { Vector2::zeros() };
                Vector2::new(a.cos(), a.sin()) * scale + j
            })
            .collect();
        match Workspace::polygon(&pts) {
            Ok(c) => check_workspace(&c),
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn workspace_rectangle(a in wild(), b in wild(), c in wild(), d in wild()) {
        match Workspace::rectangle(a, b, c, d) {
            Ok(w) => check_workspace(&w),
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn workspace_from_halfspaces(
        a in proptest::collection::vec((wild(), wild()), 0..7),
        b in proptest::collection::vec(prop_oneof![wild(), -2.0..2.0f64], 0..7),
    ) {
        let a: Vec<Vector2<f64>> = a.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        match timed("from_halfspaces", || Workspace::from_halfspaces(&a, &b)) {
            Ok(c) => check_workspace(&c),
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn model_functions(
        t in wild(), x in (wild(), wild(), wild()), u in (wild(), wild()), dt in wild(),
    ) {
        let xs = State::new(x.0, x.1, x.2);
        let us = Input::new(u.0, u.1);
        // no Result: IEEE arithmetic; finite for moderate arguments
        let v = xi(t, &xs, &us);
        // (the derivative kernels are crate-internal: their property is a unit test of `model`)
        let all = [t, x.0, x.1, x.2, u.0, u.1];
        if moderate(&all, 1e3) {
            prop_assert!(v.iter().all(|c| c.is_finite()), "xi = {v:?}");
        }
        match Discretization::new(dt) {
            Ok(m) => {
                prop_assert!(dt.is_finite() && dt > 0.0);
                let f = m.f(&xs, &us);
                let (_, a, b) = m.f_jacobians(&xs, &us);
                let roll = m.rollout(&xs, &[us, us]);
                prop_assert_eq!(roll.len(), 3);
                if moderate(&all, 1e3) && dt <= 1e3 {
                    prop_assert!(f.iter().chain(a.iter()).chain(b.iter()).all(|c| c.is_finite()));
                }
            }
            Err(e) => {
                let is_dt = matches!(e, Error::InvalidArgument { name: "dt", .. });
                prop_assert!(is_dt, "{}", e);
            }
        }
        match aux_point(dt, &xs, &us) {
            Ok(g) => {
                prop_assert!((0.5 * dt * us[1]).abs() < 0.5 * PI);
                if moderate(&all, 1e3) && dt <= 1e3 && (0.5 * dt * us[1]).abs() < 1.5 {
                    prop_assert!(g.iter().all(|c| c.is_finite()), "g = {g:?}");
                }
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn stage_cost_new(
        q in proptest::collection::vec(prop_oneof![wild(), 0.0..2.0f64], 9),
        r in proptest::collection::vec(prop_oneof![wild(), 0.0..2.0f64], 4),
        dt in near(0.5), beta in near(10.0),
        target in (wild(), wild(), wild()),
        x in (wild(), wild(), wild()), u in (wild(), wild()),
    ) {
        let qm = Matrix3::from_row_slice(&q);
        let rm = Matrix2::from_row_slice(&r);
        let tg = State::new(target.0, target.1, target.2);
        match StageCost::new(qm, rm, dt, beta, tg) {
            Ok(c) => {
                let (xs, us) = (State::new(x.0, x.1, x.2), Input::new(u.0, u.1));
                let l = c.value(&xs, &us, StageKind::Regular);
                let lp = c.value(&xs, &us, StageKind::Terminal);
                let ev = c.eval(&xs, &us, StageKind::Terminal, true);
                let all = [x.0, x.1, x.2, u.0, u.1, target.0, target.1, target.2, dt, beta];
                if moderate(&all, 1e3) && moderate(&q, 1e3) && moderate(&r, 1e3) {
                    prop_assert!(l.is_finite() && lp.is_finite() && l >= 0.0 && lp >= l);
                    prop_assert!(ev.value.is_finite() && ev.grad.iter().all(|v| v.is_finite()));
                }
                if !l.is_nan() {
                    prop_assert!(l >= 0.0);
                }
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn sets_and_constants(
        eta in near(0.75), dt in near(0.5), h in wild(),
        p in (wild(), wild(), wild()),
        q in (near(1.0), near(0.2)), r in (near(1.5), near(0.5)),
    ) {
        let _ = TurnRateSet::new(eta, dt).map(|d| d.max_turn_rate());
        let _ = HeadingSet::new(h).map(|e| e.violation(&State::new(0.0, 0.0, h)));
        let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
        let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
        let qm = Matrix3::from_diagonal(&nalgebra::Vector3::new(q.0, q.0, q.1));
        let rm = Matrix2::from_diagonal(&Vector2::new(r.0, r.1));
        match constants(&robot, &c, &State::new(p.0, p.1, p.2), &qm, &rm) {
            Ok(k) => {
                // r may underflow to 0 (R ~ 1e-324): beta_min = inf; with Q and R ~ 1e308 both
                // q and r overflow and beta_min = inf / inf is NaN (Ocp::new rejects such
                // weights by its overflow guard)
                prop_assert!(k.r >= 0.0 && !k.r.is_nan() && !k.q.is_nan());
                prop_assert!(!k.beta_min.is_nan() || (k.q.is_infinite() && k.r.is_infinite()));
                prop_assert!(k.q <= k.q_any_target);
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn lemma_2_maneuvers(
        x in (near(-1.0), near(0.5), wild()), target in (near(1.5), near(1.5), near(0.0)),
        dt in near(0.5), eta in near(0.75), n in 0usize..4,
    ) {
        let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
        let xs = State::new(x.0, x.1, x.2);
        let tg = State::new(target.0, target.1, target.2);
        let Ok(d) = TurnRateSet::new(eta, dt) else { return Ok(()) };
        match timed("maneuvers", || maneuvers(&xs, &tg, dt, &d, &c)) {
            Ok(ms) => {
                for m in &ms {
                    prop_assert!(m.inputs.iter().all(|u| u.iter().all(|v| v.is_finite())));
                    prop_assert!(m.inputs.iter().all(|u| d.contains(u, 1e-9 * d.max_turn_rate())));
                    let g = guess_24(&xs, n, m).unwrap();
                    prop_assert_eq!(g.len(), n + 4);
                }
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }

    #[test]
    fn ocp_new_and_evaluate(
        parts in spec_strategy(),
        x in (wild(), wild(), wild()),
        u in proptest::collection::vec((wild(), wild()), 0..9),
    ) {
        let Ok(spec) = build_spec(parts) else { return Ok(()) };
        match Ocp::new(spec) {
            Ok(ocp) => {
                prop_assert!(ocp.horizon() >= 1 && ocp.horizon() <= MAX_HORIZON);
                let us: Vec<Input> = u.iter().map(|&(a, b)| Input::new(a, b)).collect();
                let xs = State::new(x.0, x.1, x.2);
                let _ = ocp.check_start("x", &xs, 1e-9);
                match ocp.evaluate(&xs, &us) {
                    Ok((e, states)) => {
                        prop_assert_eq!(states.len(), us.len() + 1);
                        prop_assert!(!e.cost.is_nan() && !e.max_violation.is_nan());
                        prop_assert!(e.cost >= 0.0 && e.max_violation >= 0.0);
                    }
                    Err(e) => prop_assert!(is_documented(&e)),
                }
            }
            Err(e) => prop_assert!(is_documented(&e)),
        }
    }
}

// --- controllers -------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(4))]

    /// Specifications near Section VI with some fields wild: `Controller::new` validates them;
    /// a valid controller steps from states near and far outside X∩E without panicking, and
    /// every returned input is finite and in U ∩ D.
    #[test]
    fn controller_new_step_solve(
        parts in spec_strategy(),
        xs in proptest::collection::vec((near(-1.0), near(0.5), wild()), 1..4),
        max_iterations in prop_oneof![Just(100usize), 1usize..5],
    ) {
        let Ok(spec) = build_spec(parts) else { return Ok(()) };
        let settings = ControllerSettings {
            sqp: SqpSettings {
                max_iterations,
                time_budget: Some(Duration::from_millis(200)),
                ..SqpSettings::default()
            },
            ..ControllerSettings::default()
        };
        let mut ctrl = match timed("Controller::new", || Controller::new(spec, settings)) {
            Ok(c) => c,
            Err(e) => {
                prop_assert!(is_documented(&e));
                return Ok(());
            }
        };
        for (a, b, h) in xs {
            let x = State::new(a, b, h);
            match timed("step", || ctrl.step(&x)) {
                Ok(u) => check_input(&ctrl, &u),
                Err(e) => prop_assert!(is_documented(&e)),
            }
            match timed("solve", || ctrl.solve(&x)) {
                Ok(s) => {
                    prop_assert_eq!(s.inputs.len(), ctrl.ocp().steps());
                    prop_assert!(s.cost.is_finite() && s.cost >= 0.0);
                    prop_assert!(s.inputs.iter().all(|u| u.iter().all(|v| v.is_finite())));
                }
                Err(e) => prop_assert!(is_documented(&e)),
            }
        }
    }

    /// The Section VI controller, stepped along a random walk of measured states (near the
    /// workspace, any heading): warm and cold steps, nominal and not.
    #[test]
    fn paper_controller_steps(
        n in 1usize..=3,
        walk in proptest::collection::vec((near(0.0), near(0.0), wild(), any::<bool>()), 1..6),
    ) {
        let mut ctrl = paper_controller(n);
        let model = *ctrl.ocp().model();
        let mut x = State::new(-1.0, -1.0, 0.3);
        for (dx, dy, h, reset) in walk {
            if reset {
                ctrl.reset();
            }
            // a measured state: the true one disturbed, sometimes far away or not finite
            let m = State::new(x[0] + 0.1 * dx, x[1] + 0.1 * dy, if h.abs() < 1e3 { x[2] } else { h });
            match timed("step", || ctrl.step(&m)) {
                Ok(u) => {
                    check_input(&ctrl, &u);
                    prop_assert!(ctrl.ocp().workspace().contains(&m.xy(), 1e-9));
                    x = model.f(&m, &u);
                    x[2] = x[2].clamp(-3.0, 3.0);
                    x[0] = x[0].clamp(-1.9, 1.9);
                    x[1] = x[1].clamp(-1.9, 1.9);
                }
                Err(e) => {
                    prop_assert!(is_documented(&e));
                    // in X∩E the controller never errors
                    let inside = m.iter().all(|v| v.is_finite())
                        && ctrl.ocp().workspace().contains(&m.xy(), 0.0)
                        && (m[2] - ctrl.ocp().target()[2]).abs() <= PI;
                    prop_assert!(!inside, "error {e} for a state in X∩E: {m:?}");
                }
            }
        }
    }

    #[test]
    fn simulate_from_any_start(x in (wild(), wild(), wild()), steps in 0usize..4) {
        let mut ctrl = paper_controller(1);
        let x0 = State::new(x.0, x.1, x.2);
        match timed("simulate", || simulate(&mut ctrl, &x0, steps)) {
            Ok(cl) => {
                prop_assert_eq!(cl.states.len(), steps + 1);
                for u in &cl.inputs {
                    check_input(&ctrl, u);
                }
                prop_assert!(cl.max_violation <= 1e-9);
            }
            Err(e) => {
                // the partial loop holds the steps done before the failure
                prop_assert_eq!(e.partial.states.len(), e.step + 1);
                prop_assert!(is_documented(&e.error));
            }
        }
    }
}

/// Absurd horizons are rejected at once (no allocation).
#[test]
fn absurd_horizons_are_rejected() {
    for n in [0, MAX_HORIZON + 1, usize::MAX / 2, usize::MAX] {
        let spec = OcpSpec::paper(n);
        assert!(matches!(
            Ocp::new(spec.clone()),
            Err(Error::InvalidArgument {
                name: "horizon",
                ..
            })
        ));
        assert!(matches!(
            Controller::new(spec, ControllerSettings::default()),
            Err(Error::InvalidArgument {
                name: "horizon",
                ..
            })
        ));
    }
}

/// Regression (found by the campaign): a nominal closed loop left X. In the
/// "pentagon" setup of `tmpc_studies.campaign` (N = 5, start 756 of seed 0), step 1 applies an SQP
/// sequence (status `numerical_failure`) whose rollout violates the constraints by 2.3e-8,
/// below `accept_tolerance` (1e-7) but above `SET_TOL` (1e-9): the next state is 4.07e-9 m
/// outside C, and step 2 rejects it (`OutsideSet { name: "x" }`).
#[test]
fn nominal_closed_loop_stays_in_x() {
    let (ang, rad) = (
        [0.0, 1.1, 2.3, 3.3, 4.4, 5.4_f64],
        [2.0, 1.8, 2.2, 1.9, 2.1, 1.7_f64],
    );
    let v: Vec<Vector2<f64>> = (0..6)
        .map(|i| Vector2::new(rad[i] * ang[i].cos(), rad[i] * ang[i].sin()))
        .collect();
    let spec = OcpSpec {
        workspace: Workspace::polygon(&v).unwrap(),
        target: State::new(1.0, 1.3, 2.0),
        ..OcpSpec::paper(5)
    };
    let mut c = Controller::new(spec, ControllerSettings::default()).unwrap();
    let x0 = State::new(1.738892974858315, 0.3118185670353506, 0.3724910039059772);
    let cl = simulate(&mut c, &x0, 80).expect("the closed loop stays in X∩E");
    assert!(cl.max_violation <= 1e-9, "violation {}", cl.max_violation);
}
