//! Fixtures shared by the Rust integration tests (`mod common;` in each test file that uses
//! them): test workspaces, the starts of Section VI and a seeded normal source.
#![allow(dead_code)]

use nalgebra::Vector2;
use std::f64::consts::{FRAC_PI_2, PI};
use tmpc::{OcpSpec, State, Workspace};

/// The three initial states (26) of Section VI.
pub fn paper_starts() -> [State; 3] {
    [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ]
}

/// The test workspaces: the box of Section VI, a flat rectangle of height `flat_height` above
/// y = 1, an irregular pentagon and a squashed hexagon (neither symmetric nor centred at 0).
pub fn workspaces(flat_height: f64) -> Vec<Workspace> {
    let hexagon: Vec<Vector2<f64>> = (0..6)
        .map(|k| {
            let a = 0.3 + k as f64 * PI / 3.0;
            Vector2::new(0.4 + 1.7 * a.cos(), -0.2 + 1.2 * a.sin())
        })
        .collect();
    vec![
        Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap(),
        Workspace::rectangle(-0.5, 3.0, 1.0, 1.0 + flat_height).unwrap(),
        Workspace::polygon(&[
            Vector2::new(0.0, 0.0),
            Vector2::new(2.0, -0.5),
            Vector2::new(3.0, 1.0),
            Vector2::new(1.5, 2.5),
            Vector2::new(-0.5, 1.5),
        ])
        .unwrap(),
        Workspace::polygon(&hexagon).unwrap(),
    ]
}

/// Cases per proptest property: `TMPC_FUZZ_CASES` (default 64, so CI is short).
pub fn fuzz_cases() -> u32 {
    std::env::var("TMPC_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
}

/// A seeded standard normal (SplitMix64 and Box-Muller): the noise source of
/// `examples/warm_step_stats.rs`, so that a test sees the same noisy loops as the example.
pub fn normal_source(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        let mut next = || {
            seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = seed;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (next(), next());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    }
}

/// The estimator's projection of the wall loops: a measurement whose position lies outside `ws`
/// put onto its nearest point (heading kept); inside, as it is.
pub fn onto_workspace(ws: &Workspace, m: State) -> State {
    if ws.max_constraint(&m.xy()) > 0.0 {
        let p = ws.nearest_point(&m.xy());
        State::new(p[0], p[1], m[2])
    } else {
        m
    }
}

/// The hexagon-wall setting of the edges study: its polygon `p3` (seed 0), the target at vertex
/// 1 with the heading of the study's target `t1`, N = 3, and the start on a wall heading about
/// pi away from the target.
pub fn hexagon_wall() -> (OcpSpec, State) {
    let v = [
        (1.0689600673684894, -0.6683959334285742),
        (1.109184006292647, 1.2531091961611367),
        (0.043760046918015244, 1.5479443963549988),
        (-1.2695218118969809, 0.46799117771763943),
        (-1.5038778420703398, -0.5294866164328204),
        (-0.5068429664953493, -1.6110875502300976),
    ]
    .map(|(x, y)| Vector2::new(x, y));
    let spec = OcpSpec {
        workspace: Workspace::polygon(&v).unwrap(),
        target: State::new(v[1][0], v[1][1], 1.300822088043813),
        ..OcpSpec::paper(3)
    };
    let start = State::new(1.0978616086418385, 0.7122361303407052, -1.5917268277271381);
    (spec, start)
}
