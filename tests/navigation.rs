//! The navigator (parking among static obstacles): map validation, the cover (convex cells in
//! the free space that cover it, overlaps along the route), and closed loops on three maps with
//! a dense footprint check independent of the controller's set tests (geo distances).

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
