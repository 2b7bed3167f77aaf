//! Lemma 2: the four-step maneuvers from any state of X∩E to the target.
//!
//! Every returned maneuver is checked against (15a)–(15c) with the set functions, with an
//! independent closed-form rollout, and densely in continuous time (100 samples of xi(t) per
//! step, all in C, headings in E). The candidates the test constructs itself from (28) must all be
//! found. The maneuvers do not depend on the robot (Lemma 2 only uses D, not U).

use nalgebra::Vector2;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use tmpc::{
    aux_point, guess_24, maneuvers, Direction, Discretization, Error, HeadingSet, Input, Maneuver,
    Split, State, TurnRateSet, Workspace,
};

mod common;

/// Membership tolerance used by the checks (the crate documents SET_TOL = 1e-9).
const TOL: f64 = 1e-9;

fn workspaces() -> Vec<Workspace> {
    let mut w = common::workspaces(0.3);
    // a thin triangle far from the origin
    w.push(
        Workspace::polygon(&[
            Vector2::new(10.0, 10.0),
            Vector2::new(14.0, 10.5),
            Vector2::new(10.5, 11.0),
        ])
        .unwrap(),
    );
    w
}

/// (6) in product form, written independently of the crate:
/// `xi = x + (2 u1 sin(t u2/2)/u2) (cos(x3 + t u2/2), sin(x3 + t u2/2), .)`, (7) for `u2 = 0`.
fn xi_ref(t: f64, x: &State, u: &Input) -> State {
    State::from(xi_scalar(t, [x[0], x[1], x[2]], u[0], u[1]))
}

/// [`xi_ref`] on plain arrays (the dense checks evaluate it ~4e6 times in a debug build).
fn xi_scalar(t: f64, x: [f64; 3], u1: f64, u2: f64) -> [f64; 3] {
    if u2 == 0.0 {
        let (s, c) = x[2].sin_cos();
        [x[0] + t * u1 * c, x[1] + t * u1 * s, x[2]]
    } else {
        let h = 0.5 * t * u2;
        let chord = 2.0 * u1 * h.sin() / u2;
        let (s, c) = (x[2] + h).sin_cos();
        [x[0] + chord * c, x[1] + chord * s, x[2] + t * u2]
    }
}

fn random_point(rng: &mut ChaCha8Rng, c: &Workspace) -> Vector2<f64> {
    let w: Vec<f64> = c
        .vertices()
        .iter()
        .map(|_| -rng.random_range(1e-12..1.0f64).ln())
        .collect();
    let s: f64 = w.iter().sum();
    c.vertices()
        .iter()
        .zip(&w)
        .map(|(v, wi)| v * (wi / s))
        .sum()
}

/// A point of C: inside, on a vertex, on an edge, or very close to another point.
fn random_position(rng: &mut ChaCha8Rng, c: &Workspace, near: &Vector2<f64>) -> Vector2<f64> {
    let vs = c.vertices();
    match rng.random_range(0..10) {
        0 => vs[rng.random_range(0..vs.len())],
        1 | 2 => {
            let i = rng.random_range(0..vs.len());
            let t = rng.random_range(0.0..1.0);
            vs[i] + (vs[(i + 1) % vs.len()] - vs[i]) * t
        }
        3 => {
            // within 1e-10 .. 1e-3 of `near`, pulled inside towards the centroid
            let cen = vs.iter().sum::<Vector2<f64>>() / vs.len() as f64;
            let s = 10f64.powf(rng.random_range(-10.0..-3.0));
            near + (cen - near) * s
        }
        _ => random_point(rng, c),
    }
}

/// All checks of (15) and of the construction on one maneuver; panics with context.
fn check_maneuver(m: &Maneuver, x_tilde: &State, target: &State, dt: f64, eta: f64, c: &Workspace) {
    let ctx = format!("x~={x_tilde:?} x*={target:?} dt={dt} eta={eta} m={m:?}");
    let scale = 1.0f64.max(x_tilde.amax()).max(target.amax());
    let model = Discretization::new(dt).unwrap();
    let e_set = HeadingSet::new(target[2]).unwrap();
    assert_eq!(m.states[0], *x_tilde, "{ctx}");
    let in_c = |p: Vector2<f64>| c.max_constraint(&p) <= TOL;
    let halfspaces: Vec<(f64, f64, f64)> = c
        .normals()
        .iter()
        .zip(c.offsets())
        .map(|(a, &b)| (a[0], a[1], b))
        .collect();
    for k in 0..4 {
        let (x, u) = (&m.states[k], &m.inputs[k]);
        // the stored states are the model's rollout
        assert!(
            (model.f(x, u) - m.states[k + 1]).amax() <= 1e-14 * scale,
            "{ctx}"
        );
        // and agree with the independent closed form
        assert!(
            (xi_ref(dt, x, u) - m.states[k + 1]).amax() <= 1e-12 * scale,
            "{ctx}"
        );
        // (11): u in D
        assert!(
            u[1].abs() * dt <= eta * PI + TOL,
            "step {k} not in D: {ctx}"
        );
        // (12), (15b): g in C, for all four steps as in (18)
        let g = aux_point(dt, x, u).unwrap();
        assert!(in_c(g), "g of step {k} outside C: {ctx}");
        // (15a): x_1..x_3 in X ∩ E (x_4 too, it is x*)
        let x1 = &m.states[k + 1];
        assert!(
            in_c(Vector2::new(x1[0], x1[1])),
            "x_{} outside C: {ctx}",
            k + 1
        );
        assert!(e_set.contains(x1, TOL), "x_{} outside E: {ctx}", k + 1);
        // continuous time: xi(t) in X ∩ E, sampled densely (plain scalars: ~4e6 samples per
        // run in a debug build)
        let (xa, u1, u2) = ([x[0], x[1], x[2]], u[0], u[1]);
        for i in 0..100 {
            let t = dt * i as f64 / 99.0;
            let xt = xi_scalar(t, xa, u1, u2);
            let outside = halfspaces
                .iter()
                .map(|&(a0, a1, b)| a0 * xt[0] + a1 * xt[1] - b)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(outside <= TOL, "xi({t}) of step {k} outside C: {ctx}");
            assert!(
                (xt[2] - target[2]).abs() <= PI + TOL,
                "heading xi({t}) of step {k}: {ctx}"
            );
        }
        // structure: a rotation on the spot or a straight drive
        assert!(u[0] == 0.0 || u[1] == 0.0, "{ctx}");
        if u[1] == 0.0 && u[0] != 0.0 {
            assert!((x[2] - m.heading).abs() <= 1e-12 * scale, "{ctx}");
            match m.direction {
                Direction::Forward => assert!(u[0] > 0.0, "{ctx}"),
                Direction::Backward => assert!(u[0] < 0.0, "{ctx}"),
            }
        }
    }
    // (15c): x_4 = x*, with the crate's states and with the independent rollout
    assert!((m.states[4] - target).amax() <= 1e-12 * scale, "{ctx}");
    let mut x = *x_tilde;
    for u in &m.inputs {
        x = xi_ref(dt, &x, u);
    }
    assert!(
        (x - target).amax() <= 1e-12 * scale,
        "independent rollout: {ctx}"
    );
    // the heading points at (forward) or away from (backward) the target
    let dp = Vector2::new(target[0] - x_tilde[0], target[1] - x_tilde[1]);
    if dp.norm() > 0.0 {
        let along = Vector2::new(m.heading.cos(), m.heading.sin()).dot(&dp);
        let across = Vector2::new(-m.heading.sin(), m.heading.cos()).dot(&dp);
        assert!(across.abs() <= 1e-12 * scale, "{ctx}");
        match m.direction {
            Direction::Forward => assert!(along > 0.0, "{ctx}"),
            Direction::Backward => assert!(along < 0.0, "{ctx}"),
        }
    }
}

/// Lemma 2 candidates the test builds itself: for every `j` with `|γ_j − x3*| ≤ π`, every split;
/// those that are valid with a margin must be returned by the crate.
fn check_completeness(
    ms: &[Maneuver],
    x_tilde: &State,
    target: &State,
    dt: f64,
    eta: f64,
    c: &Workspace,
) -> (bool, bool) {
    let dp = Vector2::new(target[0] - x_tilde[0], target[1] - x_tilde[1]);
    let (mut fwd, mut bwd) = (false, false);
    if dp.norm() == 0.0 {
        return (fwd, bwd);
    }
    let margin = 1e-7;
    let gamma0 = dp[1].atan2(dp[0]);
    let j0 = ((target[2] - gamma0) / PI).floor() as i64;
    for j in (j0 - 2)..=(j0 + 3) {
        let gamma = gamma0 + j as f64 * PI;
        let (d1, d2) = (gamma - x_tilde[2], target[2] - gamma);
        // (28a), (28b) with a margin
        let max28 = (gamma - target[2]).abs().max((gamma - x_tilde[2]).abs());
        let min28 = (gamma - target[2]).abs().min((gamma - x_tilde[2]).abs());
        let lemma2 = max28 <= PI - margin && min28 <= PI / 2.0 - margin;
        let forward = j.rem_euclid(2) == 0;
        let mut any = false;
        for split in [Split::FirstRotation, Split::LastRotation, Split::Drive] {
            // the per-step rotations and the headings the robot passes through
            let (rots, heads): (Vec<f64>, Vec<f64>) = match split {
                Split::FirstRotation => (
                    vec![d1 / 2.0, d2],
                    vec![x_tilde[2] + d1 / 2.0, gamma, gamma],
                ),
                Split::LastRotation => (vec![d1, d2 / 2.0], vec![gamma, gamma, gamma + d2 / 2.0]),
                Split::Drive => (vec![d1, d2], vec![gamma, gamma, gamma]),
            };
            let ok = rots.iter().all(|a| a.abs() <= eta * PI - margin)
                && heads.iter().all(|h| (h - target[2]).abs() <= PI - margin);
            if ok {
                any = true;
                let dir = if forward {
                    Direction::Forward
                } else {
                    Direction::Backward
                };
                let hit = ms.iter().any(|m| {
                    m.split == split && m.direction == dir && (m.heading - gamma).abs() < 1e-12
                });
                assert!(
                    hit,
                    "missing valid variant j={j} {split:?}: x~={x_tilde:?} x*={target:?} \
                     dt={dt} eta={eta} C={:?}; got {ms:?}",
                    c.vertices()
                );
            }
        }
        // Lemma 2: every j satisfying (28) admits a split
        if lemma2 {
            assert!(any, "j={j} satisfies (28) but no split is admissible");
        }
        if any {
            if forward {
                fwd = true;
            } else {
                bwd = true;
            }
        }
    }
    (fwd, bwd)
}

fn run_case(x_tilde: &State, target: &State, dt: f64, eta: f64, c: &Workspace) -> Vec<Maneuver> {
    let d = TurnRateSet::new(eta, dt).unwrap();
    let ms = maneuvers(x_tilde, target, dt, &d, c)
        .unwrap_or_else(|e| panic!("x~={x_tilde:?} x*={target:?} dt={dt} eta={eta}: {e}"));
    assert!(!ms.is_empty());
    for m in &ms {
        check_maneuver(m, x_tilde, target, dt, eta, c);
    }
    // no duplicates
    for (i, a) in ms.iter().enumerate() {
        for b in &ms[i + 1..] {
            assert_ne!(a.inputs, b.inputs);
        }
    }
    let (fwd, bwd) = check_completeness(&ms, x_tilde, target, dt, eta, c);
    if fwd {
        assert!(ms.iter().any(|m| m.direction == Direction::Forward));
    }
    if bwd {
        assert!(ms.iter().any(|m| m.direction == Direction::Backward));
    }
    ms
}

#[test]
fn every_maneuver_satisfies_15_on_thousands_of_states() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let configs = [
        (0.5, 0.5),
        (0.05, 0.75),
        (1.3, 0.5),
        (0.2, 0.9),
        (0.5, 0.999),
    ];
    let (mut cases, mut variants, mut both_dirs) = (0usize, 0usize, 0usize);
    for c in workspaces() {
        for &(dt, eta) in &configs {
            for _ in 0..8 {
                let ps = random_position(&mut rng, &c, &c.vertices()[0]);
                let target = State::new(ps[0], ps[1], rng.random_range(-7.0..7.0));
                for i in 0..16 {
                    let p = random_position(&mut rng, &c, &ps);
                    let h = match i {
                        0 => target[2] + PI,
                        1 => target[2] - PI,
                        _ => target[2] + rng.random_range(-PI..=PI),
                    };
                    let x_tilde = match i {
                        2 => target,                                   // at the target
                        3 => State::new(ps[0], ps[1], h),              // at its position
                        4 => State::new(ps[0], ps[1], target[2] + PI), // ... turned around
                        _ => State::new(p[0], p[1], h),
                    };
                    let ms = run_case(&x_tilde, &target, dt, eta, &c);
                    if i == 2 {
                        assert!(ms.iter().all(|m| m.inputs.iter().all(|u| u.amax() == 0.0)));
                    }
                    cases += 1;
                    variants += ms.len();
                    let f = ms.iter().any(|m| m.direction == Direction::Forward);
                    let b = ms.iter().any(|m| m.direction == Direction::Backward);
                    both_dirs += usize::from(f && b);
                }
            }
        }
    }
    println!("{cases} states, {variants} maneuvers, {both_dirs} with both directions");
    assert!(cases >= 3000);
    // both directions are common for random states
    assert!(both_dirs > cases / 4);
}

#[test]
fn both_directions_when_both_are_valid() {
    let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    let d = TurnRateSet::new(0.75, 0.5).unwrap();
    let target = State::new(1.5, 1.5, 0.0);
    // parallel parking of Section VI: facing along the x1 axis, target straight ahead (j = 0)
    // or straight behind after a half turn (j = 1 or -1)
    let x = State::new(1.5, -1.5, 0.0);
    let ms = maneuvers(&x, &target, 0.5, &d, &c).unwrap();
    assert!(ms.iter().any(|m| m.direction == Direction::Forward));
    assert!(ms.iter().any(|m| m.direction == Direction::Backward));
    // the target straight ahead along the heading: forward without turning first
    let x = State::new(-1.5, 1.5, 0.0);
    let ms = maneuvers(&x, &target, 0.5, &d, &c).unwrap();
    let fwd = ms
        .iter()
        .find(|m| m.direction == Direction::Forward)
        .unwrap();
    assert_eq!(fwd.heading, 0.0);
    // backward would need two half turns (pi each), but only one motion can be split
    assert!(ms.iter().all(|m| m.direction == Direction::Forward));
    // the first is the one with least turning: here no turning at all
    assert!(ms[0].inputs.iter().all(|u| u[1] == 0.0));
    // eta = 0.5, heading difference pi: only the split rotations of pi/2 fit
    let d = TurnRateSet::new(0.5, 0.5).unwrap();
    let target = State::new(0.0, 0.0, 0.0);
    let x = State::new(1.0, 0.0, PI);
    let ms = maneuvers(&x, &target, 0.5, &d, &c).unwrap();
    for m in &ms {
        check_maneuver(m, &x, &target, 0.5, 0.5, &c);
    }
    // facing the target already (gamma = pi): forward, then turn by -pi in two steps
    assert!(ms
        .iter()
        .any(|m| m.direction == Direction::Forward && m.split == Split::LastRotation));
    // backward needs gamma = 0: turn by -pi in two steps, then drive backward
    assert!(ms
        .iter()
        .any(|m| m.direction == Direction::Backward && m.split == Split::FirstRotation));
}

#[test]
fn guess_24_has_n_plus_4_inputs_and_reaches_the_target() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    let (dt, eta) = (0.5, 0.75);
    let d = TurnRateSet::new(eta, dt).unwrap();
    let model = Discretization::new(dt).unwrap();
    for _ in 0..50 {
        let target = State::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-3.0..3.0),
        );
        let x0 = State::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            target[2] + rng.random_range(-PI..PI),
        );
        for m in maneuvers(&x0, &target, dt, &d, &c).unwrap() {
            for n in [0usize, 1, 5, 20] {
                let u = guess_24(&x0, n, &m).unwrap();
                assert_eq!(u.len(), n + 4);
                assert!(u[..n].iter().all(|ui| ui.amax() == 0.0));
                assert_eq!(&u[n..], &m.inputs[..]);
                let xs = model.rollout(&x0, &u);
                assert!(xs[..=n].iter().all(|x| *x == x0));
                assert!((xs[n + 4] - target).amax() < 1e-12);
            }
        }
    }
}

#[test]
fn bad_arguments_are_rejected() {
    let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    let d = TurnRateSet::new(0.75, 0.5).unwrap();
    let target = State::new(1.5, 1.5, 0.0);
    let x = State::new(0.0, 0.0, 0.0);
    let outside = |r: tmpc::Result<Vec<Maneuver>>, who: &str| match r {
        Err(Error::OutsideSet { name, .. }) => assert_eq!(name, who),
        other => panic!("expected OutsideSet for {who}, got {other:?}"),
    };
    let invalid = |r: tmpc::Result<Vec<Maneuver>>, who: &str| match r {
        Err(Error::InvalidArgument { name, .. }) => assert_eq!(name, who),
        other => panic!("expected InvalidArgument for {who}, got {other:?}"),
    };
    outside(
        maneuvers(&State::new(2.1, 0.0, 0.0), &target, 0.5, &d, &c),
        "x_tilde",
    );
    outside(
        maneuvers(&x, &State::new(1.5, -2.0 - 1e-6, 0.0), 0.5, &d, &c),
        "target",
    );
    // outside E: heading difference beyond pi (+ tolerance)
    outside(
        maneuvers(&State::new(0.0, 0.0, PI + 1e-6), &target, 0.5, &d, &c),
        "x_tilde",
    );
    outside(
        maneuvers(&State::new(0.0, 0.0, -7.0), &target, 0.5, &d, &c),
        "x_tilde",
    );
    invalid(
        maneuvers(&State::new(f64::NAN, 0.0, 0.0), &target, 0.5, &d, &c),
        "x_tilde",
    );
    invalid(
        maneuvers(&x, &State::new(0.0, f64::INFINITY, 0.0), 0.5, &d, &c),
        "target",
    );
    invalid(maneuvers(&x, &target, 0.0, &d, &c), "dt");
    invalid(maneuvers(&x, &target, f64::NAN, &d, &c), "dt");
    invalid(maneuvers(&x, &target, -0.5, &d, &c), "dt");
    // dt must be the sampling period D was built with
    invalid(maneuvers(&x, &target, 0.25, &d, &c), "dt");
    // on the boundary of E and of C is fine
    assert!(maneuvers(&State::new(2.0, -2.0, -PI), &target, 0.5, &d, &c).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn lemma_2_holds_everywhere(
        ws in 0usize..5,
        dt in 0.01f64..2.0,
        eta in 0.5f64..1.0,
        wt in proptest::collection::vec(1e-6f64..1.0, 6),
        wx in proptest::collection::vec(1e-6f64..1.0, 6),
        h_star in -10.0f64..10.0,
        dh in -PI..=PI,
    ) {
        let c = &workspaces()[ws];
        let comb = |w: &[f64]| {
            let vs = c.vertices();
            let s: f64 = w[..vs.len()].iter().sum();
            vs.iter().zip(w).map(|(v, wi)| v * (wi / s)).sum::<Vector2<f64>>()
        };
        let (pt, px) = (comb(&wt), comb(&wx));
        let target = State::new(pt[0], pt[1], h_star);
        let x_tilde = State::new(px[0], px[1], h_star + dh);
        let d = TurnRateSet::new(eta, dt).unwrap();
        let ms = maneuvers(&x_tilde, &target, dt, &d, c).unwrap();
        prop_assert!(!ms.is_empty());
        for m in &ms {
            check_maneuver(m, &x_tilde, &target, dt, eta, c);
        }
        check_completeness(&ms, &x_tilde, &target, dt, eta, c);
    }
}
