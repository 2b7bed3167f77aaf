//! The exact discretization (6)/(7) against numerical integration of (1), its derivatives
//! against finite differences, Lemma 1 (the triangle), Lemma 4 (time scaling), the wheel speeds
//! (2), and argument checking of the model and set constructors. Unit tests (they reach the
//! crate-internal kernels `xi_derivatives`, `aux_point_derivatives`, `sinc_d2`, `tanc_d2`).

use crate::model::{sinc_d2, tanc_d2, xi, xi_derivatives, Discretization, Input, Robot, State};
use crate::sets::{aux_point, aux_point_derivatives, HeadingSet, InputSet, TurnRateSet, Workspace};
use crate::Error;
use nalgebra::{Matrix2x5, Matrix3x5, Matrix5, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Classical RK4 on (1), `x' = (u1 cos x3, u1 sin x3, u2)`, with `n` steps over `[0, t]` and
/// compensated (Kahan) accumulation of the state.
fn rk4(t: f64, x: &State, u: &Input, n: usize) -> [f64; 3] {
    let (u1, u2) = (u[0], u[1]);
    let rhs = |z: [f64; 3]| [u1 * z[2].cos(), u1 * z[2].sin(), u2];
    let h = t / n as f64;
    let mut z = [x[0], x[1], x[2]];
    let mut comp = [0.0; 3];
    for _ in 0..n {
        let k1 = rhs(z);
        let k2 = rhs([0, 1, 2].map(|i| z[i] + 0.5 * h * k1[i]));
        let k3 = rhs([0, 1, 2].map(|i| z[i] + 0.5 * h * k2[i]));
        let k4 = rhs([0, 1, 2].map(|i| z[i] + h * k3[i]));
        for i in 0..3 {
            let inc = h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) - comp[i];
            let next = z[i] + inc;
            comp[i] = (next - z[i]) - inc;
            z[i] = next;
        }
    }
    z
}

fn special_turn_rate(rng: &mut ChaCha8Rng, bound: f64, i: usize) -> f64 {
    let s = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    match i % 8 {
        0 => 0.0,
        1 => s * 1e-12,
        2 => s * 1e-8,
        3 => s * 1e-4,
        4 => s * bound,
        5 => s * 1e-7,
        _ => rng.random_range(-bound..=bound),
    }
}

#[test]
fn f_matches_rk4_integration() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut worst_raw, mut worst_rich) = (0.0f64, 0.0f64);
    let n_cases: usize = 2000;
    for i in 0..n_cases {
        let dt = rng.random_range(0.01..2.0);
        let eta = rng.random_range(0.5..1.0);
        let x = State::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
        );
        let u1 = if i.is_multiple_of(50) {
            rng.random_range(-50.0..50.0)
        } else {
            rng.random_range(-5.0..5.0)
        };
        let u = Input::new(u1, special_turn_rate(&mut rng, eta * PI / dt, i));
        let f = Discretization::new(dt).unwrap().f(&x, &u);
        // RK4 integrates the position like Simpson's rule (x3 is exact), whose error expands in
        // h^4, h^6, ...: Richardson of n and 2n steps is then O(h^6)
        let (a, b) = (rk4(dt, &x, &u, 600), rk4(dt, &x, &u, 1200));
        for k in 0..3 {
            let rich = (16.0 * b[k] - a[k]) / 15.0;
            worst_raw = worst_raw.max((f[k] - b[k]).abs());
            worst_rich = worst_rich.max((f[k] - rich).abs());
            assert!(
                (f[k] - rich).abs() <= 1e-10,
                "component {k}: f = {} vs RK4 {} for x = {x:?}, u = {u:?}, dt = {dt}",
                f[k],
                rich
            );
        }
    }
    println!("f vs RK4 (1200 steps): worst {worst_raw:e}; vs Richardson: worst {worst_rich:e}");
    assert!(worst_raw <= 1e-10);
}

#[test]
fn straight_line_limit_7() {
    let x = State::new(0.3, -1.2, 2.0);
    for &u1 in &[0.0, 1.0, -3.5] {
        let u = Input::new(u1, 0.0);
        for &t in &[0.0, 0.1, 1.7] {
            let p = xi(t, &x, &u);
            let q = State::new(x[0] + t * u1 * x[2].cos(), x[1] + t * u1 * x[2].sin(), x[2]);
            assert!((p - q).amax() <= 1e-15);
        }
    }
}

/// Central differences of a vector function of `z = (x1, x2, x3, u1, u2)`.
fn fd_jacobian<const M: usize>(
    f: impl Fn(&State, &Input) -> [f64; M],
    x: &State,
    u: &Input,
    h: f64,
) -> [[f64; 5]; M] {
    let mut jac = [[0.0; 5]; M];
    for j in 0..5 {
        let mut zp = [x[0], x[1], x[2], u[0], u[1]];
        let mut zm = zp;
        zp[j] += h;
        zm[j] -= h;
        let fp = f(&State::new(zp[0], zp[1], zp[2]), &Input::new(zp[3], zp[4]));
        let fm = f(&State::new(zm[0], zm[1], zm[2]), &Input::new(zm[3], zm[4]));
        for i in 0..M {
            jac[i][j] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    jac
}

fn random_point_and_input(rng: &mut ChaCha8Rng, i: usize, eta_max: f64) -> (f64, State, Input) {
    let dt = rng.random_range(0.05..1.5);
    let eta = rng.random_range(0.5..eta_max);
    let x = State::new(
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
        rng.random_range(-4.0..4.0),
    );
    let u = Input::new(
        rng.random_range(-2.0..2.0),
        special_turn_rate(rng, eta * PI / dt, i),
    );
    (dt, x, u)
}

#[test]
fn jacobians_of_f_and_g_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let h = 1e-6;
    let (mut worst_f, mut worst_g) = (0.0f64, 0.0f64);
    for i in 0..1000 {
        let (dt, x, u) = random_point_and_input(&mut rng, i, 0.95);
        let model = Discretization::new(dt).unwrap();
        let (fx, a, b) = model.f_jacobians(&x, &u);
        assert!((fx - model.f(&x, &u)).amax() <= 1e-15 * (1.0 + fx.amax()));
        let fd = fd_jacobian(
            |x, u| {
                let v = model.f(x, u);
                [v[0], v[1], v[2]]
            },
            &x,
            &u,
            h,
        );
        for (r, fd_row) in fd.iter().enumerate() {
            for (c, &fd_rc) in fd_row.iter().enumerate() {
                let an = if c < 3 { a[(r, c)] } else { b[(r, c - 3)] };
                let err = (an - fd_rc).abs() / (1.0 + an.abs());
                worst_f = worst_f.max(err);
                assert!(
                    err <= 1e-7,
                    "df[{r}][{c}]: {an} vs FD {fd_rc} at {x:?} {u:?}"
                );
            }
        }
        let (g, jg, _) = aux_point_derivatives(dt, &x, &u, false);
        assert!((g - aux_point(dt, &x, &u).unwrap()).amax() <= 1e-15 * (1.0 + g.amax()));
        let fd = fd_jacobian(
            |x, u| {
                let v = aux_point(dt, x, u).unwrap();
                [v[0], v[1]]
            },
            &x,
            &u,
            h,
        );
        for (r, fd_row) in fd.iter().enumerate() {
            for (c, &fd_rc) in fd_row.iter().enumerate() {
                let an = jg[(r, c)];
                let err = (an - fd_rc).abs() / (1.0 + an.abs());
                worst_g = worst_g.max(err);
                assert!(
                    err <= 1e-7,
                    "dg[{r}][{c}]: {an} vs FD {fd_rc} at {x:?} {u:?}"
                );
            }
        }
    }
    println!("Jacobian vs central FD (relative to 1 + |entry|): f {worst_f:e}, g {worst_g:e}");
}

#[test]
fn hessians_of_xi_and_g_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let h = 1e-5;
    let (mut worst_xi, mut worst_g) = (0.0f64, 0.0f64);
    for i in 0..600 {
        let (dt, x, u) = random_point_and_input(&mut rng, i, 0.95);
        let t = if i.is_multiple_of(3) {
            dt
        } else {
            rng.random_range(0.0..dt)
        };
        // xi: Hessians of components 0, 1 by differences of the analytic Jacobian
        let d = xi_derivatives(t, &x, &u, true);
        let d0 = xi_derivatives(t, &x, &u, false);
        assert_eq!(d.value, d0.value);
        assert_eq!(d.jac, d0.jac);
        assert_eq!(d0.hess, [Matrix5::zeros(); 2]);
        let jac_xi = |x: &State, u: &Input| -> [f64; 10] {
            let j: Matrix3x5<f64> = xi_derivatives(t, x, u, false).jac;
            std::array::from_fn(|k| j[(k / 5, k % 5)])
        };
        let fd = fd_jacobian(jac_xi, &x, &u, h);
        for comp in 0..2 {
            for r in 0..5 {
                for (c, &num) in fd[comp * 5 + r].iter().enumerate() {
                    let an = d.hess[comp][(r, c)];
                    let err = (an - num).abs() / (1.0 + an.abs());
                    worst_xi = worst_xi.max(err);
                    assert!(
                        err <= 1e-6,
                        "xi hess[{comp}][{r},{c}]: {an} vs {num} ({x:?} {u:?})"
                    );
                }
            }
            assert!((d.hess[comp] - d.hess[comp].transpose()).amax() <= 1e-14);
        }
        // g
        let (_, _, hg) = aux_point_derivatives(dt, &x, &u, true);
        let jac_g = |x: &State, u: &Input| -> [f64; 10] {
            let j: Matrix2x5<f64> = aux_point_derivatives(dt, x, u, false).1;
            std::array::from_fn(|k| j[(k / 5, k % 5)])
        };
        let fd = fd_jacobian(jac_g, &x, &u, h);
        for comp in 0..2 {
            for r in 0..5 {
                for (c, &num) in fd[comp * 5 + r].iter().enumerate() {
                    let an = hg[comp][(r, c)];
                    let err = (an - num).abs() / (1.0 + an.abs());
                    worst_g = worst_g.max(err);
                    assert!(
                        err <= 1e-6,
                        "g hess[{comp}][{r},{c}]: {an} vs {num} ({x:?} {u:?})"
                    );
                }
            }
        }
    }
    println!("Hessian vs central FD of the Jacobian: xi {worst_xi:e}, g {worst_g:e}");
}

#[test]
fn wheel_speeds_round_trip_and_define_u() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..500 {
        let robot = Robot::new(
            rng.random_range(0.01..1.0),
            rng.random_range(0.01..1.0),
            rng.random_range(0.1..50.0),
        )
        .unwrap();
        let u = Input::new(rng.random_range(-3.0..3.0), rng.random_range(-30.0..30.0));
        let w = robot.wheel_speeds(&u);
        // (2)
        let (d, b) = (robot.wheel_diameter(), robot.track_width());
        assert!((w[0] - (2.0 * u[0] - b * u[1]) / d).abs() <= 1e-12 * (1.0 + w.amax()));
        assert!((w[1] - (2.0 * u[0] + b * u[1]) / d).abs() <= 1e-12 * (1.0 + w.amax()));
        let back = robot.input_from_wheel_speeds(&w);
        assert!(
            (back - u).amax() <= 1e-13 * (1.0 + u.amax()),
            "{u:?} -> {back:?}"
        );
        let w2 = Vector2::new(rng.random_range(-9.0..9.0), rng.random_range(-9.0..9.0));
        let again = robot.wheel_speeds(&robot.input_from_wheel_speeds(&w2));
        assert!((again - w2).amax() <= 1e-13 * (1.0 + w2.amax()));
        // (4): u in U iff both wheels are within omega_max
        let set = InputSet::new(&robot);
        let load = w.amax() / robot.omega_max();
        assert!((set.load(&u) - load).abs() <= 1e-12 * (1.0 + load));
        assert_eq!(
            set.contains(&u, 0.0),
            load <= 1.0 || (load - 1.0).abs() < 1e-12
        );
        if let Some(alpha) = set.boundary_scaling(&u) {
            assert!((set.load(&(u * alpha)) - 1.0).abs() <= 1e-12);
        }
    }
}

#[test]
fn lemma_4_time_scaling() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for i in 0..2000 {
        let x = State::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
        );
        let u = Input::new(
            rng.random_range(-3.0..3.0),
            special_turn_rate(&mut rng, 6.0, i),
        );
        let alpha = rng.random_range(1e-3..4.0);
        let t = rng.random_range(0.0..2.0);
        // (16): xi(t, x, alpha u) = xi(alpha t, x, u)
        let lhs = xi(t, &x, &(u * alpha));
        let rhs = xi(alpha * t, &x, &u);
        assert!(
            (lhs - rhs).amax() <= 1e-13 * (1.0 + lhs.amax()),
            "{lhs:?} vs {rhs:?} for alpha = {alpha}"
        );
    }
}

/// Distance by which `p` lies outside the triangle `(a, b, c)`: the most negative signed
/// distance to an edge (barycentric coordinate times the corresponding height), or, for a
/// degenerate triangle, the distance to its nearest edge segment.
fn outside_triangle(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> f64 {
    let cross = |u: Vector2<f64>, v: Vector2<f64>| u[0] * v[1] - u[1] * v[0];
    let seg = |s: Vector2<f64>, e: Vector2<f64>| {
        let d = e - s;
        let l2 = d.norm_squared();
        let t = if l2 > 0.0 {
            ((p - s).dot(&d) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (s + d * t)).norm()
    };
    let area2 = cross(b - a, c - a);
    let size = (b - a).norm().max((c - a).norm()).max((c - b).norm());
    // below this the triangle is thinner than 1e-14 size (rounding level): treat as segments
    if area2.abs() <= 1e-14 * size * size {
        return seg(a, b).min(seg(b, c)).min(seg(c, a));
    }
    let s = area2.signum();
    let mut worst = f64::NEG_INFINITY;
    for (e0, e1) in [(a, b), (b, c), (c, a)] {
        let d = e1 - e0;
        // signed distance to the edge line, positive inside
        worst = worst.max(-s * cross(d, p - e0) / d.norm());
    }
    worst.max(0.0)
}

#[test]
fn lemma_1_arc_lies_in_the_triangle() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = 0.0f64;
    for i in 0..1500usize {
        let dt = rng.random_range(0.05..2.0);
        let eta = if i.is_multiple_of(10) {
            0.999
        } else {
            rng.random_range(0.5..1.0)
        };
        let x = State::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-7.0..7.0),
        );
        let u1 = if i.is_multiple_of(20) {
            0.0
        } else {
            rng.random_range(-3.0..3.0)
        };
        let u = Input::new(u1, special_turn_rate(&mut rng, eta * PI / dt, i));
        let f = xi(dt, &x, &u);
        let g = aux_point(dt, &x, &u).unwrap();
        let (a, b) = (Vector2::new(x[0], x[1]), Vector2::new(f[0], f[1]));
        let scale = 1.0f64.max(x.amax()).max((g - a).amax());
        for k in 0..=50 {
            let t = dt * k as f64 / 50.0;
            let p = xi(t, &x, &u);
            let out = outside_triangle(Vector2::new(p[0], p[1]), a, b, g);
            worst = worst.max(out / scale);
            assert!(
                out <= 1e-12 * scale,
                "xi({t}) is {out:e} outside the triangle: x={x:?} u={u:?} dt={dt}"
            );
        }
    }
    println!("Lemma 1: worst distance outside the triangle / scale {worst:e}");
}

fn invalid(r: Result<impl std::fmt::Debug, Error>, who: &str) {
    match r {
        Err(Error::InvalidArgument { name, reason }) => {
            assert_eq!(name, who, "{reason}");
            assert!(!reason.is_empty());
        }
        other => panic!("expected InvalidArgument naming `{who}`, got {other:?}"),
    }
}

#[test]
fn constructors_reject_bad_arguments() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -1.0] {
        invalid(Robot::new(bad, 0.1, 5.0), "wheel_diameter");
        invalid(Robot::new(0.1, bad, 5.0), "track_width");
        invalid(Robot::new(0.1, 0.1, bad), "omega_max");
        invalid(Discretization::new(bad), "dt");
        invalid(TurnRateSet::new(0.75, bad), "dt");
    }
    for eta in [0.49, 1.0, 1.5, 0.0, -0.7, f64::NAN, f64::INFINITY] {
        invalid(TurnRateSet::new(eta, 0.5), "eta");
    }
    assert!(TurnRateSet::new(0.5, 0.5).is_ok());
    assert!(TurnRateSet::new(1.0 - 1e-12, 0.5).is_ok());
    invalid(HeadingSet::new(f64::NAN), "target heading");
    // g: outside the domain of tanc, or bad numbers
    let x = State::new(0.0, 0.0, 0.0);
    invalid(aux_point(0.5, &x, &Input::new(1.0, 2.0 * PI)), "u");
    invalid(aux_point(0.0, &x, &Input::new(1.0, 0.0)), "dt");
    invalid(
        aux_point(0.5, &State::new(f64::NAN, 0.0, 0.0), &Input::zeros()),
        "x",
    );
    invalid(aux_point(0.5, &x, &Input::new(f64::INFINITY, 0.0)), "u");
}

#[test]
fn workspace_constructors_reject_bad_polygons() {
    let v = |x: f64, y: f64| Vector2::new(x, y);
    invalid(Workspace::rectangle(1.0, 1.0, 0.0, 1.0), "xmax");
    invalid(Workspace::rectangle(2.0, 1.0, 0.0, 1.0), "xmax");
    invalid(Workspace::rectangle(0.0, 1.0, 3.0, -1.0), "ymax");
    invalid(Workspace::rectangle(f64::NAN, 1.0, 0.0, 1.0), "xmin");
    invalid(Workspace::rectangle(0.0, 1.0, 0.0, f64::INFINITY), "ymax");
    // too few, non-finite, repeated, collinear, non-convex, self-intersecting
    invalid(Workspace::polygon(&[v(0.0, 0.0), v(1.0, 0.0)]), "vertices");
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(1.0, f64::NAN), v(0.0, 1.0)]),
        "vertices",
    );
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(1.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)]),
        "vertices",
    );
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0)]),
        "vertices",
    );
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(1.0, 0.0), v(2.0, 0.0), v(1.0, 1.0)]),
        "vertices",
    );
    invalid(
        Workspace::polygon(&[v(1.0, 1.0), v(1.0, 1.0), v(1.0, 1.0)]),
        "vertices",
    );
    // non-convex (a dart)
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(2.0, 1.0), v(0.0, 2.0), v(0.7, 1.0)]),
        "vertices",
    );
    // self-intersecting: bow tie and pentagram (the pentagram turns the same way everywhere)
    invalid(
        Workspace::polygon(&[v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)]),
        "vertices",
    );
    let star: Vec<Vector2<f64>> = (0..5)
        .map(|k| {
            let a = PI / 2.0 + k as f64 * 4.0 * PI / 5.0;
            v(a.cos(), a.sin())
        })
        .collect();
    invalid(Workspace::polygon(&star), "vertices");
    // both orientations of a convex polygon are fine
    let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
    let ccw = Workspace::polygon(&tri).unwrap();
    let mut rev = tri;
    rev.reverse();
    let cw = Workspace::polygon(&rev).unwrap();
    for p in [v(0.2, 0.2), v(0.6, 0.6), v(-0.1, 0.5)] {
        assert_eq!(ccw.contains(&p, 0.0), cw.contains(&p, 0.0));
    }

    // half-spaces: mismatch, too few, zero normal, non-finite, unbounded, empty, degenerate
    let box_a = [v(1.0, 0.0), v(-1.0, 0.0), v(0.0, 1.0), v(0.0, -1.0)];
    assert!(Workspace::from_halfspaces(&box_a, &[1.0, 1.0, 2.0, 2.0]).is_ok());
    invalid(Workspace::from_halfspaces(&box_a, &[1.0, 1.0, 2.0]), "b");
    invalid(Workspace::from_halfspaces(&box_a[..2], &[1.0, 1.0]), "a");
    invalid(
        Workspace::from_halfspaces(&[v(1.0, 0.0), v(0.0, 0.0), v(0.0, 1.0)], &[1.0, 1.0, 1.0]),
        "a",
    );
    invalid(
        Workspace::from_halfspaces(&box_a, &[1.0, f64::NAN, 2.0, 2.0]),
        "b",
    );
    invalid(
        Workspace::from_halfspaces(
            &[v(1.0, 0.0), v(f64::INFINITY, 0.0), v(0.0, 1.0)],
            &[1.0, 1.0, 1.0],
        ),
        "a",
    );
    // unbounded: a strip, and a wedge
    invalid(
        Workspace::from_halfspaces(&[v(1.0, 0.0), v(-1.0, 0.0), v(1.0, 0.1)], &[1.0, 1.0, 1.0]),
        "a",
    );
    invalid(
        Workspace::from_halfspaces(&[v(1.0, 0.0), v(0.0, 1.0), v(1.0, 1.0)], &[1.0, 1.0, 1.0]),
        "a",
    );
    // empty: x <= -1 and x >= 1
    invalid(
        Workspace::from_halfspaces(&box_a, &[-1.0, -1.0, 2.0, 2.0]),
        "b",
    );
    // degenerate: x <= 0 and x >= 0 (a segment)
    invalid(
        Workspace::from_halfspaces(&box_a, &[0.0, 0.0, 1.0, 1.0]),
        "b",
    );
}

#[test]
fn rollout_applies_f_step_by_step() {
    let model = Discretization::new(0.3).unwrap();
    let x0 = State::new(0.1, 0.2, 0.3);
    let us = [
        Input::new(1.0, 0.5),
        Input::new(-0.5, 0.0),
        Input::new(0.0, -2.0),
    ];
    let xs = model.rollout(&x0, &us);
    assert_eq!(xs.len(), 4);
    assert_eq!(xs[0], x0);
    for k in 0..3 {
        assert_eq!(xs[k + 1], model.f(&xs[k], &us[k]));
    }
    assert_eq!(model.rollout(&x0, &[]), vec![x0]);
}

/// Arbitrary f64 for the kernels: special values, powers of ten, ordinary values.
fn wild() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        3 => -10.0..10.0f64,
        1 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-0.0),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE),
            Just(5e-324),
            Just(1e16),
        ],
        1 => any::<f64>(),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config {
        cases: std::env::var("TMPC_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(64),
        failure_persistence: None,
        ..Default::default()
    })]

    /// The kernels never panic (IEEE arithmetic) and are finite for moderate arguments.
    #[test]
    fn kernels_never_panic_and_are_finite_for_moderate_arguments(
        t in wild(), x in (wild(), wild(), wild()), u in (wild(), wild()), dt in wild(),
    ) {
        let xs = State::new(x.0, x.1, x.2);
        let us = Input::new(u.0, u.1);
        let dv = xi_derivatives(t, &xs, &us, true);
        let s = sinc_d2(t);
        let ta = tanc_d2(t);
        let moderate = [t, x.0, x.1, x.2, u.0, u.1, dt].iter().all(|v| v.is_finite() && v.abs() <= 1e3);
        if moderate {
            proptest::prop_assert!(dv.jac.iter().chain(dv.hess[0].iter()).chain(dv.hess[1].iter())
                .all(|c| c.is_finite()));
            proptest::prop_assert!(s.0.is_finite() && s.1.is_finite() && s.2.is_finite());
            if (0.5 * dt * us[1]).abs() < 1.5 {
                let (gd, gj, _) = aux_point_derivatives(dt, &xs, &us, true);
                proptest::prop_assert!(gd.iter().chain(gj.iter()).all(|c| c.is_finite()));
            }
        }
        if t.is_finite() && t.abs() < 1.5 {
            proptest::prop_assert!(ta.0.is_finite() && ta.1.is_finite() && ta.2.is_finite());
        }
    }
}

#[test]
fn sinc_series_matches_closed_form_at_the_switch() {
    for &a in &[0.49, 0.4999999, -0.4999] {
        let (s, s1, s2) = sinc_d2(a);
        let (sn, cs) = f64::sin_cos(a);
        assert!((s - sn / a).abs() < 1e-15);
        assert!((s1 - (a * cs - sn) / (a * a)).abs() < 1e-14);
        assert!((s2 - ((2.0 - a * a) * sn - 2.0 * a * cs) / (a * a * a)).abs() < 1e-13);
    }
    assert_eq!(sinc_d2(0.0), (1.0, 0.0, -1.0 / 3.0));
}

#[test]
fn sinc_derivatives_match_finite_differences() {
    for &a in &[1e-9, 1e-4, 0.3, 0.5, 0.7, 1.5, 2.9, -1.2] {
        let h = 1e-6;
        let (_, s1, s2) = sinc_d2(a);
        let fd1 = (sinc_d2(a + h).0 - sinc_d2(a - h).0) / (2.0 * h);
        let fd2 = (sinc_d2(a + h).1 - sinc_d2(a - h).1) / (2.0 * h);
        assert!((s1 - fd1).abs() < 1e-9, "a={a}");
        assert!((s2 - fd2).abs() < 1e-9, "a={a}");
        let (_, t1, t2) = tanc_d2(a.clamp(-1.4, 1.4));
        let b = a.clamp(-1.4, 1.4);
        let fd1 = (tanc_d2(b + h).0 - tanc_d2(b - h).0) / (2.0 * h);
        let fd2 = (tanc_d2(b + h).1 - tanc_d2(b - h).1) / (2.0 * h);
        assert!((t1 - fd1).abs() < 1e-7 * (1.0 + t1.abs()), "b={b}");
        assert!((t2 - fd2).abs() < 1e-7 * (1.0 + t2.abs()), "b={b}");
    }
}
