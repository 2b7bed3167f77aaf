//! The four-step terminal maneuver of Lemma 2 and the initial guess (24) built from it.
//!
//! From any `x̃ ∈ X ∩ E` the robot reaches the target `x*` in four sampling periods with inputs in
//! D of (11): turn on the spot to a heading `γ_j` that points at the target (forward, `j` even) or
//! away from it (backward, `j` odd), drive the Euclidean distance `δ = |p* − p̃|` on a straight
//! line, and turn on the spot to `x3*`. One of the three motions is split into two equal steps so
//! that there are exactly four; Lemma 2's conditions (28a)/(28b) guarantee that at least one
//! choice of `j` makes every step admissible.
//!
//! [`maneuvers`] returns *every* admissible variant of this construction (all `j`, both
//! directions, every split), because OCP (18) is non-convex and the best terminal maneuver is not
//! known in advance (forward vs backward, turning left vs right).
//!
//! # Tolerances
//! Every candidate is rolled out with the exact model `f` of (6) and checked with the set
//! functions of [`crate::sets`]:
//! - positions `x_1, .., x_3` and the points `g(x_j, u_j)`, `j = 0..3`, in C up to
//!   [`SET_TOL`] (metres);
//! - headings `x_1, .., x_3` in E up to [`SET_TOL`] (rad);
//! - inputs in D up to `SET_TOL / dt` (rad/s), i.e. each step turns by at most `η π + SET_TOL`;
//! - `x_4 = x*` up to [`TERMINAL_TOL`] times `max(1, ‖x̃‖∞, ‖x*‖∞)` in every component.
//!
//! The arguments are accepted when `x̃` and `x*` are in C up to [`SET_TOL`] and
//! `|x̃3 − x3*| ≤ π + SET_TOL`.

use crate::error::{check_positive, Error, Result};
use crate::model::{check_state, Discretization, Input, State};
use crate::sets::{aux_point_unchecked, HeadingSet, InputSet, TurnRateSet, Workspace, SET_TOL};
use nalgebra::Vector2;
use std::f64::consts::PI;

/// Relative tolerance of the terminal condition (15c) `x_4 = x*` (multiplied by
/// `max(1, ‖x̃‖∞, ‖x*‖∞)`); the construction reaches `x*` up to a few rounding errors.
pub const TERMINAL_TOL: f64 = 1e-12;

/// Direction of the straight drive of a Lemma 2 maneuver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// `j` even: the heading `γ_j` points at the target and the robot drives forward
    /// (`u1 = δ/dt ≥ 0`). Also used when `x̃` is already at the target position (`δ = 0`).
    Forward,
    /// `j` odd: the heading `γ_j` points away from the target and the robot drives backward
    /// (`u1 = −δ/dt`).
    Backward,
}

/// Which of the three motions of a Lemma 2 maneuver takes two sampling periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Steps 0 and 1 each turn by `(γ_j − x̃3)/2`, step 2 drives, step 3 turns by `x3* − γ_j`.
    FirstRotation,
    /// Step 0 turns by `γ_j − x̃3`, step 1 drives, steps 2 and 3 each turn by `(x3* − γ_j)/2`.
    LastRotation,
    /// Step 0 turns by `γ_j − x̃3`, steps 1 and 2 each drive `δ/2`, step 3 turns by `x3* − γ_j`.
    Drive,
}

/// One admissible four-step maneuver of Lemma 2 from `x̃` to `x*`.
#[derive(Debug, Clone, PartialEq)]
pub struct Maneuver {
    /// `û(t_0), .., û(t_3)`: rotations `(0, Δθ/dt)` and drives `(±δ/dt, 0)` (or `±δ/(2dt)`).
    pub inputs: [Input; 4],
    /// `x̂(t_0) = x̃, .., x̂(t_4) ≈ x*`, rolled out with the exact model `f` of (6).
    pub states: [State; 5],
    /// Forward (`j` even) or backward (`j` odd) drive.
    pub direction: Direction,
    /// Which motion is split into two steps.
    pub split: Split,
    /// The driving heading `γ_j = γ_0 + j π` (rad), `γ_0 = atan2(x2* − x̃2, x1* − x̃1)`.
    pub heading: f64,
}

/// All admissible Lemma 2 maneuvers from `x_tilde` to `target`.
///
/// With `p̃ = (x̃1, x̃2)`, `p* = (x1*, x2*)`, the distance `δ = ‖p* − p̃‖₂` (the proof's δ, with
/// `+`, see docs/errata.md) and `γ_0 = atan2(x2* − x̃2, x1* − x̃1) ∈ (−π, π]`, the candidates are
/// `γ_j = γ_0 + j π` for every `j ∈ Z` with `|γ_j − x3*| ≤ π` (necessary for `x̂(t_2) ∈ E`), each
/// with the three [`Split`]s. The inputs are
///
/// ```text
/// rotate by Δ1 = γ_j − x̃3:   u = (0, Δ1/dt)        (or twice (0, Δ1/(2dt)))
/// drive δ along γ_j:         u = (±δ/dt, 0)        (or twice (±δ/(2dt), 0)), + for j even
/// rotate by Δ2 = x3* − γ_j:  u = (0, Δ2/dt)        (or twice (0, Δ2/(2dt)))
/// ```
///
/// and a candidate is returned iff it satisfies (15a)–(15c) with `û(t_k) ∈ D` and
/// `g(x̂(t_k), û(t_k)) ∈ C` for all four steps `k = 0..3` (as (18) requires), see the module
/// tolerances. Every `j` satisfying (28a)/(28b) yields at least one admissible split
/// (Lemma 2); for `η > 1/2` other `j` can be admissible too and are returned as well.
/// Duplicates (same inputs, which happens only for `δ = 0`) are removed.
///
/// If `p̃ = p*` exactly, `γ` is arbitrary; the candidates are then `γ = x̃3` and `γ = x3*`
/// (pure rotations), reported as [`Direction::Forward`].
///
/// The result is ordered by total turning `|Δ1| + |Δ2|` (ascending), then by `j`, then by split
/// in the order `FirstRotation, LastRotation, Drive`.
///
/// # Errors
/// - [`Error::InvalidArgument`]: non-finite `x_tilde` or `target`, `dt` not finite and
///   positive, or `dt` different (relative `1e-12`) from the sampling period `d_set` was built
///   with.
/// - [`Error::OutsideSet`]: `x_tilde` or `target` outside X (position outside C by more than
///   [`SET_TOL`]), or `x_tilde` outside E (`|x̃3 − x3*| > π + SET_TOL`).
/// - [`Error::NoAdmissibleInput`]: no candidate passes the checks; Lemma 2 rules this out for
///   valid arguments, so this signals a numerical breakdown.
///
/// # Example
/// ```
/// use tmpc::{maneuvers, State, TurnRateSet, Workspace};
/// let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
/// let d = TurnRateSet::new(0.75, 0.5).unwrap();
/// let target = State::new(1.5, 1.5, 0.0);
/// let ms = maneuvers(&State::new(1.5, -1.5, 0.0), &target, 0.5, &d, &c).unwrap();
/// assert!(!ms.is_empty());
/// for m in &ms {
///     assert!((m.states[4] - target).amax() < 1e-12);
/// }
/// ```
pub fn maneuvers(
    x_tilde: &State,
    target: &State,
    dt: f64,
    d_set: &TurnRateSet,
    workspace: &Workspace,
) -> Result<Vec<Maneuver>> {
    let mut out = Vec::with_capacity(MAX_MANEUVERS);
    maneuvers_into(x_tilde, target, dt, d_set, workspace, &mut out)?;
    Ok(out)
}

/// Most maneuvers [`maneuvers`] can return (four headings `γ_j` times three splits).
pub(crate) const MAX_MANEUVERS: usize = 12;

/// [`maneuvers`] into `out` (cleared first); no heap allocation when `out` has room for
/// [`MAX_MANEUVERS`] (the controller's noisy warm steps reuse one buffer).
pub(crate) fn maneuvers_into(
    x_tilde: &State,
    target: &State,
    dt: f64,
    d_set: &TurnRateSet,
    workspace: &Workspace,
    out: &mut Vec<Maneuver>,
) -> Result<()> {
    out.clear();
    check_state("x_tilde", x_tilde)?;
    check_state("target", target)?;
    check_positive("dt", dt)?;
    let d_dt = d_set.dt();
    if (d_dt - dt).abs() > 1e-12 * dt {
        return Err(Error::InvalidArgument {
            name: "dt",
            reason: format!("{dt} differs from the sampling period {d_dt} of d_set"),
        });
    }
    let p_tilde = Vector2::new(x_tilde[0], x_tilde[1]);
    let p_star = Vector2::new(target[0], target[1]);
    workspace.check_point("x_tilde", &p_tilde, SET_TOL)?;
    workspace.check_point("target", &p_star, SET_TOL)?;
    let e_set = HeadingSet::new(target[2])?;
    let dh = (x_tilde[2] - target[2]).abs();
    if dh > PI + SET_TOL {
        return Err(Error::OutsideSet {
            name: "x_tilde",
            set: "the heading set E of (14)",
            reason: format!("|x3 - x3*| = {dh} exceeds pi by {:.3e}", dh - PI),
        });
    }

    let model = Discretization::new(dt)?;
    let diff = p_star - p_tilde;
    let delta = diff.norm();
    let scale = 1.0_f64.max(x_tilde.amax()).max(target.amax());
    let check = Checker {
        model: &model,
        dt,
        d_set,
        e_set: &e_set,
        workspace,
        target,
        terminal_tol: TERMINAL_TOL * scale,
    };

    // (candidate heading gamma, j) pairs: at most four (the range of j spans at most 3)
    let mut headings = [(0.0, 0i64, Direction::Forward); 4];
    let mut n_headings = 0;
    if delta == 0.0 {
        headings[0] = (x_tilde[2], 0, Direction::Forward);
        headings[1] = (target[2], 0, Direction::Forward);
        n_headings = 2;
    } else {
        let gamma0 = diff[1].atan2(diff[0]);
        // |gamma0 + j pi - x3*| <= pi (+ tol): j in [(x3* - pi - gamma0)/pi, (x3* + pi - gamma0)/pi]
        let lo = ((target[2] - PI - SET_TOL - gamma0) / PI).ceil();
        let hi = ((target[2] + PI + SET_TOL - gamma0) / PI).floor();
        if lo.is_finite() && hi.is_finite() && hi - lo <= 3.0 {
            let (lo, hi) = (lo as i64, hi as i64);
            for j in lo..=hi {
                let gamma = gamma0 + j as f64 * PI;
                let dir = if j.rem_euclid(2) == 0 {
                    Direction::Forward
                } else {
                    Direction::Backward
                };
                headings[n_headings] = (gamma, j, dir);
                n_headings += 1;
            }
        }
    }

    // the sort key (total turning, j, split) of each maneuver pushed to `out`
    let mut keys = [(0.0, 0i64, 0usize); MAX_MANEUVERS];
    for &(gamma, j, direction) in &headings[..n_headings] {
        let d1 = gamma - x_tilde[2];
        let d2 = target[2] - gamma;
        let sign = match direction {
            Direction::Forward => 1.0,
            Direction::Backward => -1.0,
        };
        let rot = |a: f64| Input::new(0.0, a / dt);
        let drive = |s: f64| Input::new(sign * s / dt, 0.0);
        for (k, split) in [Split::FirstRotation, Split::LastRotation, Split::Drive]
            .into_iter()
            .enumerate()
        {
            let inputs = match split {
                Split::FirstRotation => [rot(0.5 * d1), rot(0.5 * d1), drive(delta), rot(d2)],
                Split::LastRotation => [rot(d1), drive(delta), rot(0.5 * d2), rot(0.5 * d2)],
                Split::Drive => [rot(d1), drive(0.5 * delta), drive(0.5 * delta), rot(d2)],
            };
            if let Some(states) = check.admissible(x_tilde, &inputs) {
                if out.iter().any(|m| m.inputs == inputs) {
                    continue;
                }
                keys[out.len()] = (d1.abs() + d2.abs(), j, k);
                out.push(Maneuver {
                    inputs,
                    states,
                    direction,
                    split,
                    heading: gamma,
                });
            }
        }
    }
    if out.is_empty() {
        return Err(Error::NoAdmissibleInput(format!(
            "no Lemma 2 maneuver passed the set checks from x_tilde = ({}, {}, {}) \
             (numerical breakdown; Lemma 2 guarantees one)",
            x_tilde[0], x_tilde[1], x_tilde[2]
        )));
    }
    // stable insertion sort by key (no allocation)
    let cmp = |a: &(f64, i64, usize), b: &(f64, i64, usize)| {
        a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2))
    };
    for i in 1..out.len() {
        let mut j = i;
        while j > 0 && cmp(&keys[j - 1], &keys[j]) == std::cmp::Ordering::Greater {
            keys.swap(j - 1, j);
            out.swap(j - 1, j);
            j -= 1;
        }
    }
    Ok(())
}

/// Largest distance (metres) of a state from the target position for which
/// [`near_target_maneuvers`] are tried: there a Lemma 2 maneuver still turns on the spot by up to
/// `pi/2` twice, whatever the offset, while these cost about the offset.
pub(crate) const NEAR_TARGET: f64 = 1e-2;

/// Most near-target maneuvers from one state (two sides, three lengths).
pub(crate) const MAX_NEAR_TARGET: usize = 6;

/// Four-step maneuvers to the target from a state whose position lies within [`NEAR_TARGET`] of
/// it, through an auxiliary point `g' = p* + sigma s (cos x3*, sin x3*)` on the target's heading
/// line (behind it, `sigma = -1`, or in front, `sigma = +1`): turn on the spot to the line
/// `p̃ -> g'` (driving forward or backward, whichever turns less), drive to `g'`, turn to `x3*`,
/// drive straight to `p*`. A lateral offset `delta` needs turns of about `delta / s`, so the
/// cost is about `delta` for `s ~ sqrt(delta)`; the lengths are `s = c sqrt(|p̃ - p*|)`,
/// `c = 0.5, 1, 2`. Written into `out`; returns how many (they are not checked against the
/// sets: the caller rolls them out and checks them, as every candidate). Not a part of Lemma 2
/// (which covers every state in X∩E); extra candidates only.
pub(crate) fn near_target_maneuvers(
    x_tilde: &State,
    target: &State,
    dt: f64,
    out: &mut [[Input; 4]; MAX_NEAR_TARGET],
) -> usize {
    let p_tilde = Vector2::new(x_tilde[0], x_tilde[1]);
    let p_star = Vector2::new(target[0], target[1]);
    let offset = (p_tilde - p_star).norm();
    if !(offset > 0.0 && offset <= NEAR_TARGET) {
        return 0;
    }
    let e = Vector2::new(target[2].cos(), target[2].sin());
    let mut count = 0;
    for sigma in [-1.0, 1.0] {
        for c in [0.5, 1.0, 2.0] {
            let s = c * offset.sqrt();
            let g = p_star + e * (sigma * s);
            let v = g - p_tilde;
            let len = v.norm();
            if len == 0.0 {
                continue;
            }
            // the heading of the drive to g': along v (forward) or against it (backward), the
            // one closer to the current heading
            let along = v[1].atan2(v[0]);
            let turn_fwd = (along - x_tilde[2] + PI).rem_euclid(2.0 * PI) - PI;
            let turn_bwd = (along + PI - x_tilde[2] + PI).rem_euclid(2.0 * PI) - PI;
            let (turn, speed) = if turn_fwd.abs() <= turn_bwd.abs() {
                (turn_fwd, len / dt)
            } else {
                (turn_bwd, -len / dt)
            };
            let gamma = x_tilde[2] + turn;
            // from g' to p*: forward along x3* from behind, backward from in front
            let last = -sigma * s / dt;
            out[count] = [
                Input::new(0.0, turn / dt),
                Input::new(speed, 0.0),
                Input::new(0.0, (target[2] - gamma) / dt),
                Input::new(last, 0.0),
            ];
            count += 1;
        }
    }
    count
}

/// A turn on the spot from `x_tilde` to the target heading `x3*` in equal parts over all of
/// `out` (`omega = (x3* - x̃3) / (len dt)`, `v = 0`): the sequence ends at `(p̃, x3*)`, off x* by
/// the position offset only. For a robot parked at x* and measured beside it by less than the
/// acceptance tolerance of the terminal equality (15c) this is the cheap candidate: at rest the
/// terminal steps cannot move sideways, the Lemma 2 maneuvers turn by up to pi/2 and back, and
/// at a vertex of C whose target heading points out of it both drive directions leave C, so the
/// [`near_target_maneuvers`] leave C too. It turns from the first step on (a guess (24) would wait N
/// steps, and a robot whose SQP fails at such states would stand still). Not checked against the
/// sets (the caller rolls it out and tests it, the terminal equality included). Not a part of
/// Lemma 2; an extra candidate only.
pub(crate) fn turn_in_place(x_tilde: &State, target: &State, dt: f64, out: &mut [Input]) {
    let omega = (target[2] - x_tilde[2]) / (out.len() as f64 * dt);
    out.iter_mut().for_each(|u| *u = Input::new(0.0, omega));
}

/// The guess that does not wait: the moves of a waiting sequence (a guess (24) without its
/// leading zero inputs: its Lemma 2 maneuver, or the rest of a shifted (24)) started at once,
/// each move split into as many equal parts as the wheel-speed set U needs (`ceil` of its
/// [`InputSet::load`]) while it lies in the first `horizon` steps, where (18) asks for
/// `u ∈ U∩D`; a move that reaches step `N` leaves its rest to one terminal step (inputs there
/// need D only), later moves take one step each, zero moves are dropped, and zeros (rest at
/// x*) fill `out` (`horizon + 4` steps). Returns false if the moves do not fit (they always do
/// when at most four of the nonzero moves lie outside U and those come last, as in a guess (24)
/// and its shifts: at most one move straddles step `N`); `out` is then not a sequence to use.
///
/// `k` steps of `u / k` drive the same path as one step of `u` (the model (6) depends on
/// `u dt` only), so the end state is the sequence's (`x*` up to rounding) and, a turn on the
/// spot or a straight drive being cut into parts, every part's state and auxiliary point lie on
/// the move's segment or at its point (in C and E by convexity). Not a part of Lemma 2 or
/// Theorem 6: an extra candidate only (the caller rolls it out and checks it against every set,
/// the terminal equality included), for a robot that the guess (24) would keep standing.
pub(crate) fn prompt_guess_into(
    moves: &[Input],
    u_set: &InputSet,
    horizon: usize,
    out: &mut [Input],
) -> bool {
    debug_assert_eq!(out.len(), horizon + 4);
    let mut slot = 0;
    for u in moves.iter().filter(|u| **u != Input::zeros()) {
        if slot >= out.len() {
            return false;
        }
        if slot >= horizon {
            out[slot] = *u;
            slot += 1;
            continue;
        }
        // parts in U (a load of at most 1 each); a non-finite load gets one part, which the
        // caller's check rejects
        let load = u_set.load(u);
        let parts = if load.is_finite() && load > 1.0 {
            load.ceil() as usize
        } else {
            1
        };
        let part = *u / parts as f64;
        let inside = parts.min(horizon - slot);
        out[slot..slot + inside].fill(part);
        slot += inside;
        if inside < parts {
            // the rest of this move in the first terminal step
            out[slot] = *u * (1.0 - inside as f64 / parts as f64);
            slot += 1;
        }
    }
    out[slot..].fill(Input::zeros());
    true
}

/// The set checks of (15) for one candidate.
struct Checker<'a> {
    model: &'a Discretization,
    dt: f64,
    d_set: &'a TurnRateSet,
    e_set: &'a HeadingSet,
    workspace: &'a Workspace,
    target: &'a State,
    terminal_tol: f64,
}

impl Checker<'_> {
    /// Roll out `inputs` from `x0`; the five states if (15a)–(15c), `u ∈ D` and `g ∈ C` hold.
    fn admissible(&self, x0: &State, inputs: &[Input; 4]) -> Option<[State; 5]> {
        let mut states = [*x0; 5];
        for k in 0..4 {
            let u = &inputs[k];
            // (11): u in D, with the per-step angle tolerance SET_TOL
            if !self.d_set.contains(u, SET_TOL / self.dt) {
                return None;
            }
            // (12), (15b): g(x_k, u_k) in C (every u in D is inside the domain of tanc)
            let g = aux_point_unchecked(self.dt, &states[k], u);
            if !self.workspace.contains(&g, SET_TOL) {
                return None;
            }
            states[k + 1] = self.model.f(&states[k], u);
            // (15a): x_{k+1} in X ∩ E (x_4 is checked against x* below)
            let x = &states[k + 1];
            if !self.workspace.contains(&Vector2::new(x[0], x[1]), SET_TOL)
                || !self.e_set.contains(x, SET_TOL)
            {
                return None;
            }
        }
        // (15c): x_4 = x*
        if (states[4] - self.target).amax() <= self.terminal_tol {
            Some(states)
        } else {
            None
        }
    }
}

/// The initial guess (24) of Theorem 6: stay at `x0` for `horizon` steps, then run the maneuver.
///
/// Returns the `horizon + 4` inputs `(0, .., 0, û(t_N), .., û(t_{N+3}))` with the maneuver's
/// inputs last. The zero inputs keep the robot at `x0`, so the sequence is feasible for (18) and
/// reaches `x*` when `m` was computed from `x̃ = x0` (i.e. `m.states[0] == x0`).
///
/// # Errors
/// `horizon` above [`crate::MAX_HORIZON`], or `x0` not the start of `m` (the guess would
/// not reach `x*`).
///
/// # Example
/// ```
/// use tmpc::{guess_24, maneuvers, Discretization, State, TurnRateSet, Workspace};
/// let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
/// let d = TurnRateSet::new(0.75, 0.5).unwrap();
/// let (x0, target) = (State::new(-1.5, 1.5, 1.0), State::new(1.5, 1.5, 0.0));
/// let m = &maneuvers(&x0, &target, 0.5, &d, &c).unwrap()[0];
/// let u = guess_24(&x0, 5, m).unwrap();
/// let xs = Discretization::new(0.5).unwrap().rollout(&x0, &u);
/// assert_eq!(u.len(), 9);
/// assert!((xs[9] - target).amax() < 1e-12);
/// ```
pub fn guess_24(x0: &State, horizon: usize, m: &Maneuver) -> Result<Vec<Input>> {
    if horizon > crate::ocp::MAX_HORIZON {
        return Err(Error::InvalidArgument {
            name: "horizon",
            reason: format!("must be at most {}, got {horizon}", crate::ocp::MAX_HORIZON),
        });
    }
    if *x0 != m.states[0] {
        return Err(Error::InvalidArgument {
            name: "x0",
            reason: format!(
                "the maneuver starts at ({}, {}, {}), not at x0 = ({}, {}, {})",
                m.states[0][0], m.states[0][1], m.states[0][2], x0[0], x0[1], x0[2]
            ),
        });
    }
    Ok(guess_24_unchecked(horizon, m))
}

/// (24) without argument checks (the caller passes a valid horizon and the maneuver from x0).
pub(crate) fn guess_24_unchecked(horizon: usize, m: &Maneuver) -> Vec<Input> {
    // (24): the zero inputs hold the robot at x0 = m.states[0]
    let mut u = vec![Input::zeros(); horizon];
    u.extend_from_slice(&m.inputs);
    u
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::uniform_source;

    /// Closed-form rollout of a maneuver of on-the-spot turns and straight drives (independent
    /// of the model of (6)): a turn adds `u2 dt` to the heading, a drive moves `u1 dt` along it.
    fn by_hand(x0: &State, inputs: &[Input; 4], dt: f64) -> State {
        let mut x = *x0;
        for u in inputs {
            assert!(
                u[0] == 0.0 || u[1] == 0.0,
                "a turn or a drive, not both: {u:?}"
            );
            x[0] += u[0] * dt * x[2].cos();
            x[1] += u[0] * dt * x[2].sin();
            x[2] += u[1] * dt;
        }
        x
    }

    #[test]
    fn near_target_maneuvers_end_at_the_target_and_cost_about_the_offset() {
        let dt = 0.5;
        let model = Discretization::new(dt).unwrap();
        let target = State::new(0.3, -0.7, 0.4);
        let e = Vector2::new(target[2].cos(), target[2].sin());
        let lateral = Vector2::new(-e[1], e[0]);
        let mut out = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        let mut uniform = uniform_source(7u64);
        for _ in 0..200 {
            let size = 10f64.powf(-8.0 + 6.0 * uniform());
            let p = Vector2::new(target[0], target[1])
                + e * (size * (2.0 * uniform() - 1.0))
                + lateral * (size * (2.0 * uniform() - 1.0));
            let x = State::new(p[0], p[1], target[2] + 0.2 * (2.0 * uniform() - 1.0));
            let count = near_target_maneuvers(&x, &target, dt, &mut out);
            assert_eq!(count, MAX_NEAR_TARGET);
            for m in &out[..count] {
                let hand = by_hand(&x, m, dt);
                let mut y = x;
                for u in m {
                    y = model.f(&y, u);
                }
                assert!((hand - target).amax() <= 1e-14, "{x:?}: by hand {hand:?}");
                assert!((y - target).amax() <= 1e-14, "{x:?}: model {y:?}");
                // every turn is small (D allows eta pi), the last drive runs along x3*
                for u in [m[0], m[2]] {
                    assert!((u[1] * dt).abs() <= 0.5 * PI, "{m:?}");
                }
                assert_eq!(m[3][1], 0.0);
            }
        }
        // a purely lateral offset d: the cheapest turn is about d / sqrt(d) = sqrt(d), the
        // drives about sqrt(d); squared and summed, about d (Lemma 2 turns by pi/2 twice)
        for d in [1e-3, 1e-5, 1e-7] {
            let p = Vector2::new(target[0], target[1]) + lateral * d;
            let x = State::new(p[0], p[1], target[2]);
            let count = near_target_maneuvers(&x, &target, dt, &mut out);
            let effort = out[..count]
                .iter()
                .map(|m| m.iter().map(|u| u.norm_squared()).sum::<f64>() * dt)
                .fold(f64::INFINITY, f64::min);
            assert!(
                effort < 20.0 * d && effort > 0.5 * d,
                "d = {d}: effort {effort}"
            );
        }
    }

    /// The turn on the spot ends at the start's position with the target heading (the model's
    /// rollout against the closed form), at the effort `(x3* - x̃3)^2 / (len dt)`.
    #[test]
    fn turn_in_place_ends_beside_the_target_with_its_heading() {
        let dt = 0.5;
        let model = Discretization::new(dt).unwrap();
        let target = State::new(0.3, -0.7, 0.4);
        for (dx, dy, dh, len) in [
            (1e-8, -3e-8, 2e-7, 5),
            (0.0, 0.0, -0.3, 7),
            (4e-9, 0.0, 6.0, 24),
        ] {
            let x = State::new(target[0] + dx, target[1] + dy, target[2] + dh);
            let mut m = vec![Input::new(1.0, 1.0); len];
            turn_in_place(&x, &target, dt, &mut m);
            let mut y = x;
            for u in &m {
                assert_eq!(u[0], 0.0);
                y = model.f(&y, u);
            }
            let end = State::new(x[0], x[1], target[2]);
            assert!((y - end).amax() <= 1e-14 * (1.0 + dh.abs()), "model {y:?}");
            let turn = target[2] - x[2];
            let effort = m.iter().map(|u| u.norm_squared()).sum::<f64>() * dt;
            assert!((effort - turn * turn / (len as f64 * dt)).abs() <= 1e-14 * turn * turn);
        }
    }

    #[test]
    fn near_target_maneuvers_only_near_the_target() {
        let target = State::new(0.0, 0.0, 0.0);
        let mut out = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        for x in [
            target,
            State::new(0.0, 0.0, 0.3),
            State::new(1.01 * NEAR_TARGET, 0.0, 0.0),
            State::new(f64::NAN, 0.0, 0.0),
        ] {
            assert_eq!(
                near_target_maneuvers(&x, &target, 0.5, &mut out),
                0,
                "{x:?}"
            );
        }
        let x = State::new(0.0, 0.99 * NEAR_TARGET, 0.0);
        assert_eq!(
            near_target_maneuvers(&x, &target, 0.5, &mut out),
            MAX_NEAR_TARGET
        );
    }

    /// The prompt guess against the closed form: every maneuver from random states, at
    /// horizons 1 to 12, is split into turns and drives (never both) whose parts in the first
    /// `N` steps lie in U, all in D, that start moving at once when the maneuver does, add up
    /// step by step to the maneuver's inputs, and end (by hand and with the model (6)) where
    /// the maneuver ends, at x*.
    #[test]
    fn a_prompt_guess_drives_its_maneuver_at_once_inside_u_to_the_same_end() {
        let dt = 0.5;
        let model = Discretization::new(dt).unwrap();
        let robot = crate::model::Robot::new(0.1, 0.1, 5.0).unwrap();
        let u_set = InputSet::new(&robot);
        let d_set = TurnRateSet::new(0.75, dt).unwrap();
        let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
        let target = State::new(1.5, 1.5, 0.0);
        let e_set = HeadingSet::new(target[2]).unwrap();
        let mut uniform = uniform_source(11u64);
        let (mut split, mut straddled) = (0, 0);
        for _ in 0..200 {
            let x = State::new(
                -1.9 + 3.8 * uniform(),
                -1.9 + 3.8 * uniform(),
                e_set.center() + (uniform() - 0.5) * 2.0 * PI,
            );
            for m in maneuvers(&x, &target, dt, &d_set, &c).unwrap() {
                for horizon in [1, 2, 3, 5, 12] {
                    let mut out = vec![Input::new(9.0, 9.0); horizon + 4];
                    assert!(prompt_guess_into(&m.inputs, &u_set, horizon, &mut out));
                    // zero moves are dropped: the robot waits only if the maneuver never moves
                    let still = m.inputs.iter().all(|u| *u == Input::zeros());
                    assert_eq!(out[0] == Input::zeros(), still);
                    let (mut y, mut z) = (x, x);
                    for (k, u) in out.iter().enumerate() {
                        assert!(u[0] == 0.0 || u[1] == 0.0, "{u:?}");
                        assert!(d_set.contains(u, 1e-12), "{u:?} not in D");
                        if k < horizon {
                            assert!(u_set.load(u) <= 1.0 + 1e-12, "{u:?} not in U");
                        }
                        y[0] += u[0] * dt * y[2].cos();
                        y[1] += u[0] * dt * y[2].sin();
                        y[2] += u[1] * dt;
                        z = model.f(&z, u);
                    }
                    assert!((y - target).amax() <= 1e-12, "by hand {y:?}");
                    assert!((z - target).amax() <= 1e-12, "model {z:?}");
                    // the parts of each nonzero maneuver step, in order, sum to it
                    let mut k = 0;
                    for mu in m.inputs.iter().filter(|u| **u != Input::zeros()) {
                        let (mut sum, first) = (Input::zeros(), k);
                        loop {
                            assert!(k < out.len(), "the parts of {mu:?} do not add up");
                            sum += out[k];
                            k += 1;
                            if (sum - mu).amax() <= 1e-12 * mu.amax().max(1.0) {
                                break;
                            }
                        }
                        split += usize::from(k - first > 1);
                        straddled += usize::from(k - first > 1 && first < horizon && k > horizon);
                    }
                    assert!(out[k..].iter().all(|u| *u == Input::zeros()));
                }
            }
        }
        // the sample needs both the split into parts and the rest carried to step N
        assert!(
            split > 100 && straddled > 10,
            "split {split}, straddled {straddled}"
        );

        // the moves of a shifted guess (24) (a move outside U split by Theorem 6's alpha, zeros
        // between and after) and of the near-target maneuvers: zero moves dropped, the robot
        // moves at once, and the sequence ends where the moves end
        let x = State::new(1.495, 1.497, 0.3);
        let mut near = [[Input::zeros(); 4]; MAX_NEAR_TARGET];
        let count = near_target_maneuvers(&x, &target, dt, &mut near);
        assert!(count > 0);
        let lemma2 = maneuvers(&x, &target, dt, &d_set, &c).unwrap();
        for mv in near[..count].iter().chain(lemma2.iter().map(|m| &m.inputs)) {
            let first = mv.iter().position(|u| *u != Input::zeros()).unwrap();
            let big = mv[first] * 3.0;
            let alpha = u_set.boundary_scaling(&big).unwrap();
            let mut moves = vec![big * alpha, Input::zeros(), big * (1.0 - alpha)];
            moves.extend_from_slice(&mv[first + 1..]);
            moves.push(Input::zeros());
            for horizon in [1, 3, 8] {
                let mut out = vec![Input::new(9.0, 9.0); horizon + 4];
                assert!(prompt_guess_into(&moves, &u_set, horizon, &mut out));
                // zeros only at the end: the robot never waits before it arrives
                let moving = out.iter().rposition(|u| *u != Input::zeros()).unwrap();
                assert!(
                    out[..=moving].iter().all(|u| *u != Input::zeros()),
                    "{out:?}"
                );
                let (mut y, mut z) = (x, x);
                for (k, u) in out.iter().enumerate() {
                    assert!(u[0] == 0.0 || u[1] == 0.0, "{u:?}");
                    if k < horizon {
                        assert!(u_set.load(u) <= 1.0 + 1e-12, "{u:?} not in U");
                    }
                    y[0] += u[0] * dt * y[2].cos();
                    y[1] += u[0] * dt * y[2].sin();
                    y[2] += u[1] * dt;
                }
                for u in &moves {
                    z = model.f(&z, u);
                }
                assert!((y - z).amax() <= 1e-12, "{y:?} vs the moves' end {z:?}");
            }
        }

        // moves that cannot fit: six turns each three times outside U at N = 1 (a part in the
        // one step of U, the rest of each in a terminal step: seven terminal steps needed)
        let turn = Input::new(0.0, 3.0 * u_set.limit() / u_set.track_width());
        let mut out = vec![Input::zeros(); 5];
        assert!(!prompt_guess_into(&[turn; 6], &u_set, 1, &mut out));
    }
}
