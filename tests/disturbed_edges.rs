//! Targets at the corners of the box of Section VI, measured states a little off the true ones
//! (seeded offsets of Euclidean norm 1e-9 … 1e-7 in a random direction of (x1, x2, x3), as the
//! edges study's `random` disturbance). The plans of such targets run along the walls, so a
//! measured state off the prediction moves the shifted plan over a wall by about the offset
//! times its lever (metres of travel): 1e-9 of heading puts a plan that ends 3 m away 3e-9
//! outside C.
//!
//! What must hold at every step (the continuation rule of the certified candidate):
//! - the first step of the applied plan (what the robot drives) stays in C, U and D to
//!   `SET_TOL`, checked densely along the arc from the state the controller planned from;
//! - the rest of the applied plan lies in C to `accept_tolerance`, and it ends at x* to
//!   `accept_tolerance` (to `SET_TOL` along undisturbed loops: every plan admissible);
//! - the robot does not throw its plan away for such an offset: in at most one of the 24 loops
//!   does the value of a step rise above the previous one by more than `1e-6 max(1, V)`, and
//!   in at most one is the robot farther than 1e-3 from x* after 80 steps.
//!
//! The build before this rule took the guess (24) whenever the shifted plan left C anywhere by
//! more than `SET_TOL` (the value about doubles and the robot stands still for N steps): 10, 5
//! and 15 of the 24 loops here had a jump (N = 1 and 3 with offsets of 1e-9, N = 5 with 1e-8).
//! A jump is still possible where the first step of the shift itself leaves C (the robot is on
//! a wall and the offset points out of it) and the SQP does not converge within its warm cap:
//! then the robot stops, as it must.

use std::f64::consts::PI;
mod common;
use tmpc::{xi, Controller, ControllerSettings, OcpSpec, State, StepPath, Workspace};

/// Membership tolerance of C, U, D for the driven step (the core's `SET_TOL`).
const SET_TOL: f64 = 1e-9;
/// Sub-intervals per sampling period of the dense check of the first arc.
const DENSE: usize = 64;

/// A seeded uniform source (SplitMix64).
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.next(), self.next());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    }

    /// An offset of Euclidean norm `level` in a uniformly random direction of R^3.
    fn offset(&mut self, level: f64) -> State {
        let v = State::new(self.normal(), self.normal(), self.normal());
        v * (level / v.norm())
    }
}

/// The 24 corner targets of the edges study: each corner of the box, headings along the outward
/// diagonal, into either wall, along either wall and along the inward diagonal.
fn corner_targets() -> Vec<State> {
    let mut out = Vec::new();
    for (cx, cy, d) in [
        (2.0, 2.0, 0.25 * PI),
        (-2.0, 2.0, 0.75 * PI),
        (-2.0, -2.0, -0.75 * PI),
        (2.0, -2.0, -0.25 * PI),
    ] {
        for off in [0.0, -0.25 * PI, 0.25 * PI, 0.75 * PI, -0.75 * PI, PI] {
            let h = (d + off + PI).rem_euclid(2.0 * PI) - PI;
            out.push(State::new(cx, cy, h));
        }
    }
    out
}

struct Outcome {
    /// Steps whose value rose above the previous step's by more than `1e-6 max(1, V)` (with
    /// the previous value above 1e-3: at x* the value function is not Lipschitz, and an offset of
    /// 1e-7 there may raise a value of 1e-7 to 1e-5).
    jumps: usize,
    final_error: f64,
    fallbacks: usize,
}

/// One closed loop of 80 steps: the true state follows the exact model, the controller is given
/// it plus an offset of norm `level`; checks the continuation rule at every step.
fn disturbed_loop(ctrl: &mut Controller, x0: State, level: f64, seed: u64) -> Outcome {
    ctrl.reset();
    let ocp = ctrl.ocp();
    let ws: Workspace = ocp.workspace().clone();
    let model = *ocp.model();
    let u_set = *ocp.input_set();
    let d_set = *ocp.turn_rate_set();
    let target = *ocp.target();
    let accept = ctrl.settings().accept_tolerance;
    let dt = model.dt();
    let mut rng = Uniform(seed);
    let mut x = x0;
    let mut prev = f64::INFINITY;
    let mut out = Outcome {
        jumps: 0,
        final_error: 0.0,
        fallbacks: 0,
    };
    for k in 0..80 {
        let m = x + rng.offset(level);
        let rep = ctrl
            .step_report(&m)
            .unwrap_or_else(|e| panic!("step {k} at {m:?}: {e}"));
        let u = rep.input;
        assert!(
            u_set.contains(&u, SET_TOL) && d_set.contains(&u, SET_TOL),
            "step {k}: u = {u:?} outside U∩D"
        );
        // the first arc from the state the controller planned from: the measured one, moved
        // onto C if it lies outside by more than SET_TOL
        let mut from = m;
        if ws.max_constraint(&m.xy()) > SET_TOL {
            let p = ws.nearest_point(&m.xy());
            from = State::new(p[0], p[1], m[2]);
        }
        assert!((from - m).amax() <= rep.projection.max(0.0) + 1e-15);
        for i in 0..=DENSE {
            let p = xi(dt * i as f64 / DENSE as f64, &from, &u);
            let v = ws.max_constraint(&p.xy());
            assert!(v <= SET_TOL, "step {k}: the first arc leaves C by {v:e}");
        }
        let (_, states) = ctrl.plan().expect("a plan after a step");
        // undisturbed: every plan admissible (Theorem 6's shift needs it); else a continuation
        let rest = if level == 0.0 { SET_TOL } else { accept };
        for (j, s) in states.iter().enumerate() {
            let v = ws.max_constraint(&s.xy());
            let tol = if j <= 1 { SET_TOL } else { rest };
            assert!(
                v <= tol,
                "step {k}: state {j} of the plan is {v:e} outside C"
            );
        }
        let end = (states[states.len() - 1] - target).amax();
        assert!(end <= accept, "step {k}: the plan ends {end:e} from x*");
        if k > 0 && prev > 1e-3 && rep.value > prev + 1e-6 * prev.max(1.0) {
            out.jumps += 1;
        }
        out.fallbacks += usize::from(rep.path == StepPath::Fallback);
        prev = rep.value;
        x = model.f(&x, &u);
    }
    let mut d = x - target;
    // the heading up to the shift of Remark 3
    d[2] = (d[2] + PI).rem_euclid(2.0 * PI) - PI;
    out.final_error = d.amax();
    out
}

fn corner_controller(target: State, n: usize) -> Controller {
    let spec = OcpSpec {
        target,
        ..OcpSpec::paper(n)
    };
    let settings = ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    };
    Controller::new(spec, settings).expect("a valid controller")
}

/// Loops to every corner target from a seeded start inside the box.
fn corner_loops(n: usize, level: f64) -> Vec<(State, State, Outcome)> {
    let mut starts = Uniform(0x51a7 + n as u64);
    corner_targets()
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let x0 = State::new(
                -1.9 + 3.8 * starts.next(),
                -1.9 + 3.8 * starts.next(),
                t[2] + PI * (2.0 * starts.next() - 1.0),
            );
            let mut ctrl = corner_controller(t, n);
            let o = disturbed_loop(&mut ctrl, x0, level, 0xd15 ^ (i as u64) << 8);
            (t, x0, o)
        })
        .collect()
}

fn check(n: usize, level: f64) {
    check_with(n, level, 1);
}

/// [`check`] with at most `jump_loops` loops with a value jump.
fn check_with(n: usize, level: f64, jump_loops: usize) {
    let loops = corner_loops(n, level);
    let jumps: Vec<_> = loops
        .iter()
        .filter(|(_, _, o)| o.jumps > 0)
        .map(|(t, x0, o)| format!("target {t:?} from {x0:?}: {} jumps", o.jumps))
        .collect();
    assert!(
        jumps.len() <= jump_loops,
        "N = {n}, offsets {level:e}: {jumps:#?}"
    );
    let far: Vec<_> = loops
        .iter()
        .filter(|(_, _, o)| o.final_error > 1e-3)
        .map(|(t, x0, o)| {
            format!(
                "target {t:?} from {x0:?}: {:e} from x* after 80 steps ({} fallbacks)",
                o.final_error, o.fallbacks
            )
        })
        .collect();
    assert!(far.len() <= 1, "N = {n}, offsets {level:e}: {far:#?}");
}

#[test]
fn offsets_of_1e_9_keep_the_plan_at_n1() {
    check(1, 1e-9);
}

#[test]
fn offsets_of_1e_9_keep_the_plan_at_n3() {
    check(3, 1e-9);
}

#[test]
fn offsets_of_1e_8_keep_the_plan_at_n5() {
    check(5, 1e-8);
}

/// Offsets beyond `nominal_tolerance` (1e-8 in the max-norm): no step is nominal, the candidate
/// is the cheapest of the (repaired) shift and the guesses (24), and the SQP's result is
/// accepted as a continuation. Value jumps are not counted here (11 of the 24 loops have one:
/// on the walls the shift's first step leaves C by about the offset, and the robot stops when
/// the SQP does not converge); but at most one loop ends farther than 1e-3 from x* (the build
/// before: 13 of them, parked 1e-3 … 2e-2 away).
#[test]
fn offsets_of_1e_7_keep_the_plan_at_n3() {
    check_with(3, 1e-7, 24);
}

/// A plan that runs along a wall for 4 m: from the south-west corner of the box, on the west
/// wall, to the target in the north-west corner facing into that wall (the edges study's
/// `box_corner:nw:into_wall_b`, start at a vertex), offsets of 1e-7. Every step obeys
/// the continuation rule ([`disturbed_loop`]) and every loop arrives: within 1e-3 of x* after 80
/// steps. The plan's states, `g` points and first input lie on the boundaries of C and U at
/// once, a degenerate QP: with Clarabel's default static regularization of 1e-8 and no
/// iterative refinement most of its QPs ended `AlmostSolved`, rows off by 2e-9 … 8e-9, the
/// SQP's result failed the certificate and the robot stood on the wall for most steps (before
/// a warm run solved such QPs again accurately, `ACCURATE_REGULARIZATION`: 4 of these
/// 12 loops ended 4.6e-3 … 2.4 from x* in the max-norm of the state, 42 … 69 of their 80 steps
/// the fallback).
#[test]
fn a_robot_driving_along_a_wall_under_offsets_arrives() {
    let target = State::new(-2.0, 2.0, PI);
    let x0 = State::new(-2.0, -2.0, 5.893_647_018_379_915);
    let mut far = Vec::new();
    let level = 1e-7;
    for n in [1, 3, 5] {
        let mut ctrl = corner_controller(target, n);
        for seed in 0..4 {
            let o = disturbed_loop(&mut ctrl, x0, level, 0xc0 ^ seed << 8);
            if o.final_error > 1e-3 {
                far.push(format!(
                    "N = {n}, offsets {level:e}, seed {seed}: {:e} from x* ({} fallbacks)",
                    o.final_error, o.fallbacks
                ));
            }
        }
    }
    assert!(far.is_empty(), "{far:#?}");
}

/// On a wall with the measured heading pointing out of C by `delta`, a step that drives a
/// distance `s` has its `g` (the tangents' intersection of Lemma 1, on the tangent at `x_0` at
/// least `s / 2` from it) at least `(s / 2) sin(delta)` outside C: no step longer than
/// `2 SET_TOL / sin(delta)` is admissible (2 mm at `delta` = 1e-6; 2 µm at 1e-3). Checked over
/// random inputs with the library's `aux_point`, and at the controller: its first input there
/// is a turn on the spot or a creep within that bound, never the full-speed step along the
/// wall that the same state with the heading along the wall gets.
#[test]
fn on_a_wall_with_the_heading_pointing_out_the_first_step_turns_or_creeps() {
    let dt = 0.5;
    let ws = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    for delta in [1e-6, 1e-3] {
        // on the west wall, driving north backwards: heading -pi/2 + delta, motion (-sin, cos)
        let x = State::new(-2.0, 0.0, -0.5 * PI + delta);
        let bound = 2.0 * SET_TOL / delta.sin();
        let mut rng = Uniform(0x9a11 ^ delta.to_bits());
        let mut checked = 0;
        for _ in 0..20_000 {
            let u = tmpc::Input::new(-0.25 * rng.next(), 2.0 * rng.next() - 1.0);
            let s = u[0].abs() * dt;
            if s <= bound * (1.0 + 1e-6) {
                continue;
            }
            let g = tmpc::aux_point(dt, &x, &u).unwrap();
            let out = ws.max_constraint(&g);
            assert!(
                out >= 0.5 * s * delta.sin() - 1e-14 && out > SET_TOL,
                "delta {delta:e}, u {u:?}: g only {out:e} outside"
            );
            checked += 1;
        }
        assert!(checked > 10_000);
    }
    // the controller: target at the north-west corner, the robot on the west wall
    let target = State::new(-2.0, 2.0, PI);
    for n in [1, 3] {
        let mut ctrl = corner_controller(target, n);
        let along = ctrl.step(&State::new(-2.0, 0.0, -0.5 * PI)).unwrap();
        assert!(along[0] < -0.2, "N = {n}: along the wall {along:?}");
        for delta in [1e-6, 1e-3] {
            ctrl.reset();
            let u = ctrl
                .step(&State::new(-2.0, 0.0, -0.5 * PI + delta))
                .unwrap();
            let bound = 2.0 * SET_TOL / delta.sin();
            assert!(
                u[0].abs() * dt <= bound * (1.0 + 1e-6),
                "N = {n}, delta {delta:e}: {u:?} drives past {bound:e} m"
            );
        }
    }
}

/// Without offsets every applied plan is admissible (all of it to `SET_TOL`), and no value
/// rises.
#[test]
fn undisturbed_loops_keep_every_plan_admissible() {
    for n in [1, 5] {
        for (t, x0, o) in corner_loops(n, 0.0) {
            assert_eq!(o.jumps, 0, "N = {n}: target {t:?} from {x0:?}");
            assert!(o.final_error <= 1e-3, "N = {n}: target {t:?} from {x0:?}");
        }
    }
}

/// The rollouts of every Lemma 2 guess (24) from `x` (computed here, not by the controller).
fn guesses_24(ocp: &tmpc::Ocp, x: &State) -> Vec<tmpc::SequenceEval> {
    let ms = tmpc::maneuvers(
        x,
        ocp.target(),
        ocp.model().dt(),
        ocp.turn_rate_set(),
        ocp.workspace(),
    )
    .unwrap();
    ms.iter()
        .map(|m| {
            let g = tmpc::guess_24(x, ocp.horizon(), m).unwrap();
            ocp.evaluate(x, &g).unwrap().0
        })
        .collect()
}

/// A measured state 1e-7 of heading off the prediction (a non-nominal step) carries the shifted
/// plan's end off x* by more than `accept_tolerance` (the lever is the distance still to go).
/// The certified candidate is then the shift with its four terminal inputs corrected
/// (Gauss–Newton, `Ocp::correct_terminal`), which costs about what the shift costs, and not the
/// cheapest guess (24), which stops the robot for N steps and costs much more (the build before
/// the repair took it).
#[test]
fn a_shift_carried_off_x_star_by_a_measured_offset_is_put_back() {
    let n = 5;
    let mut ctrl = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
    let ocp = ctrl.ocp().clone();
    let x0 = State::new(-1.5, 1.5, 0.5 * PI);
    let mut x = x0;
    for _ in 0..6 {
        let u = ctrl.step(&x).unwrap();
        x = ocp.model().f(&x, &u);
    }
    let (inputs, _) = ctrl.plan().unwrap();
    // the shift of Theorem 6 of the current plan, from the state measured 1e-7 off in heading
    let un = inputs[n];
    let shift: Vec<_> = if ocp.input_set().contains(&un, SET_TOL) {
        let mut s = inputs[1..].to_vec();
        s.push(tmpc::Input::zeros());
        s
    } else {
        // (u_1, ..., u_{N-1}, alpha u_N, (1 - alpha) u_N, u_{N+1}, ..., u_{N+3})
        let alpha = ocp.input_set().boundary_scaling(&un).unwrap();
        let mut s = inputs[1..n].to_vec();
        s.extend([un * alpha, un * (1.0 - alpha)]);
        s.extend_from_slice(&inputs[n + 1..]);
        s
    };
    let measured = x + State::new(0.0, 0.0, 1e-7);
    let (plain, _) = ocp.evaluate(&measured, &shift).unwrap();
    let accept = ctrl.settings().accept_tolerance;
    assert!(
        plain.max_violation > accept && plain.inequality_violation <= SET_TOL,
        "bad test: the plain shift must miss x* only ({plain:?})"
    );
    // the cheapest guess (24) from the measured state, computed independently
    let guess = guesses_24(&ocp, &measured)
        .into_iter()
        .filter(|e| e.max_violation <= accept && e.inequality_violation <= SET_TOL)
        .map(|e| e.cost)
        .fold(f64::INFINITY, f64::min);
    assert!(
        guess > 1.5 * plain.cost,
        "bad test: guess {guess} vs shift {}",
        plain.cost
    );
    let rep = ctrl.step_report(&measured).unwrap();
    assert!(!rep.nominal);
    let rel = (rep.candidate_cost - plain.cost).abs() / plain.cost;
    assert!(
        rel <= 1e-5,
        "candidate {} vs the shift's {} (guess (24): {guess})",
        rep.candidate_cost,
        plain.cost
    );
}

/// A robot parked at x* and measured 3e-7 m beside it (not nominal, and the parked plan no
/// longer ends at x* to `accept_tolerance`): the Lemma 2 guesses (24) from there turn on the spot
/// by about pi/2 twice, whatever the offset; the near-target maneuvers (through a point on the
/// target's heading line about sqrt(3e-7) away) cost about the offset. The certified candidate
/// must be one of those (the build before them: a Lemma 2 guess, and a re-parking maneuver).
#[test]
fn a_parked_robot_measured_beside_x_star_gets_a_small_candidate() {
    for (target, n) in [
        (State::new(2.0, -2.0, 0.0), 5),
        (State::new(0.5, 2.0, 0.0), 3),
        (OcpSpec::paper(1).target, 1),
    ] {
        let mut ctrl = corner_controller(target, n);
        let ocp = ctrl.ocp().clone();
        let r0 = ctrl.step_report(&target).unwrap();
        assert_eq!(r0.value, 0.0);
        // 3e-7 m to the side, into C
        let side = State::new(-target[2].sin(), target[2].cos(), 0.0);
        let mut x = target + side * 3e-7;
        if ocp.workspace().max_constraint(&x.xy()) > 0.0 {
            x = target - side * 3e-7;
        }
        let lemma2 = guesses_24(&ocp, &x)
            .into_iter()
            .map(|e| e.cost)
            .fold(f64::INFINITY, f64::min);
        let rep = ctrl.step_report(&x).unwrap();
        assert!(!rep.nominal);
        assert!(
            lemma2 > 1e-2,
            "bad test: Lemma 2's cheapest guess costs {lemma2}"
        );
        assert!(
            rep.candidate_cost < 1e-4,
            "target {target:?}, N = {n}: candidate {} (Lemma 2: {lemma2})",
            rep.candidate_cost
        );
        assert!(rep.value <= rep.candidate_cost);
    }
}

/// The Section VI robot and weights in a triangle, the target on a vertex with the heading of
/// the outward normal of the edge it starts (the edges study's `polygon_vertex:p0:t1`,
/// heading `into_next`).
fn vertex_controller(n: usize) -> Controller {
    let v = [
        (-0.080_266_750_975_287_18, 1.699_950_423_689_285_3),
        (-1.453_528_319_801_834_5, -1.181_662_202_030_954_5),
        (0.883_310_391_011_246_5, -1.304_086_755_461_621_3),
    ]
    .map(|(x, y)| nalgebra::Vector2::new(x, y));
    let spec = OcpSpec {
        workspace: Workspace::polygon(&v).unwrap(),
        target: State::new(v[0][0], v[0][1], 2.696_872_194_562_42),
        ..OcpSpec::paper(n)
    };
    let settings = ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    };
    Controller::new(spec, settings).expect("a valid controller")
}

/// A robot parked at a target on a vertex of C and measured 1e-9 off it in random directions
/// (most of the measured states lie outside C, within `SET_TOL`, and are used as they are): it
/// stays parked, and the warm steps do not run to their caps. The build before starting the
/// warm SQP from such a state's projection onto C (and capping the warm full QP, stopping
/// stalled full-step runs) ran 170 of these 472 warm steps to the cap of 10 SQP iterations and
/// one to 2,121 interior-point iterations (its full QPs ran to Clarabel's cap of 200): its
/// OCPs started from states whose `g(x_0, 0) = x_0` lay outside C by up to the SQP's own
/// feasibility tolerance, a near-infeasible linearization. Without that projection (with the
/// cap and the stall stop): 132 steps at the cap, up to 631 interior-point iterations.
#[test]
fn a_robot_parked_on_a_vertex_stays_parked_cheaply() {
    let n = 3;
    let mut ctrl = vertex_controller(n);
    let target = *ctrl.ocp().target();
    let cap = ctrl.settings().warm_max_iterations;
    let (mut steps, mut at_cap, mut iterations, mut qp_max) = (0, 0, 0, 0);
    let mut worst: f64 = 0.0;
    for seed in 0..8u64 {
        ctrl.reset();
        let mut rng = Uniform(0x7e27 ^ seed << 8);
        let mut x = target;
        for k in 0..60 {
            let m = x + rng.offset(1e-9);
            let rep = ctrl.step_report(&m).unwrap();
            if k > 0 {
                steps += 1;
                at_cap += usize::from(rep.sqp.iterations >= cap);
                iterations += rep.sqp.iterations;
                qp_max = qp_max.max(rep.sqp.qp_iterations);
            }
            x = ctrl.ocp().model().f(&x, &rep.input);
            let mut d = x - target;
            d[2] = (d[2] + PI).rem_euclid(2.0 * PI) - PI;
            worst = worst.max(d.amax());
        }
    }
    assert!(worst <= 1e-7, "the parked robot moved {worst:e} from x*");
    assert!(
        at_cap <= steps / 50 && iterations <= 2 * steps,
        "{at_cap} of {steps} warm steps at the cap of {cap}, {iterations} SQP iterations"
    );
    assert!(
        qp_max <= 200,
        "a warm step took {qp_max} interior-point iterations"
    );
}

/// A robot parked at the vertex target and measured off it by a heading error just above
/// `accept_tolerance` (1.2e-7 … 2e-7 rad) and a position error below it (at most 5e-8 m): the
/// parked plan's shift misses x* in heading only, and the four terminal steps, at rest, cannot
/// move x_{N+4} sideways (`J` of rank 2). The terminal repair must turn the heading back and
/// leave the lateral miss (below the tolerance), so the robot stays parked. The build before the
/// truncated correction repaired by inputs of 0.1-0.3 that left C, took a Lemma 2 guess (24)
/// instead (cost 41: a turn of pi/2 and back) and turned the robot by up to 0.9 rad.
#[test]
fn a_robot_parked_on_a_vertex_under_heading_offsets_stays_parked() {
    let mut worst: f64 = 0.0;
    let mut worst_value: f64 = 0.0;
    for n in [1, 3, 5] {
        let mut ctrl = vertex_controller(n);
        let target = *ctrl.ocp().target();
        let accept = ctrl.settings().accept_tolerance;
        for seed in 0..4u64 {
            ctrl.reset();
            let mut rng = Uniform(0x9a3c ^ seed << 12 ^ n as u64);
            let mut x = target;
            for _ in 0..60 {
                let sign = if rng.next() < 0.5 { -1.0 } else { 1.0 };
                let heading = sign * accept * (1.2 + 0.8 * rng.next());
                let size = 0.5 * accept * rng.next();
                let mut off = rng.offset(size);
                off[2] = heading;
                let rep = ctrl.step_report(&(x + off)).unwrap();
                worst_value = worst_value.max(rep.value);
                x = ctrl.ocp().model().f(&x, &rep.input);
                let mut d = x - target;
                d[2] = (d[2] + PI).rem_euclid(2.0 * PI) - PI;
                worst = worst.max(d.amax());
            }
        }
    }
    assert!(
        worst <= 1e-5 && worst_value <= 1e-8,
        "the parked robot moved {worst:e} from x* (largest value {worst_value:e})"
    );
}

/// Link 7 of the tolerance chain, the target's geometry: at the vertex target of
/// `vertex_controller` (interior angle 43°, target heading the outward normal of the next edge)
/// a lateral offset of 5e-6 along the next edge (above `accept_tolerance`) costs a turn of at
/// least `pi/2 - alpha`, an O(1) value, while the same offset along the wall at a target on a
/// wall (heading into it) costs about the offset (a near-target maneuver). Both by the cold
/// multistart, and checked as admissible plans.
#[test]
fn a_lateral_offset_at_an_acute_vertex_costs_a_turn() {
    let d = 5e-6;
    let mut values = Vec::new();
    for mut ctrl in [
        vertex_controller(3),
        corner_controller(State::new(0.5, 2.0, 0.5 * PI), 3),
    ] {
        let t = *ctrl.ocp().target();
        let side = State::new(-t[2].sin(), t[2].cos(), 0.0);
        let ws = ctrl.ocp().workspace().clone();
        let x = [t + side * d, t - side * d]
            .into_iter()
            .find(|x| ws.max_constraint(&x.xy()) <= SET_TOL)
            .expect("one side lies in C");
        let sol = ctrl.solve(&x).unwrap();
        let (e, _) = ctrl.ocp().evaluate(&x, &sol.inputs).unwrap();
        assert!(e.max_violation <= ctrl.settings().accept_tolerance);
        values.push(sol.cost);
    }
    assert!(
        values[0] > 1e-2 && values[1] < 1e-3,
        "vertex {:e}, wall {:e}",
        values[0],
        values[1]
    );
}

/// A robot on a wall of the edges study's hexagon `p3`, heading -1.59 rad (about pi from the
/// direction to the target, its vertex `t1`), measured with offsets of norm 1e-5 in random
/// directions (put back onto C, the estimator's job): it drives to the target. Its cold plan turns it on the spot; from there
/// the warm SQP meets an indefinite reduced Hessian at every iteration, and the build before the
/// inertia correction (`tmpc::INERTIA_CORRECTION_AFTER`) crawled along the blockwise PSD
/// projection to its cap of 10 iterations at every step (KKT residual 5e-3), while the shift,
/// carried over the wall by the offset, was inadmissible and the candidate was a guess (24),
/// which waits: in loop 39 of these 60 seeds the robot stood still for 79 of 80 steps and ended
/// 1.74 from x* (the edges study's `polygon_vertex:p3:t1` N = 3, offsets 1e-5, start 4, by the
/// study's own noise: 79 of 80 steps, 1.82). Loops 36 … 41 here (only 39 failed before); now
/// all six end within 4e-3.
#[test]
fn a_robot_on_a_wall_under_offsets_of_1e_5_does_not_stand_still() {
    let mut ctrl = hexagon_wall_controller(ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    });
    for seed in 36..42u64 {
        let WallLoop { still, err, .. } = hexagon_wall_loop(&mut ctrl, seed);
        assert!(
            err <= 2e-2 && still <= 5,
            "seed {seed}: {still} of 80 steps stood still, the robot ended {err:e} from x*"
        );
    }
}

/// The wall loops above with a warm cap of 3 SQP iterations (an SQP cut off as by a tight
/// time budget): the candidate is a guess (24), which waits, at every step where the warm SQP
/// does not finish, and every such SQP started again from the guess's shift, so the robot
/// stood still for good: 79 of 80 steps in loops 55 … 58 here (56 of the 60 seeds 0 … 59),
/// ending 1.92 from x* (also with the terminal repair of a capped iterate). Where the robot
/// waits, the next step's SQP goes on from the iterate the last one stopped at (the same OCP up
/// to the offset), so iterations add up: loops 54 … 59 stand still at most once farther than
/// 0.1 from x* and end within 1.3e-2. No prompt guess is applied there (every SQP took steps).
#[test]
fn a_robot_waiting_for_a_capped_warm_sqp_resumes_it() {
    let mut ctrl = hexagon_wall_controller(ControllerSettings {
        state_tolerance: 1e-6,
        warm_max_iterations: 3,
        ..ControllerSettings::default()
    });
    for seed in 54..60u64 {
        let WallLoop {
            still_far,
            err,
            prompts,
            ..
        } = hexagon_wall_loop(&mut ctrl, seed);
        assert!(
            err <= 2e-2 && still_far <= 3,
            "seed {seed}: {still_far} of 80 steps stood still farther than 0.1 from x*, the \
             robot ended {err:e} from x*"
        );
        // every waiting fallback follows an SQP that took steps: no prompt guess
        assert_eq!(
            prompts, 0,
            "seed {seed}: prompt guesses without a time budget"
        );
    }
}

/// A time budget too small for any QP step (1 ns: every SQP stops before its first QP) leaves
/// the certified candidate at every step. Where that candidate is a guess (24), which waits,
/// the robot must not stand for good: the prompt guess (the same maneuvers started at once) is
/// applied instead. Hexagon-wall loops under offsets of 1e-5: before, every one of seeds
/// 0..12 stood still at 75 to 79 of its 80 steps and ended 0.42 to 1.7 from x* (0.54 m from the
/// target position at seed 0); now none stands still farther than 0.1 from x*, every one ends
/// within 0.12 m of the target position and 9 of 12 within 2e-2 of x* (at least 8 asserted;
/// the other three end 0.09 to 0.11 m short of the vertex target on its wall, turning on the
/// spot by the offset at every step: every fresh maneuver begins with such a turn, and no
/// candidate can correct a sideways miss there, see README, Certified fallback). Without a
/// budget no prompt guess is applied (the resume test below of the capped wall loops).
#[test]
fn a_robot_whose_budget_leaves_no_qp_step_drives_on_its_candidates() {
    let mut settings = ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    };
    settings.sqp.time_budget = Some(std::time::Duration::from_nanos(1));
    let mut ctrl = hexagon_wall_controller(settings);
    let p_star = ctrl.ocp().target().xy();
    let mut arrived = 0;
    for seed in 0..12u64 {
        let WallLoop {
            still_far,
            err,
            end,
            prompts,
            ..
        } = hexagon_wall_loop(&mut ctrl, seed);
        assert!(prompts > 0, "seed {seed}: no prompt guess applied");
        let miss = (end.xy() - p_star).norm();
        assert!(
            still_far == 0 && miss <= 0.12,
            "seed {seed}: {still_far} of 80 steps stood still farther than 0.1 from x*, the \
             robot ended {miss:e} from the target position"
        );
        arrived += usize::from(err <= 2e-2);
    }
    assert!(arrived >= 8, "{arrived} of 12 loops arrived within 2e-2");
}

/// The controller of the hexagon-wall loops (`common::hexagon_wall`).
fn hexagon_wall_controller(settings: ControllerSettings) -> Controller {
    Controller::new(common::hexagon_wall().0, settings).unwrap()
}

/// One hexagon-wall loop of 80 steps from a start on the wall under seeded offsets of 1e-5
/// (measurements outside C projected onto it).
fn hexagon_wall_loop(ctrl: &mut Controller, seed: u64) -> WallLoop {
    let target = *ctrl.ocp().target();
    let model = *ctrl.ocp().model();
    let ws = ctrl.ocp().workspace().clone();
    ctrl.reset();
    let mut rng = Uniform(seed);
    let mut x = common::hexagon_wall().1;
    let mut out = WallLoop {
        still: 0,
        still_far: 0,
        err: 0.0,
        end: x,
        prompts: 0,
    };
    for _ in 0..80 {
        let m = common::onto_workspace(&ws, x + rng.offset(1e-5));
        let rep = ctrl.step_report(&m).unwrap();
        let stands = rep.input.amax() == 0.0;
        out.still += usize::from(stands);
        out.still_far += usize::from(stands && (m - target).amax() > 0.1);
        out.prompts +=
            usize::from(rep.path == StepPath::Fallback && rep.value < rep.candidate_cost);
        x = model.f(&x, &rep.input);
    }
    let mut d = x - target;
    d[2] = (d[2] + PI).rem_euclid(2.0 * PI) - PI;
    out.err = d.amax();
    out.end = x;
    out
}

/// What a hexagon-wall loop did.
struct WallLoop {
    /// Steps standing still (zero input).
    still: usize,
    /// Of them, those with the measured state farther than 0.1 from x*.
    still_far: usize,
    /// Final distance to x* (max-norm, heading wrapped).
    err: f64,
    /// Final state.
    end: State,
    /// Fallback steps that applied a prompt guess (value below the candidate's cost).
    prompts: usize,
}

/// The near-target start (`ControllerSettings::near_target_start`) knows no constraint, so it
/// applies only where the walls keep a slack of at least the predicted plan's extent: never at a
/// target on a wall (here the hexagon's vertex), whose loops under offsets of 1e-5 apply the same
/// inputs with it as without it, bit for bit.
#[test]
fn the_near_target_start_stays_off_at_a_target_on_a_wall() {
    let settings = |near: bool| ControllerSettings {
        state_tolerance: 1e-6,
        near_target_start: near,
        ..ControllerSettings::default()
    };
    let inputs = |near: bool, seed: u64| {
        let mut ctrl = hexagon_wall_controller(settings(near));
        let model = *ctrl.ocp().model();
        let ws = ctrl.ocp().workspace().clone();
        let mut rng = Uniform(seed);
        let mut x = common::hexagon_wall().1;
        let mut applied = Vec::new();
        for _ in 0..80 {
            let m = common::onto_workspace(&ws, x + rng.offset(1e-5));
            let u = ctrl.step(&m).unwrap();
            applied.push(u);
            x = model.f(&x, &u);
        }
        applied
    };
    for seed in 36..39u64 {
        assert!(
            inputs(true, seed) == inputs(false, seed),
            "seed {seed}: the applied inputs differ"
        );
    }
}
