//! The navigator (parking among static obstacles): map validation, the cover (convex cells in
//! the free space that cover it, overlaps along the route), and closed loops on three maps with
//! a dense footprint check independent of the controller's set tests (geo distances).
#![cfg(feature = "navigation")]

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use tmpc::{
    simulate_navigator, xi, Error, Map, Navigator, NavigatorSettings, NavigatorSpec, Robot, State,
};

type V2 = Vector2<f64>;

fn v(p: &[(f64, f64)]) -> Vec<V2> {
    p.iter().map(|&(x, y)| V2::new(x, y)).collect()
}

/// The three maps of the study: (name, room, obstacles, target).
fn maps() -> Vec<(&'static str, Map, State)> {
    let l_room = Map::new(
        &v(&[
            (0.0, 0.0),
            (4.0, 0.0),
            (4.0, 1.5),
            (1.5, 1.5),
            (1.5, 4.0),
            (0.0, 4.0),
        ]),
        &[],
    )
    .unwrap();
    let obstacles = Map::new(
        &v(&[(0.0, 0.0), (5.0, 0.0), (5.0, 4.0), (0.0, 4.0)]),
        &[
            v(&[(1.0, 1.0), (1.6, 1.0), (1.6, 1.6), (1.0, 1.6)]),
            v(&[(3.0, 0.6), (3.8, 0.8), (3.3, 1.5)]),
            v(&[(1.2, 2.5), (2.8, 2.5), (2.8, 2.9), (1.2, 2.9)]),
            v(&[(3.6, 2.2), (4.2, 2.4), (4.1, 3.0), (3.6, 3.1), (3.3, 2.6)]),
        ],
    )
    .unwrap();
    let corridor = Map::new(
        &v(&[
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 0.8),
            (5.0, 0.8),
            (5.0, 0.2),
            (5.6, 0.2),
            (5.6, 1.3),
            (2.0, 1.3),
            (2.0, 2.0),
            (0.0, 2.0),
        ]),
        &[],
    )
    .unwrap();
    vec![
        ("L-shaped room", l_room, State::new(0.75, 3.3, 0.5 * PI)),
        (
            "room with 4 obstacles",
            obstacles,
            State::new(4.4, 3.5, 0.0),
        ),
        (
            "corridor with a parking bay",
            corridor,
            State::new(5.3, 0.45, -0.5 * PI),
        ),
    ]
}

fn spec(target: State, radius: f64) -> NavigatorSpec {
    NavigatorSpec {
        robot: Robot::new(0.1, 0.1, 5.0).unwrap(),
        radius,
        target,
        dt: 0.5,
        horizon: 1,
        eta: 0.75,
        q: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.2)),
        r: Matrix2::from_diagonal(&V2::new(1.5, 0.5)),
        beta: 10.0,
    }
}

const RADIUS: f64 = 0.1;

/// A random point of the bounding box of a polygon.
fn random_in_box(rng: &mut ChaCha8Rng, pts: &[V2]) -> V2 {
    let (mut lo, mut hi) = (pts[0], pts[0]);
    for p in pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    V2::new(
        rng.random_range(lo[0]..hi[0]),
        rng.random_range(lo[1]..hi[1]),
    )
}

/// Turn of three points (positive: left).
fn cross(a: V2, b: V2, c: V2) -> f64 {
    let (e1, e2) = (b - a, c - b);
    e1[0] * e2[1] - e1[1] * e2[0]
}

#[test]
fn cells_are_convex_free_and_cover_the_free_space() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (name, map, target) in maps() {
        let nav = Navigator::new(
            spec(target, RADIUS),
            map.clone(),
            NavigatorSettings::default(),
        )
        .unwrap();
        let cover = nav.cover();
        assert!(cover.cells().len() >= cover.overlaps().len().min(1));
        for (k, c) in cover.cells().iter().enumerate() {
            for poly in [c.polygon.vertices(), c.shrunk.vertices()] {
                let n = poly.len();
                for i in 0..n {
                    assert!(
                        cross(poly[i], poly[(i + 1) % n], poly[(i + 2) % n]) > 0.0,
                        "{name}: cell {k} not strictly convex"
                    );
                }
            }
            // points of the cell are free; points of the shrunk cell have clearance >= r
            // (geo distances, independent of the half-space tests)
            let mut hits = 0;
            while hits < 200 {
                let p = random_in_box(&mut rng, c.polygon.vertices());
                if c.polygon.contains(&p, 0.0) {
                    assert!(
                        map.is_free(&p),
                        "{name}: cell {k} leaves the free space at {p:?}"
                    );
                    hits += 1;
                }
                if c.shrunk.contains(&p, 0.0) {
                    let cl = map.clearance(&p);
                    assert!(
                        cl >= RADIUS - 1e-9,
                        "{name}: shrunk cell {k}: clearance {cl}"
                    );
                    // the disk about p lies in the cell itself
                    assert!(
                        c.polygon.max_constraint(&p) <= -RADIUS + 1e-9,
                        "{name}: {k}"
                    );
                }
                // the shrunk cell is all of cell ⊖ disk: a point of the cell at distance >= r
                // from its sides is in it (redundant sides were dropped, none too many)
                if c.polygon.max_constraint(&p) <= -RADIUS - 1e-9 {
                    assert!(
                        c.shrunk.contains(&p, 1e-9),
                        "{name}: shrunk cell {k} misses {p:?}"
                    );
                }
            }
        }
        // the union of the cells is the free space (random points)
        let mut free = 0;
        let mut covered_clear = 0;
        let mut clear = 0;
        while free < 3000 {
            let p = random_in_box(&mut rng, map.room());
            if !map.is_free(&p) {
                continue;
            }
            free += 1;
            assert!(
                cover.cells().iter().any(|c| c.polygon.contains(&p, 1e-9)),
                "{name}: free point {p:?} in no cell"
            );
            if map.clearance(&p) >= RADIUS {
                clear += 1;
                if !cover.cells_containing(&p, 0.0).is_empty() {
                    covered_clear += 1;
                }
            }
        }
        let frac = covered_clear as f64 / clear as f64;
        eprintln!(
            "{name}: shrunk cells cover {:.1} % of the footprint-free space",
            100.0 * frac
        );
        assert!(frac > 0.99, "{name}: shrunk cells cover only {frac}");
        // overlaps: the waypoint lies at depth `depth` in both shrunk cells
        for o in cover.overlaps() {
            assert!(o.depth >= NavigatorSettings::default().min_overlap);
            for c in [o.cells.0, o.cells.1] {
                let m = cover.cells()[c].shrunk.max_constraint(&o.waypoint);
                assert!(
                    m <= -o.depth + 1e-9,
                    "{name}: waypoint depth {m} vs {}",
                    o.depth
                );
            }
        }
    }
}

#[test]
fn chebyshev_waypoints_are_the_deepest_points_of_the_overlaps() {
    // brute force on a grid: no point of the overlap is deeper than the waypoint
    for (name, map, target) in maps() {
        let nav = Navigator::new(spec(target, RADIUS), map, NavigatorSettings::default()).unwrap();
        let cover = nav.cover();
        for o in cover.overlaps().iter().take(8) {
            let (a, b) = (
                &cover.cells()[o.cells.0].shrunk,
                &cover.cells()[o.cells.1].shrunk,
            );
            let depth = |p: &V2| -(a.max_constraint(p).max(b.max_constraint(p)));
            let (mut lo, mut hi) = (a.vertices()[0], a.vertices()[0]);
            for p in a.vertices() {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            let mut best = f64::NEG_INFINITY;
            for i in 0..=200 {
                for j in 0..=200 {
                    let p = V2::new(
                        lo[0] + (hi[0] - lo[0]) * i as f64 / 200.0,
                        lo[1] + (hi[1] - lo[1]) * j as f64 / 200.0,
                    );
                    best = best.max(depth(&p));
                }
            }
            assert!((depth(&o.waypoint) - o.depth).abs() <= 1e-9, "{name}");
            assert!(
                best <= o.depth + 1e-9,
                "{name}: grid point deeper {best} > {}",
                o.depth
            );
            let cell = (hi - lo).amax() / 200.0;
            assert!(best >= o.depth - cell, "{name}: grid {best} vs {}", o.depth);
        }
    }
}

#[test]
fn routes_chain_overlapping_cells() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (name, map, target) in maps() {
        let nav = Navigator::new(
            spec(target, RADIUS),
            map.clone(),
            NavigatorSettings::default(),
        )
        .unwrap();
        let cover = nav.cover();
        let mut n = 0;
        while n < 50 {
            let p = random_in_box(&mut rng, map.room());
            if cover.cells_containing(&p, 0.0).is_empty() {
                continue;
            }
            n += 1;
            let r = cover.route("x", &p, &target.xy()).unwrap();
            assert_eq!(r.cells.len(), r.goals.len());
            assert!((r.goals.last().unwrap() - target.xy()).norm() == 0.0);
            let mut from = p;
            let mut length: f64 = 0.0;
            for (i, (&c, g)) in r.cells.iter().zip(&r.goals).enumerate() {
                let s = &cover.cells()[c].shrunk;
                // the leg from the previous goal to this one lies in the phase's convex cell
                assert!(
                    s.contains(&from, 1e-12) && s.contains(g, 1e-12),
                    "{name}: leg {i}"
                );
                if i + 1 < r.cells.len() {
                    // the goal is in the next cell with margin
                    let next = &cover.cells()[r.cells[i + 1]].shrunk;
                    assert!(
                        next.max_constraint(g) <= -cover.min_overlap() + 1e-9,
                        "{name}"
                    );
                }
                length += (g - from).norm() + cover.min_overlap();
                from = *g;
            }
            assert!((length - r.length).abs() <= 1e-9 * (1.0 + length), "{name}");
            // no shorter than the straight line
            assert!(r.length >= (target.xy() - p).norm() - 1e-12);
        }
        // the graph is connected: the target can be reached from every cell (from the
        // centroid of its shrunk cell's vertices)
        for (k, c) in cover.cells().iter().enumerate() {
            let vs = c.shrunk.vertices();
            let centroid = vs.iter().sum::<V2>() / vs.len() as f64;
            assert!(
                cover.route("x", &centroid, &target.xy()).is_ok(),
                "{name}: cell {k} ({:?}) is cut off from the target",
                c.kind
            );
        }
    }
}

#[test]
fn bad_starts_and_targets_are_named() {
    let (_, map, target) = maps().remove(1);
    // a target inside an obstacle, or too close to a wall for the footprint
    for t in [State::new(1.3, 1.3, 0.0), State::new(4.95, 2.0, 0.0)] {
        match Navigator::new(spec(t, RADIUS), map.clone(), NavigatorSettings::default()) {
            Err(Error::OutsideSet { name: "target", .. }) => {}
            other => panic!("{other:?}"),
        }
    }
    let mut nav = Navigator::new(
        spec(target, RADIUS),
        map.clone(),
        NavigatorSettings::default(),
    )
    .unwrap();
    match nav.step(&State::new(1.3, 1.3, 0.0)) {
        Err(Error::OutsideSet { name: "x", .. }) => {}
        other => panic!("{other:?}"),
    }
    match simulate_navigator(&mut nav, &State::new(0.05, 0.05, 0.0), 3) {
        Err(Error::OutsideSet { name: "x0", .. }) => {}
        other => panic!("{other:?}"),
    }
    // two rooms joined by a gap narrower than the footprint: the target is unreachable
    let dumbbell = Map::new(
        &v(&[
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 0.9),
            (3.0, 0.9),
            (3.0, 0.0),
            (5.0, 0.0),
            (5.0, 2.0),
            (3.0, 2.0),
            (3.0, 1.05),
            (2.0, 1.05),
            (2.0, 2.0),
            (0.0, 2.0),
        ]),
        &[],
    )
    .unwrap();
    let mut nav = Navigator::new(
        spec(State::new(4.0, 1.0, 0.0), RADIUS),
        dumbbell,
        NavigatorSettings::default(),
    )
    .unwrap();
    match nav.step(&State::new(1.0, 1.0, 0.0)) {
        Err(Error::OutsideSet {
            name: "x", reason, ..
        }) => {
            assert!(reason.contains("cannot be reached"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    // from the target's room it parks
    assert!(nav.step(&State::new(3.5, 0.5, 1.0)).is_ok());
    // Remark 3 is needed at the switches
    let mut s = NavigatorSettings::default();
    s.controller.normalize_heading = false;
    match Navigator::new(spec(target, RADIUS), map.clone(), s) {
        Err(Error::InvalidArgument {
            name: "settings", ..
        }) => {}
        other => panic!("{other:?}"),
    }
    // a footprint wider than every cell
    match Navigator::new(spec(target, 3.0), map, NavigatorSettings::default()) {
        Err(Error::InvalidArgument { name: "radius", .. }) => {}
        other => panic!("{other:?}"),
    }
}

/// A bad map: room, obstacles, the argument its error names.
type MapCase = (Vec<V2>, Vec<Vec<V2>>, &'static str);

#[test]
fn map_validation_names_the_argument() {
    let sq = v(&[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]);
    let ob = |p: &[(f64, f64)]| vec![v(p)];
    let cases: Vec<MapCase> = vec![
        // bow tie
        (
            v(&[(0.0, 0.0), (4.0, 4.0), (4.0, 0.0), (0.0, 4.0)]),
            vec![],
            "room",
        ),
        // self-touching (figure eight through a vertex)
        (
            v(&[
                (0.0, 0.0),
                (2.0, 2.0),
                (4.0, 0.0),
                (4.0, 4.0),
                (2.0, 2.0),
                (0.0, 4.0),
            ]),
            vec![],
            "room",
        ),
        (v(&[(0.0, 0.0), (1.0, 0.0)]), vec![], "room"),
        (
            v(&[(0.0, 0.0), (2.0, 0.0), (4.0, 0.0), (4.0, 4.0)]),
            vec![],
            "room",
        ),
        (
            v(&[(0.0, 0.0), (f64::NAN, 0.0), (4.0, 4.0)]),
            vec![],
            "room",
        ),
        (v(&[(0.0, 0.0), (1e7, 0.0), (4.0, 4.0)]), vec![], "room"),
        (
            (0..300)
                .map(|i| V2::new((i as f64).cos(), (i as f64).sin()))
                .collect(),
            vec![],
            "room",
        ),
        // obstacles: outside, crossing a wall, touching a wall, overlapping, touching, non-convex
        (
            sq.clone(),
            ob(&[(5.0, 1.0), (6.0, 1.0), (6.0, 2.0)]),
            "obstacles",
        ),
        (
            sq.clone(),
            ob(&[(3.0, 1.0), (5.0, 1.0), (5.0, 2.0)]),
            "obstacles",
        ),
        (
            sq.clone(),
            ob(&[(3.0, 1.0), (4.0, 1.0), (3.5, 2.0)]),
            "obstacles",
        ),
        (
            sq.clone(),
            vec![
                v(&[(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]),
                v(&[(1.5, 1.5), (2.5, 1.5), (2.5, 2.5)]),
            ],
            "obstacles",
        ),
        (
            sq.clone(),
            vec![
                v(&[(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]),
                v(&[(2.0, 1.0), (3.0, 1.0), (3.0, 2.0)]),
            ],
            "obstacles",
        ),
        (
            sq.clone(),
            ob(&[(1.0, 1.0), (3.0, 1.0), (2.0, 1.5), (2.0, 3.0)]),
            "obstacles",
        ),
        (sq.clone(), ob(&[(1.0, 1.0), (2.0, 1.0)]), "obstacles"),
        (
            sq.clone(),
            ob(&[(1.0, 1.0), (2.0, 1.0), (3.0, 1.0)]),
            "obstacles",
        ),
        (
            sq.clone(),
            (0..65)
                .map(|_| v(&[(1.0, 1.0), (1.1, 1.0), (1.0, 1.1)]))
                .collect(),
            "obstacles",
        ),
        // an obstacle enclosing the whole room is outside it, not "inside"
        (
            sq.clone(),
            ob(&[(-1.0, -1.0), (5.0, -1.0), (5.0, 5.0), (-1.0, 5.0)]),
            "obstacles",
        ),
    ];
    for (i, (room, obstacles, want)) in cases.into_iter().enumerate() {
        match Map::new(&room, &obstacles) {
            Err(Error::InvalidArgument { name, reason }) => {
                assert_eq!(name, want, "case {i}: {reason}");
            }
            other => panic!("case {i}: expected an error naming {want}, got {other:?}"),
        }
    }
    // a non-convex room and a clockwise room are fine
    assert!(Map::new(&v(&[(0.0, 0.0), (0.0, 4.0), (4.0, 4.0), (4.0, 0.0)]), &[]).is_ok());
    assert!(Map::new(
        &v(&[
            (0.0, 0.0),
            (4.0, 0.0),
            (4.0, 1.0),
            (1.0, 1.0),
            (1.0, 4.0),
            (0.0, 4.0)
        ]),
        &[]
    )
    .is_ok());
}

#[test]
fn closed_loops_park_without_collision() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (name, map, target) in maps() {
        let mut nav = Navigator::new(
            spec(target, RADIUS),
            map.clone(),
            NavigatorSettings::default(),
        )
        .unwrap();
        let cover = nav.cover().clone();
        eprintln!(
            "{name}: {} pieces, {} cells, {} overlaps",
            cover.pieces(),
            cover.cells().len(),
            cover.overlaps().len()
        );
        let mut done = 0;
        while done < 3 {
            let (lo, hi) = (V2::new(0.0, 0.0), V2::new(6.0, 4.0));
            let p = V2::new(
                rng.random_range(lo[0]..hi[0]),
                rng.random_range(lo[1]..hi[1]),
            );
            if cover.cells_containing(&p, 0.0).is_empty() {
                continue;
            }
            let x0 = State::new(p[0], p[1], rng.random_range(-PI..PI));
            let nl = simulate_navigator(&mut nav, &x0, 400).unwrap();
            let cl = &nl.closed_loop;
            let xe = cl.states.last().unwrap();
            let err = (xe.xy() - target.xy()).norm();
            let dh = ((xe[2] - target[2] + PI).rem_euclid(2.0 * PI) - PI).abs();
            // dense footprint check with geo distances
            let mut min_clear = f64::INFINITY;
            for (k, u) in cl.inputs.iter().enumerate() {
                for i in 0..=64 {
                    let t = 0.5 * i as f64 / 64.0;
                    let q = xi(t, &cl.states[k], u);
                    min_clear = min_clear.min(map.clearance(&q.xy()));
                }
            }
            eprintln!(
                "  x0 {x0:?}: phases {} switches {:?} err {err:.2e} dh {dh:.2e} clear {min_clear:.4} viol {:.1e}",
                nl.route.cells.len(),
                nl.switch_steps,
                cl.max_violation
            );
            assert!(min_clear >= RADIUS - 1e-8, "{name}: collision {min_clear}");
            assert!(err < 1e-3 && dh < 1e-3, "{name}: not parked {err} {dh}");
            done += 1;
        }
    }
}

#[test]
fn an_interrupted_navigation_stops_at_the_asked_step() {
    let (_, map, target) = maps().remove(0);
    let mut nav = Navigator::new(spec(target, RADIUS), map, NavigatorSettings::default()).unwrap();
    let mut calls = Vec::new();
    let r = tmpc::simulate_navigator_with(&mut nav, &State::new(3.5, 0.5, 0.0), 50, &mut |k| {
        calls.push(k);
        k == 3
    });
    assert_eq!(r.unwrap_err(), Error::Interrupted);
    assert_eq!(calls, vec![0, 1, 2, 3]);
    assert!(nav.phase_controller(0).is_some());
}

#[test]
fn the_robots_own_radius_is_the_footprint() {
    let (_, map, target) = maps().remove(2);
    let x0 = State::new(0.5, 0.5, 1.0);
    let mut a = Navigator::new(
        spec(target, RADIUS),
        map.clone(),
        NavigatorSettings::default(),
    )
    .unwrap();
    let mut own = spec(target, 0.0);
    own.robot = own.robot.with_radius(RADIUS).unwrap();
    let mut b = Navigator::new(own, map, NavigatorSettings::default()).unwrap();
    assert_eq!(b.spec().radius, RADIUS);
    assert_eq!(a.spec().robot.radius(), RADIUS);
    let la = simulate_navigator(&mut a, &x0, 120).unwrap();
    let lb = simulate_navigator(&mut b, &x0, 120).unwrap();
    assert_eq!(la.closed_loop.states, lb.closed_loop.states);
    // each phase's OCP shrinks its cell by the radius itself: the cover's shrunk cell
    let c = la.route.cells[0];
    let ocp = a.phase_controller(0).unwrap().ocp();
    let cell = &a.cover().cells()[c];
    for p in cell.shrunk.vertices() {
        assert!(ocp.workspace().max_constraint(p).abs() <= 1e-12);
    }
    assert_eq!(ocp.workspace().len(), cell.shrunk.len());
}
