//! The stage cost (8) against adaptive Gauss–Kronrod quadrature of an independently written
//! trajectory, its derivatives against finite differences, and `l_phi − l = β dt ‖u‖_R²`.

use nalgebra::{Matrix2, Matrix3, Matrix5, Vector2, Vector3, Vector5};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use tmpc::{Error, Input, StageCost, StageKind, State};

/// (6) in product form, written independently of the crate (no series): `xi = x + (2 u1
/// sin(t u2/2)/u2) (cos(x3 + t u2/2), sin(x3 + t u2/2), .)`, and (7) for `u2 = 0`.
fn xi_ref(t: f64, z: &[f64; 5]) -> Vector3<f64> {
    let (x1, x2, x3, u1, u2) = (z[0], z[1], z[2], z[3], z[4]);
    if u2 == 0.0 {
        Vector3::new(x1 + t * u1 * x3.cos(), x2 + t * u1 * x3.sin(), x3)
    } else {
        let h = 0.5 * t * u2;
        let chord = 2.0 * u1 * h.sin() / u2;
        Vector3::new(
            x1 + chord * (x3 + h).cos(),
            x2 + chord * (x3 + h).sin(),
            x3 + t * u2,
        )
    }
}

/// Gauss–Kronrod 7/15 nodes (positive half, incl. 0) and weights on [-1, 1].
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// Gauss weights of the 7-point rule, at the Kronrod nodes 1, 3, 5, 7 (odd indices).
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// One G7/K15 panel of a vector integrand: (Kronrod estimate, |Kronrod − Gauss| max-norm).
fn gk15<const K: usize>(f: &impl Fn(f64) -> [f64; K], a: f64, b: f64) -> ([f64; K], f64) {
    let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
    let mut k = [0.0; K];
    let mut g = [0.0; K];
    for i in 0..8 {
        let pts: &[f64] = if i == 7 {
            &[c]
        } else {
            &[c - h * XGK[i], c + h * XGK[i]]
        };
        for &t in pts {
            let v = f(t);
            for j in 0..K {
                k[j] += WGK[i] * v[j];
                if i % 2 == 1 {
                    g[j] += WG[i / 2] * v[j];
                }
            }
        }
    }
    let mut err = 0.0f64;
    for j in 0..K {
        k[j] *= h;
        g[j] *= h;
        err = err.max((k[j] - g[j]).abs());
    }
    (k, err)
}

/// Adaptive Gauss–Kronrod: bisect the panel with the largest error estimate until the total
/// estimate is below `tol` or `max_panels` panels are used (the estimate |K15 − G7| is that of
/// the Gauss rule; the Kronrod value returned is far more accurate, and rounding can keep the
/// estimate above a tolerance near machine precision, hence the panel cap).
fn integrate<const K: usize>(
    f: &impl Fn(f64) -> [f64; K],
    a: f64,
    b: f64,
    tol: f64,
    max_panels: usize,
) -> [f64; K] {
    let (v, e) = gk15(f, a, b);
    let mut panels = vec![(a, b, v, e)];
    while panels.len() < max_panels && panels.iter().map(|p| p.3).sum::<f64>() > tol {
        let (i, _) = panels
            .iter()
            .enumerate()
            .max_by(|p, q| p.1 .3.total_cmp(&q.1 .3))
            .expect("non-empty");
        let (a, b, _, _) = panels.swap_remove(i);
        let m = 0.5 * (a + b);
        let (vl, el) = gk15(f, a, m);
        let (vr, er) = gk15(f, m, b);
        panels.push((a, m, vl, el));
        panels.push((m, b, vr, er));
    }
    std::array::from_fn(|j| panels.iter().map(|p| p.2[j]).sum())
}

fn random_spd3(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a * a.transpose() + Matrix3::identity() * 0.05
}

fn random_spd2(rng: &mut ChaCha8Rng) -> Matrix2<f64> {
    let a = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a * a.transpose() + Matrix2::identity() * 0.05
}

struct Case {
    cost: StageCost,
    x: State,
    u: Input,
}

fn random_case(rng: &mut ChaCha8Rng, i: usize) -> Case {
    let dt = rng.random_range(0.02..2.0);
    let eta = if i.is_multiple_of(7) {
        0.999
    } else {
        rng.random_range(0.5..1.0)
    };
    let bound = eta * PI / dt;
    let q = if i.is_multiple_of(4) {
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2))
    } else {
        random_spd3(rng)
    };
    let r = if i.is_multiple_of(4) {
        Matrix2::from_diagonal(&Vector2::new(1.5, 0.5))
    } else {
        random_spd2(rng)
    };
    let target = State::new(
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        rng.random_range(-3.0..3.0),
    );
    let x = match i % 25 {
        0 => target,
        _ => State::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            target[2] + rng.random_range(-PI..PI),
        ),
    };
    let s = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let u2 = match i % 9 {
        0 => 0.0,
        1 => s * 1e-12,
        2 => s * 1e-7,
        3 => s * bound,
        _ => rng.random_range(-bound..=bound),
    };
    let u1 = match i % 11 {
        0 => rng.random_range(-100.0..100.0),
        1 => 0.0,
        _ => rng.random_range(-3.0..3.0),
    };
    let u = if i.is_multiple_of(50) {
        Input::zeros()
    } else {
        Input::new(u1, u2)
    };
    let beta = rng.random_range(0.1..500.0);
    Case {
        cost: StageCost::new(q, r, dt, beta, target).unwrap(),
        x,
        u,
    }
}

fn z_of(x: &State, u: &Input) -> [f64; 5] {
    [x[0], x[1], x[2], u[0], u[1]]
}

#[test]
fn l_matches_adaptive_quadrature() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut worst = 0.0f64;
    for i in 0..1500 {
        let Case { cost, x, u } = random_case(&mut rng, i);
        let (q, r, dt, target) = (*cost.q(), *cost.r(), cost.dt(), *cost.target());
        let z = z_of(&x, &u);
        let integrand = |t: f64| {
            let e = xi_ref(t, &z) - target;
            [e.dot(&(q * e))]
        };
        // scale for the absolute tolerance: a crude (trapezoidal) size of the integral
        let size = dt * (integrand(0.0)[0] + integrand(0.5 * dt)[0] + integrand(dt)[0]) / 3.0;
        let reference = integrate(&integrand, 0.0, dt, 1e-15 * size, 64)[0] + dt * u.dot(&(r * u));
        let l = cost.l(&x, &u);
        let rel = if reference == 0.0 {
            l.abs()
        } else {
            (l - reference).abs() / reference
        };
        worst = worst.max(rel);
        assert!(
            rel <= 1e-12,
            "l = {l} vs quadrature {reference} (rel {rel:e}) at x={x:?} u={u:?} dt={dt}"
        );
    }
    println!("l vs adaptive Gauss-Kronrod: worst relative error {worst:e}");
}

#[test]
fn derivatives_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut worst_g, mut worst_gn, mut worst_h) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..150 {
        let Case { cost, x, u } = random_case(&mut rng, i);
        let (q, r, dt) = (*cost.q(), *cost.r(), cost.dt());
        for kind in [StageKind::Regular, StageKind::Terminal] {
            let ev = cost.eval(&x, &u, kind, true);
            let ev_gn = cost.eval(&x, &u, kind, false);
            assert_eq!(ev.grad, ev_gn.grad);
            assert_eq!(ev.gauss_newton, ev_gn.gauss_newton);
            assert_eq!(ev_gn.hessian, Matrix5::zeros());
            let v = cost.value(&x, &u, kind);
            assert!((ev.value - v).abs() <= 1e-13 * v.abs().max(1e-300));
            let z0 = z_of(&x, &u);
            let hz = |j: usize| 1e-6 * z0[j].abs().max(1.0);
            let at = |z: &[f64; 5]| (State::new(z[0], z[1], z[2]), Input::new(z[3], z[4]));
            let scale = 1.0 + ev.value.abs();
            // gradient: central differences of the value
            let mut fd_grad = Vector5::zeros();
            let mut fd_hess = Matrix5::zeros();
            for j in 0..5 {
                let (mut zp, mut zm) = (z0, z0);
                zp[j] += hz(j);
                zm[j] -= hz(j);
                let (xp, up) = at(&zp);
                let (xm, um) = at(&zm);
                fd_grad[j] =
                    (cost.value(&xp, &up, kind) - cost.value(&xm, &um, kind)) / (2.0 * hz(j));
                let gp = cost.eval(&xp, &up, kind, false).grad;
                let gm = cost.eval(&xm, &um, kind, false).grad;
                fd_hess.set_column(j, &((gp - gm) / (2.0 * hz(j))));
            }
            let eg = (ev.grad - fd_grad).amax() / (scale + ev.grad.amax());
            let eh = (ev.hessian - fd_hess).amax() / (scale + ev.hessian.amax());
            worst_g = worst_g.max(eg);
            worst_h = worst_h.max(eh);
            assert!(
                eg <= 1e-7,
                "grad {} vs FD {} (x={x:?} u={u:?})",
                ev.grad,
                fd_grad
            );
            assert!(
                eh <= 1e-6,
                "hessian {} vs FD {} (x={x:?} u={u:?})",
                ev.hessian,
                fd_hess
            );
            assert!((ev.hessian - ev.hessian.transpose()).amax() <= 1e-12 * scale);

            // Gauss–Newton: ∫ 2 J^T Q J dt + 2 c R, J by central differences of xi_ref
            let c = match kind {
                StageKind::Regular => dt,
                StageKind::Terminal => (1.0 + cost.beta()) * dt,
            };
            let integrand = |t: f64| -> [f64; 25] {
                let mut jac = nalgebra::Matrix3x5::zeros();
                for j in 0..5 {
                    let (mut zp, mut zm) = (z0, z0);
                    zp[j] += hz(j);
                    zm[j] -= hz(j);
                    jac.set_column(j, &((xi_ref(t, &zp) - xi_ref(t, &zm)) / (2.0 * hz(j))));
                }
                let m = jac.transpose() * q * jac * 2.0;
                std::array::from_fn(|k| m[(k / 5, k % 5)])
            };
            let gn_int = integrate(&integrand, 0.0, dt, 1e-9 * scale, 4);
            let mut gn_ref = Matrix5::from_fn(|a, b| gn_int[a * 5 + b]);
            for a in 0..2 {
                for b in 0..2 {
                    gn_ref[(3 + a, 3 + b)] += 2.0 * c * r[(a, b)];
                }
            }
            let egn = (ev.gauss_newton - gn_ref).amax() / (scale + ev.gauss_newton.amax());
            worst_gn = worst_gn.max(egn);
            assert!(
                egn <= 1e-7,
                "Gauss-Newton {} vs reference {gn_ref} (x={x:?} u={u:?})",
                ev.gauss_newton
            );
            // positive semidefinite
            let min_eig = ev.gauss_newton.symmetric_eigen().eigenvalues.min();
            assert!(min_eig >= -1e-10 * (1.0 + ev.gauss_newton.amax()));
        }
    }
    println!(
        "StageCost::eval vs FD (relative): gradient {worst_g:e}, Gauss-Newton {worst_gn:e}, \
         exact Hessian {worst_h:e}"
    );
}

#[test]
fn l_phi_adds_beta_dt_u_r_u() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for i in 0..400 {
        let Case { cost, x, u } = random_case(&mut rng, i);
        let (l, l_phi) = (cost.l(&x, &u), cost.l_phi(&x, &u));
        let extra = cost.beta() * cost.dt() * u.dot(&(cost.r() * u));
        assert!(
            (l_phi - l - extra).abs() <= 1e-13 * l_phi.max(1e-300),
            "l_phi - l = {} vs beta dt |u|_R^2 = {extra}",
            l_phi - l
        );
        assert_eq!(cost.value(&x, &u, StageKind::Regular), l);
        assert_eq!(cost.value(&x, &u, StageKind::Terminal), l_phi);
        let ev = cost.eval(&x, &u, StageKind::Terminal, false);
        assert!((ev.value - l_phi).abs() <= 1e-13 * l_phi.max(1e-300));
    }
    // at the target with zero input the cost vanishes
    let target = State::new(0.3, -0.2, 1.0);
    let cost = StageCost::new(Matrix3::identity(), Matrix2::identity(), 0.5, 10.0, target).unwrap();
    assert_eq!(cost.l(&target, &Input::zeros()), 0.0);
    assert_eq!(cost.l_phi(&target, &Input::zeros()), 0.0);
}

/// At rest (zero input, the shortcut of `StageCost::value` that skips the model at the
/// quadrature nodes) the cost is `dt (x - x*)^T Q (x - x*)`, the integral of a constant, for
/// both stage kinds, and it is the limit of the general path: an input of 1e-200 (the nodes'
/// model evaluations) gives the same value to rounding, as do the derivative evaluation's.
#[test]
fn the_cost_at_rest_is_dt_times_the_weighted_offset() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for i in 0..300 {
        let Case { cost, x, .. } = random_case(&mut rng, i);
        let e = x - cost.target();
        let closed = cost.dt() * e.dot(&(cost.q() * e));
        let tol = 1e-14 * closed.max(1e-300);
        for kind in [StageKind::Regular, StageKind::Terminal] {
            let rest = cost.value(&x, &Input::zeros(), kind);
            assert!((rest - closed).abs() <= tol, "{rest} vs dt e'Qe = {closed}");
            let near = cost.value(&x, &Input::new(1e-200, -1e-200), kind);
            assert!((rest - near).abs() <= tol, "{rest} vs {near} at u = 1e-200");
            let ev = cost.eval(&x, &Input::zeros(), kind, true).value;
            assert!((rest - ev).abs() <= tol, "{rest} vs eval {ev}");
        }
    }
}

#[test]
fn constructor_rejects_bad_arguments() {
    let (q, r, t) = (Matrix3::identity(), Matrix2::identity(), State::zeros());
    let name = |res: tmpc::Result<StageCost>| match res {
        Err(Error::InvalidArgument { name, .. }) => name,
        other => panic!("expected InvalidArgument, got {other:?}"),
    };
    let q_semi = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    assert_eq!(name(StageCost::new(q_semi, r, 0.5, 1.0, t)), "Q");
    let q_nonsym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    assert_eq!(name(StageCost::new(q_nonsym, r, 0.5, 1.0, t)), "Q");
    assert_eq!(name(StageCost::new(q, -r, 0.5, 1.0, t)), "R");
    let r_nan = Matrix2::new(f64::NAN, 0.0, 0.0, 1.0);
    assert_eq!(name(StageCost::new(q, r_nan, 0.5, 1.0, t)), "R");
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(name(StageCost::new(q, r, bad, 1.0, t)), "dt");
        assert_eq!(name(StageCost::new(q, r, 0.5, bad, t)), "beta");
    }
    let t_nan = State::new(0.0, f64::NAN, 0.0);
    assert_eq!(name(StageCost::new(q, r, 0.5, 1.0, t_nan)), "target");
}
