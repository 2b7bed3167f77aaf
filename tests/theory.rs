//! The constants r, q of (21) and beta_min = q/r of Lemma 5, against brute force and against the
//! numbers of Section VI.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use tmpc::{constants, Error, Robot, State, Workspace};

mod common;

fn section_vi() -> (Robot, Workspace, State, Matrix3<f64>, Matrix2<f64>) {
    (
        Robot::new(0.1, 0.1, 5.0).unwrap(),
        Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap(),
        State::new(1.5, 1.5, 0.0),
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2)),
        Matrix2::from_diagonal(&Vector2::new(1.5, 0.5)),
    )
}

fn workspaces() -> Vec<Workspace> {
    common::workspaces(0.8)
}

fn random_spd2(rng: &mut ChaCha8Rng) -> Matrix2<f64> {
    let a = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a * a.transpose() + Matrix2::identity() * 0.05
}

fn random_spd3(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a * a.transpose() + Matrix3::identity() * 0.05
}

/// Uniform-ish random point of a convex polygon (random convex combination of its vertices).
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

/// Brute force min of u^T R u over the boundary of U = {2|u1| + b|u2| <= d omega_max}, sampled
/// with `n` points per edge (end points included).
fn brute_r(robot: &Robot, r: &Matrix2<f64>, n: usize) -> f64 {
    let l = robot.wheel_diameter() * robot.omega_max();
    let b = robot.track_width();
    let mut best = f64::INFINITY;
    for &(s1, s2) in &[(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        for i in 0..=n {
            // 2 |u1| = (1 - t) l, b |u2| = t l
            let t = i as f64 / n as f64;
            let (u1, u2) = (s1 * 0.5 * (1.0 - t) * l, s2 * t * l / b);
            // plain scalars: this loop runs 4e6 times in a debug build
            let v = r[(0, 0)] * u1 * u1 + (r[(0, 1)] + r[(1, 0)]) * u1 * u2 + r[(1, 1)] * u2 * u2;
            best = best.min(v);
        }
    }
    best
}

#[test]
fn section_vi_figures() {
    let (robot, c, target, q, r) = section_vi();
    let k = constants(&robot, &c, &target, &q, &r).unwrap();
    println!("Section VI: {k:?}");
    // (21) with the closed form of docs/errata.md r = (d omega)^2 / (a^T R^-1 a), a = (2, b)
    let r_closed = 0.5f64.powi(2) / (4.0 / 1.5 + 0.01 / 0.5);
    assert!((k.r - r_closed).abs() < 1e-15, "{} vs {r_closed}", k.r);
    assert!((k.r - 0.0931).abs() < 1e-4);
    assert!((k.q - 26.4739).abs() < 1e-4);
    assert!((k.q - (2.0 * 3.5f64.powi(2) + 0.2 * PI * PI)).abs() < 1e-12);
    assert!((k.q_any_target - 33.9739).abs() < 1e-4);
    assert!((k.q_any_target - (2.0 * 16.0 + 0.2 * PI * PI)).abs() < 1e-12);
    assert!((k.beta_min - k.q / k.r).abs() < 1e-12 * k.beta_min);
    assert!((k.beta_min_any_target - k.q_any_target / k.r).abs() < 1e-12 * k.beta_min);
    // the paper prints q/r ~ 365.1064 (with its q = q_any_target)
    assert!((k.beta_min_any_target - 365.1064).abs() < 1e-4);
    assert!((k.beta_min - 284.5).abs() < 0.1);
    // beta = 10 of Section VI is below the bound
    assert!(!k.beta_satisfies_theorem(10.0));
    assert!(k.beta_satisfies_theorem(k.beta_min));
    assert!(!k.beta_satisfies_theorem(k.beta_min * (1.0 - 1e-12)));
    assert!(k.beta_satisfies_theorem(400.0));
    assert!(!k.beta_satisfies_theorem(f64::NAN));
}

#[test]
fn r_matches_dense_sampling_of_the_boundary_of_u() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let robots = [
        Robot::new(0.1, 0.1, 5.0).unwrap(),
        Robot::new(0.05, 0.3, 12.0).unwrap(),
        Robot::new(0.2, 0.02, 1.0).unwrap(),
        Robot::new(1.0, 2.0, 0.7).unwrap(),
    ];
    let (_, c, target, q, _) = section_vi();
    let n = 25_000; // per edge: 100_004 points
    let mut worst_rel = 0.0f64;
    let mut weights: Vec<Matrix2<f64>> = vec![
        Matrix2::from_diagonal(&Vector2::new(1.5, 0.5)),
        Matrix2::from_diagonal(&Vector2::new(1e-3, 10.0)),
        // strongly coupled: minimizer of a line outside its edge, clipped
        Matrix2::new(1.0, 0.99, 0.99, 1.0),
        Matrix2::new(1.0, -3.0, -3.0, 9.5),
    ];
    for _ in 0..6 {
        weights.push(random_spd2(&mut rng));
    }
    for robot in &robots {
        for r in &weights {
            let k = constants(robot, &c, &target, &q, r).unwrap();
            let brute = brute_r(robot, r, n);
            // the exact minimum is a lower bound of every sample ...
            assert!(k.r <= brute * (1.0 + 1e-12), "r {} > brute {brute}", k.r);
            // ... and the dense sampling comes close to it: on an edge e the minimizer is within
            // half a sample spacing (1/(2n) in the edge parameter) of a sample, so the sampled
            // minimum exceeds the exact one by at most e^T R e / (4 n^2).
            let l = robot.wheel_diameter() * robot.omega_max();
            let b = robot.track_width();
            let e_max = [Vector2::new(0.5 * l, l / b), Vector2::new(0.5 * l, -l / b)]
                .iter()
                .map(|e| e.dot(&(r * e)))
                .fold(0.0, f64::max);
            let bound = e_max / (4.0 * (n * n) as f64) * 1.001 + 1e-15 * k.r;
            let rel = (brute - k.r) / k.r;
            worst_rel = worst_rel.max(rel);
            assert!(
                brute - k.r <= bound,
                "r {} vs brute {brute} (gap {:e} > sampling bound {bound:e}) for R = {r}",
                k.r,
                brute - k.r
            );
            assert!(k.r > 0.0);
        }
    }
    println!("worst relative gap brute - r: {worst_rel:e}");
}

#[test]
fn q_matches_brute_force_over_x_cap_e() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
    let r = Matrix2::from_diagonal(&Vector2::new(1.5, 0.5));
    for c in workspaces() {
        for trial in 0..8 {
            let q = if trial == 0 {
                Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2))
            } else {
                random_spd3(&mut rng)
            };
            // targets: inside, on a vertex, on an edge midpoint
            let p_star = match trial % 3 {
                0 => random_point(&mut rng, &c),
                1 => c.vertices()[trial % c.vertices().len()],
                _ => 0.5 * (c.vertices()[0] + c.vertices()[1]),
            };
            let h_star = rng.random_range(-10.0..10.0);
            let target = State::new(p_star[0], p_star[1], h_star);
            let k = constants(&robot, &c, &target, &q, &r).unwrap();
            let qf = |x: &State| {
                let e = x - target;
                e.dot(&(q * e))
            };
            let mut brute = 0.0f64;
            for _ in 0..4000 {
                let p = random_point(&mut rng, &c);
                let x = State::new(p[0], p[1], h_star + rng.random_range(-PI..=PI));
                let v = qf(&x);
                assert!(v <= k.q * (1.0 + 1e-12), "sample {v} exceeds q {}", k.q);
                brute = brute.max(v);
            }
            // vertices of X ∩ E (and some boundary points)
            for v in c.vertices() {
                for s in [-PI, PI] {
                    brute = brute.max(qf(&State::new(v[0], v[1], h_star + s)));
                }
            }
            for i in 0..c.vertices().len() {
                let (a, b) = (c.vertices()[i], c.vertices()[(i + 1) % c.vertices().len()]);
                for t in [0.25, 0.5, 0.75] {
                    let p = a + (b - a) * t;
                    let v = qf(&State::new(p[0], p[1], h_star + PI));
                    assert!(v <= k.q * (1.0 + 1e-12));
                }
            }
            assert!(
                (brute - k.q).abs() <= 1e-12 * k.q,
                "q {} vs brute {brute}",
                k.q
            );
            assert!(k.q_any_target >= k.q);
            assert!((k.beta_min - k.q / k.r).abs() <= 1e-12 * k.beta_min);
        }
    }
}

#[test]
fn q_any_target_is_the_worst_q_over_targets_in_c() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
    let r = Matrix2::from_diagonal(&Vector2::new(1.5, 0.5));
    for c in workspaces() {
        let q = random_spd3(&mut rng);
        let mut worst = 0.0f64;
        let mut any = None;
        // random targets never exceed q_any_target ...
        for _ in 0..200 {
            let p = random_point(&mut rng, &c);
            let k = constants(&robot, &c, &State::new(p[0], p[1], 0.3), &q, &r).unwrap();
            assert!(k.q <= k.q_any_target * (1.0 + 1e-12));
            worst = worst.max(k.q);
            any = Some(k.q_any_target);
        }
        // ... and targets at the vertices attain it
        for v in c.vertices() {
            let k = constants(&robot, &c, &State::new(v[0], v[1], -1.0), &q, &r).unwrap();
            worst = worst.max(k.q);
        }
        let any = any.unwrap();
        assert!((worst - any).abs() <= 1e-12 * any, "{worst} vs {any}");
    }
}

#[test]
fn bad_arguments_are_rejected() {
    let (robot, c, target, q, r) = section_vi();
    let outside = State::new(2.5, 0.0, 0.0);
    assert!(matches!(
        constants(&robot, &c, &outside, &q, &r),
        Err(Error::OutsideSet { name: "target", .. })
    ));
    let nan = State::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        constants(&robot, &c, &nan, &q, &r),
        Err(Error::InvalidArgument { name: "target", .. })
    ));
    let q_bad = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    assert!(matches!(
        constants(&robot, &c, &target, &q_bad, &r),
        Err(Error::InvalidArgument { name: "Q", .. })
    ));
    let r_nonsym = Matrix2::new(1.0, 0.2, 0.0, 1.0);
    assert!(matches!(
        constants(&robot, &c, &target, &q, &r_nonsym),
        Err(Error::InvalidArgument { name: "R", .. })
    ));
    let r_indef = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert!(matches!(
        constants(&robot, &c, &target, &q, &r_indef),
        Err(Error::InvalidArgument { name: "R", .. })
    ));
    let r_inf = Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0);
    assert!(matches!(
        constants(&robot, &c, &target, &q, &r_inf),
        Err(Error::InvalidArgument { name: "R", .. })
    ));
}

/// Weights so large that the quadratic forms of (21) overflow are errors naming the weight,
/// never a NaN or inf constant.
#[test]
fn overflowing_weights_are_errors_not_nan() {
    let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
    let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    let target = State::new(1.5, 1.5, 0.0);
    let q_ok = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2));
    let r_ok = Matrix2::from_diagonal(&Vector2::new(1.5, 0.5));
    let huge_q = Matrix3::identity() * 1e307;
    match constants(&robot, &c, &target, &huge_q, &r_ok) {
        Err(Error::InvalidArgument { name: "Q", .. }) => {}
        other => panic!("huge Q: {other:?}"),
    }
    let tiny_r = Matrix2::identity() * 1e-306;
    match constants(&robot, &c, &target, &q_ok, &tiny_r) {
        Err(Error::InvalidArgument { name: "R", .. }) => {}
        other => panic!("tiny R: {other:?}"),
    }
    // the same weights scaled into range give finite constants
    let k = constants(&robot, &c, &target, &(huge_q * 1e-300), &r_ok).unwrap();
    assert!(k.q.is_finite() && k.beta_min.is_finite() && k.beta_min_any_target.is_finite());
}
