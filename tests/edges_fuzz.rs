//! Targets on an edge or at a vertex of the workspace C (issue 10): closed loops of the exact
//! model, with targets on the boundary of the box of Section VI and of random convex polygons
//! (3-8 vertices), from starts on an edge, at a vertex, inside, or next to the target.
//!
//! Each loop is run here (not with `tmpc::simulate`): `ctrl.step_report(&x)` at the state the
//! loop produced, then `x = f(x, u)`. Asserted at every step:
//! - `step_report` succeeds (the loop only produces states that the controller must accept);
//! - the input is finite and lies in U and D (to 1e-9 in m/s and rad/s, the core's `SET_TOL`);
//! - the path between samples, `xi(t, x_k, u_k)` at 65 times per period, and every state stay
//!   within 1e-9 m of C (`Workspace::max_constraint`);
//! - with `beta >= q/r`, the value decrease (25) holds to 1e-9 relative (Theorem 6).
//!
//! The same in the certified real-time mode and under a time budget of 100 µs per step
//! (`boundary_targets_in_the_real_time_mode_and_under_a_time_budget`).
//!
//! The number of cases of each property is `TMPC_FUZZ_CASES` (default 64) divided by 2 (by 4
//! for the real-time and budget property), as in
//! `tests/fuzz.rs`. A longer local run:
//! `TMPC_FUZZ_CASES=2000 cargo test --release --test edges_fuzz`.
//!
//! The deterministic tests at the end are the reproducers of issue 10.

use nalgebra::Vector2;
use proptest::prelude::*;
use std::f64::consts::PI;
use tmpc::{constants, xi, Controller, ControllerSettings, OcpSpec, State, Workspace};

/// Membership tolerance of C, U, D (the core's `SET_TOL`).
const TOL: f64 = 1e-9;
/// Sub-intervals per sampling period of the dense check (65 points).
const DENSE: usize = 64;
/// Steps of the random closed loops.
const FUZZ_STEPS: usize = 40;
/// Steps of the deterministic reproducers (as in the issue).
const STEPS: usize = 80;

mod common;
use common::fuzz_cases as cases;

fn config(divisor: u32) -> ProptestConfig {
    ProptestConfig {
        cases: (cases() / divisor).max(1),
        failure_persistence: None,
        max_shrink_iters: 64,
        ..ProptestConfig::default()
    }
}

// --- geometry -------------------------------------------------------------------------------

fn box_vertices() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(-2.0, -2.0),
        Vector2::new(2.0, -2.0),
        Vector2::new(2.0, 2.0),
        Vector2::new(-2.0, 2.0),
    ]
}

/// Outward unit normal of edge `i` (from vertex `i` to `i + 1`) of a counter-clockwise polygon.
fn normal(v: &[Vector2<f64>], i: usize) -> Vector2<f64> {
    let e = v[(i + 1) % v.len()] - v[i];
    Vector2::new(e[1], -e[0]).normalize()
}

fn angle(p: &Vector2<f64>) -> f64 {
    p[1].atan2(p[0])
}

/// `h` reduced into `[c - pi, c + pi)`.
fn into_e(h: f64, c: f64) -> f64 {
    c + (h - c + PI).rem_euclid(2.0 * PI) - PI
}

/// A convex polygon: `gaps` (relative angular gaps) of points on a circle of radius `rad`,
/// starting at `th0`, stretched by `aspect` along y, rotated by `phi`, shifted by `c`. None
/// unless every gap is below pi - 0.25, every interior angle at least 0.3 rad and every edge at
/// least 0.3 m.
fn polygon(
    gaps: &[f64],
    th0: f64,
    rad: f64,
    aspect: f64,
    phi: f64,
    c: (f64, f64),
) -> Option<Vec<Vector2<f64>>> {
    let sum: f64 = gaps.iter().sum();
    let mut th = th0;
    let mut v = Vec::with_capacity(gaps.len());
    for g in gaps {
        let g = g * 2.0 * PI / sum;
        if g > PI - 0.25 {
            return None;
        }
        let (x, y) = (rad * th.cos(), aspect * rad * th.sin());
        v.push(Vector2::new(
            c.0 + phi.cos() * x - phi.sin() * y,
            c.1 + phi.sin() * x + phi.cos() * y,
        ));
        th += g;
    }
    let n = v.len();
    for i in 0..n {
        let f = v[i] - v[(i + n - 1) % n];
        let e = v[(i + 1) % n] - v[i];
        let cross = f[0] * e[1] - f[1] * e[0];
        let inner = (-f.dot(&e) / (f.norm() * e.norm())).clamp(-1.0, 1.0).acos();
        if cross <= 0.0 || inner < 0.3 || e.norm() < 0.3 {
            return None;
        }
    }
    Some(v)
}

fn polygon_strategy() -> impl Strategy<Value = Vec<Vector2<f64>>> {
    (3usize..=8)
        .prop_flat_map(|n| {
            (
                proptest::collection::vec(0.5..1.5f64, n),
                0.0..2.0 * PI,
                1.6..2.4f64,
                0.6..1.0f64,
                0.0..2.0 * PI,
                (-0.3..0.3f64, -0.3..0.3f64),
            )
        })
        .prop_filter_map(
            "convex, interior angles >= 0.3 rad, edges >= 0.3 m",
            |(g, th0, rad, aspect, phi, c)| polygon(&g, th0, rad, aspect, phi, c),
        )
}

/// Where the target lies: exactly at vertex `idx` (`at_vertex`), or exactly on edge `idx` as
/// the convex combination `(1 - lam) v_i + lam v_(i+1)`. Heading kinds: 0 into the wall
/// (vertex: the outward bisector), 1 into the next wall, 2/3 along the wall either way,
/// 4 inward, 5 `h_any`.
#[derive(Debug, Clone, Copy)]
struct TargetSpec {
    at_vertex: bool,
    idx: usize,
    lam: f64,
    heading: usize,
    h_any: f64,
}

fn target_strategy() -> impl Strategy<Value = TargetSpec> {
    (any::<bool>(), 0usize..8, 0.1..0.9f64, 0usize..6, -PI..PI).prop_map(
        |(at_vertex, idx, lam, heading, h_any)| TargetSpec {
            at_vertex,
            idx,
            lam,
            heading,
            h_any,
        },
    )
}

fn target_on(v: &[Vector2<f64>], t: &TargetSpec) -> State {
    let n = v.len();
    let i = t.idx % n;
    if t.at_vertex {
        let (np, nn) = (normal(v, (i + n - 1) % n), normal(v, i));
        let h = match t.heading {
            0 => angle(&(np + nn)),
            1 => angle(&nn),
            2 => angle(&(v[(i + 1) % n] - v[i])),
            3 => angle(&(v[(i + n - 1) % n] - v[i])),
            4 => angle(&-(np + nn)),
            _ => t.h_any,
        };
        State::new(v[i][0], v[i][1], h)
    } else {
        let p = v[i] * (1.0 - t.lam) + v[(i + 1) % n] * t.lam;
        let nr = normal(v, i);
        let e = v[(i + 1) % n] - v[i];
        let h = match t.heading {
            0 => angle(&nr),
            1 => angle(&nr) + 0.6,
            2 => angle(&e),
            3 => angle(&-e),
            4 => angle(&-nr),
            _ => t.h_any,
        };
        State::new(p[0], p[1], h)
    }
}

/// Start kinds: 0 on edge `idx` at `lam`, 1 at vertex `idx`, 2 inside (between the centroid and
/// a boundary point), 3 next to the target (`mu` of the way to the centroid, at most 0.15).
/// Boundary starts face into the wall (`into`) or `h_any`.
#[derive(Debug, Clone, Copy)]
struct StartSpec {
    kind: usize,
    idx: usize,
    lam: f64,
    mu: f64,
    into: bool,
    h_any: f64,
}

fn start_strategy() -> impl Strategy<Value = StartSpec> {
    (
        0usize..4,
        0usize..8,
        0.02..0.98f64,
        0.0..1.0f64,
        any::<bool>(),
        -PI..PI,
    )
        .prop_map(|(kind, idx, lam, mu, into, h_any)| StartSpec {
            kind,
            idx,
            lam,
            mu,
            into,
            h_any,
        })
}

fn start_in(v: &[Vector2<f64>], target: &State, s: &StartSpec) -> State {
    let n = v.len();
    let i = s.idx % n;
    let centroid = v.iter().sum::<Vector2<f64>>() / n as f64;
    let (p, wall) = match s.kind {
        0 => (
            v[i] * (1.0 - s.lam) + v[(i + 1) % n] * s.lam,
            angle(&normal(v, i)),
        ),
        1 => (v[i], angle(&(normal(v, (i + n - 1) % n) + normal(v, i)))),
        2 => {
            let b = v[i] * (1.0 - s.lam) + v[(i + 1) % n] * s.lam;
            (centroid + (b - centroid) * (0.95 * s.mu), s.h_any)
        }
        _ => {
            let t = target.xy();
            (t + (centroid - t) * (0.15 * s.mu), s.h_any)
        }
    };
    let h = if s.into && s.kind < 2 { wall } else { s.h_any };
    State::new(p[0], p[1], into_e(h, target[2]))
}

// --- controllers and the closed loop -------------------------------------------------------------

/// Section VI (robot, dt, eta, Q, R) with workspace `c`, target `target` and horizon `n`;
/// `theorem_beta`: beta = 1.01 q/r (Theorem 6), otherwise the paper's beta = 10 (below q/r).
fn controller(c: Workspace, target: State, n: usize, theorem_beta: bool) -> Controller {
    controller_in(c, target, n, theorem_beta, Mode::Converged)
}

/// How the warm steps are solved: converged (the default), the certified real-time mode (one QP
/// per step), or the converged mode under a wall-time budget of 100 µs per step (on this
/// machine class about one or two SQP iterations at N <= 3; the cold first step too is cut
/// short and applies its best admissible sequence).
#[derive(Debug, Clone, Copy)]
enum Mode {
    Converged,
    RealTime,
    Budget,
}

fn controller_in(
    c: Workspace,
    target: State,
    n: usize,
    theorem_beta: bool,
    mode: Mode,
) -> Controller {
    let base = OcpSpec::paper(n);
    let beta = if theorem_beta {
        let k = constants(&base.robot, &c, &target, &base.q, &base.r).expect("constants (21)");
        1.01 * k.beta_min
    } else {
        base.beta
    };
    let spec = OcpSpec {
        workspace: c,
        target,
        beta,
        ..base
    };
    let mut settings = ControllerSettings {
        real_time: matches!(mode, Mode::RealTime),
        ..ControllerSettings::default()
    };
    if matches!(mode, Mode::Budget) {
        settings.sqp.time_budget = Some(std::time::Duration::from_micros(100));
    }
    Controller::new(spec, settings).expect("a valid controller")
}

/// Run `steps` steps of the closed loop from `x0` with our own loop, checking every step (see
/// the module docs); (25) only when `beta >= q/r`. Returns the final distance to x* (heading
/// difference wrapped), or a description of the first failure.
fn closed_loop(ctrl: &mut Controller, x0: State, steps: usize) -> Result<f64, String> {
    ctrl.reset();
    let ocp = ctrl.ocp();
    let ws = ocp.workspace().clone();
    let model = *ocp.model();
    let u_set = *ocp.input_set();
    let d_set = *ocp.turn_rate_set();
    let cost = ocp.cost().clone();
    let target = *ocp.target();
    let check_decrease = ctrl
        .constants()
        .beta_satisfies_theorem(ctrl.ocp().spec().beta);
    let dt = model.dt();
    if ws.max_constraint(&x0.xy()) > TOL {
        return Err(format!("bad test: x0 = {x0:?} outside C"));
    }
    let mut x = x0;
    let mut prev: Option<(f64, f64)> = None; // (V_N(x_k), l(x_k, u_k))
    for k in 0..=steps {
        let rep = ctrl
            .step_report(&x)
            .map_err(|e| format!("step {k}: step_report(x = {x:?}) failed: {e}"))?;
        if let Some((v, l)) = prev {
            let margin = v - l - rep.value;
            if check_decrease && margin < -TOL * v.max(1.0) {
                return Err(format!(
                    "step {}: (25) fails with beta >= q/r: V = {v}, l = {l}, V+ = {}, margin \
                     {margin:e}",
                    k - 1,
                    rep.value
                ));
            }
        }
        if k == steps {
            break;
        }
        let u = rep.input;
        if !u.iter().all(|c| c.is_finite()) {
            return Err(format!("step {k}: non-finite input {u:?} at x = {x:?}"));
        }
        if !u_set.contains(&u, TOL) {
            return Err(format!(
                "step {k}: u = {u:?} outside U (load {:.12}) at x = {x:?}",
                u_set.load(&u)
            ));
        }
        if !d_set.contains(&u, TOL) {
            return Err(format!("step {k}: u = {u:?} outside D at x = {x:?}"));
        }
        let xs = State::new(x[0], x[1], x[2] - rep.heading_shift);
        prev = Some((rep.value, cost.l(&xs, &u)));
        for i in 0..=DENSE {
            let t = dt * i as f64 / DENSE as f64;
            let p = xi(t, &x, &u);
            let out = ws.max_constraint(&p.xy());
            if out > TOL {
                return Err(format!(
                    "step {k}: the path leaves C by {out:e} m at t = {t} (x = {x:?}, u = {u:?})"
                ));
            }
        }
        x = model.f(&x, &u);
        let out = ws.max_constraint(&x.xy());
        if out > TOL {
            return Err(format!(
                "step {k}: x_(k+1) = {x:?} is {out:e} m outside C (u = {u:?})"
            ));
        }
    }
    let d = x - target;
    let h = (d[2] + PI).rem_euclid(2.0 * PI) - PI;
    Ok((d[0] * d[0] + d[1] * d[1] + h * h).sqrt())
}

// --- properties ------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(2))]

    /// Targets on an edge or at a corner of the box of Section VI (all four edges and corners,
    /// headings into and along the walls), starts on the boundary, inside or next to the target.
    #[test]
    fn box_boundary_targets(
        t in target_strategy(),
        s in start_strategy(),
        n in 1usize..=3,
        theorem_beta in any::<bool>(),
    ) {
        let v = box_vertices();
        let target = target_on(&v, &t);
        let x0 = start_in(&v, &target, &s);
        let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
        let mut ctrl = controller(c, target, n, theorem_beta);
        let r = closed_loop(&mut ctrl, x0, FUZZ_STEPS);
        prop_assert!(r.is_ok(), "target {:?}, x0 {:?}, N = {}, theorem beta {}: {}",
            target, x0, n, theorem_beta, r.unwrap_err());
    }

    /// Targets exactly at a vertex or exactly on an edge of a random convex polygon.
    #[test]
    fn polygon_boundary_targets(
        v in polygon_strategy(),
        t in target_strategy(),
        s in start_strategy(),
        n in 1usize..=3,
        theorem_beta in any::<bool>(),
    ) {
        let c = Workspace::polygon(&v).expect("a valid convex polygon");
        let target = target_on(&v, &t);
        let x0 = start_in(&v, &target, &s);
        let mut ctrl = controller(c, target, n, theorem_beta);
        let r = closed_loop(&mut ctrl, x0, FUZZ_STEPS);
        prop_assert!(r.is_ok(), "vertices {:?}, target {:?}, x0 {:?}, N = {}, theorem beta {}: {}",
            v, target, x0, n, theorem_beta, r.unwrap_err());
    }
}

proptest! {
    #![proptest_config(config(4))]

    /// The same guarantees in the certified real-time mode and under a time budget, which the
    /// edges study does not run: targets on an edge or at a vertex of the box or of a random
    /// polygon, the same starts. Every applied input is certified whatever the mode: inside U
    /// and D, its path inside C, and (25) with beta >= q/r (every step of these loops is
    /// nominal, so the certified candidate is the shift).
    #[test]
    fn boundary_targets_in_the_real_time_mode_and_under_a_time_budget(
        v in polygon_strategy(),
        on_box in any::<bool>(),
        t in target_strategy(),
        s in start_strategy(),
        n in 1usize..=3,
        theorem_beta in any::<bool>(),
        real_time in any::<bool>(),
    ) {
        let v = if on_box { box_vertices() } else { v };
        let c = Workspace::polygon(&v).expect("a valid convex polygon");
        let target = target_on(&v, &t);
        let x0 = start_in(&v, &target, &s);
        let mode = if real_time { Mode::RealTime } else { Mode::Budget };
        let mut ctrl = controller_in(c, target, n, theorem_beta, mode);
        let r = closed_loop(&mut ctrl, x0, FUZZ_STEPS);
        prop_assert!(r.is_ok(), "{:?}: vertices {:?}, target {:?}, x0 {:?}, N = {}, theorem beta {}: {}",
            mode, v, target, x0, n, theorem_beta, r.unwrap_err());
    }
}

// --- reproducers of issue 10 ---------------------------------------------------------------------

fn paper_box() -> Workspace {
    Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap()
}

/// Run every start; panic with the list of failures (and of loops that did not converge to
/// 1e-3 within the steps).
fn run_all(name: &str, ctrl: &mut Controller, starts: &[State]) {
    let mut bad = Vec::new();
    for x0 in starts {
        match closed_loop(ctrl, *x0, STEPS) {
            Ok(e) if e <= 1e-3 => {}
            Ok(e) => bad.push(format!("x0 = {x0:?}: not converged, final error {e:e}")),
            Err(m) => bad.push(format!("x0 = {x0:?}: {m}")),
        }
    }
    assert!(
        bad.is_empty(),
        "{name}: {} of {} loops failed:\n{}",
        bad.len(),
        starts.len(),
        bad.join("\n")
    );
}

/// The issue's example: target (0.5, 2, 1) on the top edge, N = 3, from (0, 0, 0), beta = 10
/// (the closed-loop state at step 49 was 1.845e-9 m outside C and `simulate` raised).
#[test]
fn issue_10_top_edge_target_beta_10() {
    let mut c = controller(paper_box(), State::new(0.5, 2.0, 1.0), 3, false);
    run_all("top edge, beta 10", &mut c, &[State::new(0.0, 0.0, 0.0)]);
}

/// The same with beta = 1.01 q/r, where (25) is also asserted.
#[test]
fn issue_10_top_edge_target_theorem_beta() {
    let mut c = controller(paper_box(), State::new(0.5, 2.0, 1.0), 3, true);
    run_all(
        "top edge, beta 1.01 q/r",
        &mut c,
        &[State::new(0.0, 0.0, 0.0)],
    );
}

fn corner_starts() -> Vec<State> {
    let t = PI / 4.0;
    vec![
        // the three starts of Section VI
        State::new(-1.5, 1.5, PI / 2.0),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
        // the centre, the opposite corner, another corner, an edge facing the wall, next to x*
        State::new(0.0, 0.0, 0.0),
        State::new(-2.0, -2.0, into_e(-3.0 * PI / 4.0, t)),
        State::new(2.0, -2.0, PI / 2.0),
        State::new(2.0, 0.0, 0.0),
        State::new(1.9, 1.9, into_e(t + PI, t)),
    ]
}

/// The issue's corner target (2, 2, pi/4), N = 3.
#[test]
fn issue_10_corner_target_n3() {
    let mut c = controller(paper_box(), State::new(2.0, 2.0, PI / 4.0), 3, false);
    run_all("corner, N = 3", &mut c, &corner_starts());
}

/// The issue's corner target (2, 2, pi/4), N = 5.
#[test]
fn issue_10_corner_target_n5() {
    let mut c = controller(paper_box(), State::new(2.0, 2.0, PI / 4.0), 5, false);
    run_all("corner, N = 5", &mut c, &corner_starts());
}

/// The corner target with beta = 1.01 q/r, N = 3, where (25) is also asserted.
#[test]
fn issue_10_corner_target_theorem_beta() {
    let mut c = controller(paper_box(), State::new(2.0, 2.0, PI / 4.0), 3, true);
    run_all(
        "corner, N = 3, beta 1.01 q/r",
        &mut c,
        &corner_starts()[..3],
    );
}

/// A random convex polygon (the triangle `polygon_vertex:p0` of `tmpc_studies.campaign.edge_targets`,
/// seed 0) with the target exactly at a vertex, heading along the outward bisector, N = 1;
/// the start on an edge failed at step 35 (a state 1.1e-9 m outside C).
#[test]
fn issue_10_polygon_vertex_target_n1() {
    let v = [
        Vector2::new(-0.08026675097528718, 1.6999504236892853),
        Vector2::new(-1.4535283198018345, -1.1816622020309535),
        Vector2::new(0.8833103910112465, -1.3040867554616213),
    ];
    let target = State::new(v[2][0], v[2][1], -0.6563722919773519);
    let c = Workspace::polygon(&v).unwrap();
    let mut ctrl = controller(c, target, 1, false);
    let starts = [
        State::new(-0.6334495249416986, 0.539167582329587, -3.5863131126171663),
        State::new(v[0][0], v[0][1], -2.01551678582227),
        State::new(
            -0.07218126967625826,
            0.27577783851073745,
            -3.578010539967728,
        ),
        State::new(v[2][0], v[2][1], into_e(2.0, target[2])),
    ];
    run_all("polygon vertex, N = 1", &mut ctrl, &starts);
}

/// A pentagon (`polygon_vertex:p2`, seed 0) with the target exactly at a vertex heading inward,
/// N = 1 and N = 3.
#[test]
fn issue_10_pentagon_vertex_target() {
    let v = [
        Vector2::new(1.289328656743237, 0.01717146759524879),
        Vector2::new(-0.7712841876198124, 1.3220166014613597),
        Vector2::new(-1.403806336433759, 0.10911112570017958),
        Vector2::new(-0.3859751319447033, -1.1666147368643478),
        Vector2::new(1.388347750360586, -0.9713917730357166),
    ];
    let target = State::new(v[0][0], v[0][1], -2.5885270387251977);
    let starts = [
        State::new(1.3262595144153488, -0.35153003234684965, -5.310258195332487),
        State::new(v[4][0], v[4][1], -4.612557308129832),
        State::new(0.8638651514350739, -0.17682090423429686, -5.45502107447099),
    ];
    for n in [1, 3] {
        let c = Workspace::polygon(&v).unwrap();
        let mut ctrl = controller(c, target, n, false);
        run_all(&format!("pentagon vertex, N = {n}"), &mut ctrl, &starts);
    }
}
