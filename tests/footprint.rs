//! The robot's footprint: `Workspace::shrink` (C ⊖ disk) against brute force, and closed loops
//! of robots with a footprint radius whose disk is checked densely against the room C.

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use tmpc::{
    simulate, xi, Controller, ControllerSettings, Error, Ocp, OcpSpec, Robot, State, Workspace,
};

type P = Vector2<f64>;

/// Distance of `p` to the segment `[a, b]`.
fn segment_distance(p: &P, a: &P, b: &P) -> f64 {
    let e = b - a;
    let t = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    (p - (a + e * t)).norm()
}

/// Whether `p` lies in the convex polygon with counter-clockwise `vertices` (cross products of
/// the edges, not the half-planes of the workspace), and its distance to the boundary.
fn inside_and_clearance(vertices: &[P], p: &P) -> (bool, f64) {
    let n = vertices.len();
    let mut inside = true;
    let mut clearance = f64::INFINITY;
    for i in 0..n {
        let (a, b) = (vertices[i], vertices[(i + 1) % n]);
        let e = b - a;
        let w = p - a;
        if e[0] * w[1] - e[1] * w[0] < 0.0 {
            inside = false;
        }
        clearance = clearance.min(segment_distance(p, &a, &b));
    }
    (inside, clearance)
}

/// A random convex polygon: `n` points on an ellipse at sorted random angles, rotated and moved.
fn random_polygon(rng: &mut ChaCha8Rng, n: usize) -> Workspace {
    loop {
        let mut ang: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..2.0 * PI)).collect();
        ang.sort_by(f64::total_cmp);
        let (ax, ay) = (rng.random_range(0.5..4.0), rng.random_range(0.2..4.0));
        let rot = rng.random_range(0.0..PI);
        let c = P::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let v: Vec<P> = ang
            .iter()
            .map(|t| {
                let q = P::new(ax * t.cos(), ay * t.sin());
                c + P::new(
                    rot.cos() * q[0] - rot.sin() * q[1],
                    rot.sin() * q[0] + rot.cos() * q[1],
                )
            })
            .collect();
        // well-shaped enough that the grid estimate of the inradius is meaningful
        if let Ok(w) = Workspace::polygon(&v) {
            if inradius_estimate(&w) >= 0.1 {
                return w;
            }
        }
    }
}

/// Largest clearance over a grid of the bounding box: a lower bound of the inradius.
fn inradius_estimate(c: &Workspace) -> f64 {
    let (mut lo, mut hi) = (c.vertices()[0], c.vertices()[0]);
    for v in c.vertices() {
        lo = lo.inf(v);
        hi = hi.sup(v);
    }
    let mut best: f64 = 0.0;
    for i in 0..=100 {
        for j in 0..=100 {
            let p = P::new(
                lo[0] + (hi[0] - lo[0]) * i as f64 / 100.0,
                lo[1] + (hi[1] - lo[1]) * j as f64 / 100.0,
            );
            let (inside, d) = inside_and_clearance(c.vertices(), &p);
            if inside {
                best = best.max(d);
            }
        }
    }
    best
}

/// `p ∈ C ⊖ disk` by brute force: `p ∈ C` and `samples` points of the circle of radius `r`
/// around `p` lie in C.
fn circle_fits(c: &Workspace, p: &P, r: f64, samples: usize) -> bool {
    inside_and_clearance(c.vertices(), p).0
        && (0..samples).all(|k| {
            let t = 2.0 * PI * k as f64 / samples as f64;
            inside_and_clearance(c.vertices(), &(p + P::new(r * t.cos(), r * t.sin()))).0
        })
}

#[test]
fn shrink_matches_the_sampled_circle_and_the_boundary_distance() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let samples = 720;
    let mut checked = 0;
    let (mut inside, mut outside) = (0, 0);
    for case in 0..40 {
        let c = random_polygon(&mut rng, 3 + case % 9);
        let rho = inradius_estimate(&c);
        let r = rng.random_range(0.05..0.95) * rho;
        let s = c.shrink(r).unwrap();
        // a sampled circle misses the true circle by at most r (1 - cos(pi / samples))
        let margin = r * (1.0 - (PI / samples as f64).cos()) + 1e-9;
        let (mut lo, mut hi) = (c.vertices()[0], c.vertices()[0]);
        for v in c.vertices() {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        for _ in 0..300 {
            let p = P::new(
                rng.random_range(lo[0]..hi[0]),
                rng.random_range(lo[1]..hi[1]),
            );
            let m = s.max_constraint(&p);
            if m.abs() <= 2.0 * margin {
                continue;
            }
            let want = m < 0.0;
            assert_eq!(
                circle_fits(&c, &p, r, samples),
                want,
                "case {case}, p {p:?}"
            );
            // exact: inside C with distance >= r to the boundary of C
            let (ins, d) = inside_and_clearance(c.vertices(), &p);
            assert_eq!(ins && d >= r, want, "case {case}, p {p:?}, d {d}, r {r}");
            checked += 1;
            if want {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        // every vertex of C ⊖ disk is at distance r from the boundary of C, inside C
        for v in s.vertices() {
            let (ins, d) = inside_and_clearance(c.vertices(), v);
            assert!(
                ins && (d - r).abs() <= 1e-9,
                "case {case}: vertex {v:?}, d {d}, r {r}"
            );
        }
    }
    assert!(
        checked > 8000 && inside > 1000 && outside > 1000,
        "{checked} {inside} {outside}"
    );
}

/// The vertices of `shrink` agree with the O(n^3) vertex search of `from_halfspaces` on the
/// shifted half-planes (an independent algorithm), vertex counts included.
#[test]
fn shrink_agrees_with_the_vertex_search_of_from_halfspaces() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut removed = 0;
    for case in 0..60 {
        let c = random_polygon(&mut rng, 3 + case % 14);
        let rho = inradius_estimate(&c);
        let r = rng.random_range(0.05..0.9) * rho;
        let s = c.shrink(r).unwrap();
        let b: Vec<f64> = c.offsets().iter().map(|b| b - r).collect();
        let h = Workspace::from_halfspaces(c.normals(), &b).unwrap();
        assert_eq!(s.len(), h.len(), "case {case}");
        assert_eq!(s.vertices().len(), s.len());
        removed += c.len() - s.len();
        for v in h.vertices() {
            let d = s
                .vertices()
                .iter()
                .map(|w| (w - v).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 1e-9, "case {case}: vertex {v:?} missing ({d})");
        }
        // the remaining sides keep C's normals exactly, with offsets b_i - r
        for (a, o) in s.normals().iter().zip(s.offsets()) {
            let i = c
                .normals()
                .iter()
                .position(|n| n == a)
                .expect("a normal of C");
            assert_eq!(*o, c.offsets()[i] - r);
        }
    }
    assert!(removed > 0, "no case removed a side");
}

#[test]
fn shrink_of_a_box_and_a_triangle() {
    let c = Workspace::rectangle(-2.0, 3.0, -1.0, 1.5).unwrap();
    let s = c.shrink(0.5).unwrap();
    let want = Workspace::rectangle(-1.5, 2.5, -0.5, 1.0).unwrap();
    assert_eq!(s.len(), 4);
    for (a, b) in s.vertices().iter().zip(want.vertices()) {
        assert!((a - b).norm() <= 1e-15, "{a:?} {b:?}");
    }
    // the box's inradius is 1.25: at it only a segment is left, beyond it nothing
    for r in [1.25, 1.3, 10.0] {
        match c.shrink(r) {
            Err(Error::InvalidArgument {
                name: "distance", ..
            }) => {}
            other => panic!("radius {r}: {other:?}"),
        }
    }
    assert!(c.shrink(1.25 - 1e-6).is_ok());

    // a triangle shrinks to a similar triangle around its incenter, scaled by (rho - r) / rho
    let (a, b, cc) = (P::new(0.0, 0.0), P::new(4.0, 0.0), P::new(1.0, 3.0));
    let t = Workspace::polygon(&[a, b, cc]).unwrap();
    let (la, lb, lc) = ((b - cc).norm(), (cc - a).norm(), (a - b).norm());
    let incenter = (a * la + b * lb + cc * lc) / (la + lb + lc);
    let area = 0.5 * ((b - a)[0] * (cc - a)[1] - (b - a)[1] * (cc - a)[0]);
    let rho = 2.0 * area / (la + lb + lc);
    for frac in [0.1, 0.5, 0.9, 0.999] {
        let r = frac * rho;
        let s = t.shrink(r).unwrap();
        assert_eq!(s.len(), 3);
        for (v, w) in s.vertices().iter().zip(t.vertices()) {
            let want = incenter + (w - incenter) * ((rho - r) / rho);
            assert!((v - want).norm() <= 1e-12, "{v:?} {want:?}");
        }
    }
    assert!(t.shrink(rho * (1.0 + 1e-9)).is_err());
}

/// A box with chamfered corners: the chamfers (45°) shrink by `2 r tan(22.5°)` and vanish at
/// `r = c sqrt(2) / (2 tan(22.5°))`; beyond it the shrunk set is the shrunk box (4 sides).
#[test]
fn chamfers_vanish_at_the_predicted_radius() {
    let (w, h, ch) = (4.0, 3.0, 0.2);
    let v: Vec<P> = [
        (ch, 0.0),
        (w - ch, 0.0),
        (w, ch),
        (w, h - ch),
        (w - ch, h),
        (ch, h),
        (0.0, h - ch),
        (0.0, ch),
    ]
    .iter()
    .map(|&(x, y)| P::new(x, y))
    .collect();
    let c = Workspace::polygon(&v).unwrap();
    let vanish = ch * 2f64.sqrt() / (2.0 * (PI / 8.0).tan());
    assert_eq!(c.shrink(0.99 * vanish).unwrap().len(), 8);
    for r in [1.01 * vanish, 0.5, 1.4] {
        let s = c.shrink(r).unwrap();
        assert_eq!(s.len(), 4, "r = {r}");
        let want = Workspace::rectangle(r, w - r, r, h - r).unwrap();
        for (a, b) in s.vertices().iter().zip(want.vertices()) {
            assert!((a - b).norm() <= 1e-12, "{a:?} {b:?}");
        }
    }
    // a thin sliver: two long sides 0.02 apart, short caps
    let thin = Workspace::polygon(&[
        P::new(0.0, 0.0),
        P::new(10.0, 0.0),
        P::new(10.2, 0.01),
        P::new(10.0, 0.02),
        P::new(0.0, 0.02),
        P::new(-0.2, 0.01),
    ])
    .unwrap();
    let s = thin.shrink(0.005).unwrap();
    assert_eq!(s.len(), 6);
    assert!(s.contains(&P::new(5.0, 0.01), 0.0) && !s.contains(&P::new(5.0, 0.004), 0.0));
    assert!(thin.shrink(0.01).is_err() && thin.shrink(0.02).is_err());
}

#[test]
fn shrink_composes_and_zero_is_the_identity() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..30 {
        let c = random_polygon(&mut rng, 7);
        let rho = inradius_estimate(&c);
        let (a, b) = (0.3 * rho, 0.4 * rho);
        // (C ⊖ B_a) ⊖ B_b = C ⊖ B_{a+b}
        let s1 = c.shrink(a).unwrap().shrink(b).unwrap();
        let s2 = c.shrink(a + b).unwrap();
        assert_eq!(s1.len(), s2.len());
        for (p, q) in s1.vertices().iter().zip(s2.vertices()) {
            assert!((p - q).norm() <= 1e-9);
        }
        assert_eq!(c.shrink(0.0).unwrap(), c);
        assert_eq!(c.shrink(-0.0).unwrap(), c);
    }
    let c = Workspace::rectangle(0.0, 1.0, 0.0, 1.0).unwrap();
    for bad in [-1e-3, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        match c.shrink(bad) {
            Err(Error::InvalidArgument {
                name: "distance", ..
            }) => {}
            other => panic!("{bad}: {other:?}"),
        }
    }
}

#[test]
fn robot_radius_is_validated_and_kept() {
    let r = Robot::new(0.15, 0.3, 8.0).unwrap();
    assert_eq!(r.radius(), 0.0);
    let f = r.with_radius(0.2).unwrap();
    assert_eq!(f.radius(), 0.2);
    assert_eq!(f.wheel_diameter(), 0.15);
    assert_ne!(f, r);
    assert_eq!(r.with_radius(0.0).unwrap(), r);
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        match r.with_radius(bad) {
            Err(Error::InvalidArgument { name: "radius", .. }) => {}
            other => panic!("{bad}: {other:?}"),
        }
    }
}

/// The pentagon setup with a footprint of radius `radius` and target `target`.
fn pentagon_spec(radius: f64, target: State, horizon: usize) -> OcpSpec {
    let mut spec = OcpSpec::pentagon(horizon);
    spec.robot = spec.robot.with_radius(radius).unwrap();
    spec.target = target;
    spec
}

/// Largest reach of the footprint disk out of C along a loop, sampled 256 times per step by
/// this test's own sampling, with distances to C's boundary segments (from its vertices).
fn dense_disk_violation(c: &Workspace, radius: f64, cl: &tmpc::ClosedLoop, dt: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for (x, u) in cl.states.iter().zip(&cl.inputs) {
        for i in 0..=256 {
            let p = xi(dt * i as f64 / 256.0, x, u).xy();
            let (inside, d) = inside_and_clearance(c.vertices(), &p);
            let reach = if inside { radius - d } else { radius + d };
            worst = worst.max(reach);
        }
    }
    worst
}

#[test]
fn ocp_rejects_footprints_that_do_not_fit() {
    // the pentagon's inradius is below 1.6 m
    match Ocp::new(pentagon_spec(1.6, State::new(-1.0, 0.5, 0.0), 3)) {
        Err(Error::InvalidArgument {
            name: "radius",
            reason,
        }) => {
            assert!(reason.contains("footprint"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    // target whose disk leaves C: 0.1 m from the edge x1 = -3 with radius 0.3
    match Ocp::new(pentagon_spec(0.3, State::new(-2.9, 0.0, 0.0), 3)) {
        Err(Error::OutsideSet {
            name: "target",
            set,
            ..
        }) => assert!(set.contains("⊖"), "{set}"),
        other => panic!("{other:?}"),
    }
    // a start whose disk leaves C
    let mut c = Controller::new(
        pentagon_spec(0.3, State::new(0.5, 0.5, PI / 4.0), 3),
        ControllerSettings::default(),
    )
    .unwrap();
    match c.step(&State::new(-2.9, 0.0, 0.0)) {
        Err(Error::OutsideSet { name: "x", set, .. }) => assert!(set.contains("⊖"), "{set}"),
        other => panic!("{other:?}"),
    }
    // the point robot accepts it, and the same controller with radius 0 is the old one
    let spec0 = pentagon_spec(0.0, State::new(0.5, 0.5, PI / 4.0), 3);
    let ocp0 = Ocp::new(spec0.clone()).unwrap();
    assert_eq!(ocp0.workspace(), &spec0.workspace);
    assert_eq!(spec0, OcpSpec::pentagon(3));
    let mut c0 = Controller::new(spec0, ControllerSettings::default()).unwrap();
    assert!(c0.step(&State::new(-2.9, 0.0, 0.0)).is_ok());
}

/// Closed loops of the pentagon robot with a 0.25 m footprint: a target whose disk touches an
/// edge of C (the target on the boundary of C ⊖ disk), one whose disk touches two edges (a
/// vertex of C ⊖ disk), and an interior one, from starts whose disks touch walls too. The disk
/// is checked densely against C by this test's own distances, and by `max_violation`.
#[test]
fn closed_loops_keep_the_disk_inside_c() {
    let radius = 0.25;
    let room = OcpSpec::pentagon(3).workspace;
    let shrunk = room.shrink(radius).unwrap();
    let sv = shrunk.vertices();
    // on the edge x1 = -3 + r (the shrunk left edge), between its vertices
    let edge_target = {
        let (a, b) = (sv[sv.len() - 1], sv[0]);
        let m = (a + b) * 0.5;
        assert!((m[0] - (-3.0 + radius)).abs() <= 1e-12, "{m:?}");
        State::new(m[0], m[1], 0.5)
    };
    let vertex_target = State::new(sv[1][0], sv[1][1], 1.0);
    let inner_target = State::new(0.5, 0.5, PI / 4.0);
    let starts = [
        State::new(-3.0 + radius, 1.0, PI),
        State::new(0.0, -1.0 + radius, -PI / 2.0),
        State::new(0.9, 0.6, 2.0),
    ];
    let dt = OcpSpec::pentagon(3).dt;
    let mut touched = 0;
    for (name, target) in [
        ("edge", edge_target),
        ("vertex", vertex_target),
        ("inner", inner_target),
    ] {
        let spec = pentagon_spec(radius, target, 3);
        let mut ctrl = Controller::new(spec, ControllerSettings::default()).unwrap();
        for x0 in &starts {
            let cl = simulate(&mut ctrl, x0, 60).unwrap();
            let dense = dense_disk_violation(&room, radius, &cl, dt);
            assert!(dense <= 1e-8, "{name} from {x0:?}: disk {dense:e} out of C");
            assert!(cl.max_violation <= 1e-8, "{name}: {:e}", cl.max_violation);
            let last = cl.states.last().unwrap();
            assert!(
                (last - target).amax() <= 1e-3,
                "{name} from {x0:?}: ends at {last:?}"
            );
            // the disk at the target touches C's boundary (edge and vertex cases)
            let (_, d) = inside_and_clearance(room.vertices(), &last.xy());
            if (d - radius).abs() <= 1e-6 {
                touched += 1;
            }
        }
    }
    assert_eq!(touched, 6, "the edge and vertex targets' disks touch C");
}

/// The dense check has teeth: the point robot's loop to a target on C's edge passes its own
/// check but its 0.25 m disk reaches out of C, which the footprint check reports.
#[test]
fn the_point_robots_loop_fails_the_disk_check() {
    let target = State::new(-3.0, 0.0, 0.0);
    let spec = pentagon_spec(0.0, target, 3);
    let dt = spec.dt;
    let room = spec.workspace.clone();
    let mut ctrl = Controller::new(spec, ControllerSettings::default()).unwrap();
    let cl = simulate(&mut ctrl, &State::new(0.5, 0.5, 0.0), 40).unwrap();
    assert!(cl.max_violation <= 1e-8);
    let dense = dense_disk_violation(&room, 0.25, &cl, dt);
    assert!(dense >= 0.24, "{dense}");
}

/// q/r of (21) computed here: r by dense sampling of the boundary of U (the diamond
/// `2|u1| + b|u2| = d omega_max`), q over the vertices of `x_set` with heading errors ±pi.
fn independent_q_over_r(spec: &OcpSpec, x_set: &Workspace) -> f64 {
    let rob = spec.robot;
    let lim = rob.wheel_diameter() * rob.omega_max();
    let c = [
        P::new(0.5 * lim, 0.0),
        P::new(0.0, lim / rob.track_width()),
        P::new(-0.5 * lim, 0.0),
        P::new(0.0, -lim / rob.track_width()),
    ];
    let mut r_min = f64::INFINITY;
    let samples = 200_000;
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        for s in 0..=samples {
            let u = a + (b - a) * (s as f64 / samples as f64);
            r_min = r_min.min(u.dot(&(spec.r * u)));
        }
    }
    let mut q_max: f64 = 0.0;
    for v in x_set.vertices() {
        for h in [-PI, PI] {
            let e = nalgebra::Vector3::new(v[0] - spec.target[0], v[1] - spec.target[1], h);
            q_max = q_max.max(e.dot(&(spec.q * e)));
        }
    }
    q_max / r_min
}

#[test]
fn auto_beta_is_just_above_an_independent_q_over_r() {
    let paper = OcpSpec::paper(1);
    let mut foot = pentagon_spec(0.3, State::new(0.5, 0.5, PI / 4.0), 3);
    foot.beta = 1e-3;
    for spec in [paper, OcpSpec::pentagon(3), foot] {
        let x_set = spec.workspace.shrink(spec.robot.radius()).unwrap();
        let qr = independent_q_over_r(&spec, &x_set);
        let beta = tmpc::auto_beta(&spec).unwrap();
        assert!(
            (beta / (1.01 * qr) - 1.0).abs() <= 1e-8,
            "{beta} vs 1.01 * {qr}"
        );
        let with = spec.clone().with_auto_beta().unwrap();
        assert_eq!(with.beta, beta);
        let ctrl = Controller::new(with, ControllerSettings::default()).unwrap();
        assert!(ctrl.constants().beta_satisfies_theorem(beta));
        assert!(!ctrl.constants().beta_satisfies_theorem(0.99 * qr));
    }
}

/// Near and beyond the inradius: `shrink` either succeeds with vertices at distance r from the
/// boundary of C, or fails naming `distance`, and then no grid point of C has a clearance
/// above r: the disk does not fit. Never a panic.
#[test]
fn shrink_fails_exactly_when_the_disk_does_not_fit() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut ok, mut err) = (0, 0);
    for case in 0..60 {
        let c = random_polygon(&mut rng, 3 + case % 10);
        let rho = inradius_estimate(&c);
        let r = rng.random_range(0.8..1.5) * rho;
        match c.shrink(r) {
            Ok(s) => {
                ok += 1;
                for v in s.vertices() {
                    let (ins, d) = inside_and_clearance(c.vertices(), v);
                    assert!(ins && (d - r).abs() <= 1e-9, "case {case}");
                }
            }
            Err(Error::InvalidArgument {
                name: "distance", ..
            }) => {
                err += 1;
                // no grid point of C has clearance above r: the disk does not fit anywhere
                assert!(rho <= r + 1e-9, "case {case}: a disk of {rho} fits, r {r}");
            }
            Err(other) => panic!("case {case}: {other:?}"),
        }
    }
    assert!(ok > 5 && err > 5, "{ok} {err}");
}

/// Link 5 of the tolerance chain with a footprint: a measured state whose disk reaches at
/// most `state_tolerance` out of C is projected onto C ⊖ disk (the plan's start then has its
/// disk inside C); further out it is an error naming `x`.
#[test]
fn slightly_outside_states_are_projected_onto_the_shrunk_set() {
    let radius = 0.25;
    let spec = pentagon_spec(radius, State::new(0.5, 0.5, PI / 4.0), 3);
    let room = spec.workspace.clone();
    let mut ctrl = Controller::new(spec, ControllerSettings::default()).unwrap();
    // 1e-7 m beyond the shrunk left edge x1 = -3 + r: the disk pokes 1e-7 m out of C
    let x = State::new(-3.0 + radius - 1e-7, 0.2, 0.0);
    let rep = ctrl.step_report(&x).unwrap();
    assert!(
        rep.projection > 0.0 && rep.projection <= 1.1e-7,
        "{}",
        rep.projection
    );
    let (u, xs) = ctrl.plan().unwrap();
    let (_, d) = inside_and_clearance(room.vertices(), &xs[0].xy());
    assert!(d >= radius - 1e-12, "planned start clearance {d}");
    assert!(ctrl.ocp().input_set().contains(&u[0], tmpc::SET_TOL));
    ctrl.reset();
    match ctrl.step(&State::new(-3.0 + radius - 1e-5, 0.2, 0.0)) {
        Err(Error::OutsideSet {
            name: "x", reason, ..
        }) => {
            assert!(reason.contains("state_tolerance"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
}
