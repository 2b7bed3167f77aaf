//! The leading-order approximation of OCP (18) near the target: a warm start for the
//! non-nominal steps of a robot held at `x*` under noise (not a formula of the paper).
//!
//! In the target's frame, with the offset `(a, b, phi)` along the target heading, across it and
//! in heading, the unicycle (1) is `a' = u1 cos phi`, `b' = u1 sin phi`, `phi' = u2`. Under the
//! dilation `(a, b, phi, u1, u2) -> (s a, s^2 b, s phi, s u1, s u2)` its leading order
//! `a' = u1`, `b' = u1 phi`, `phi' = u2` is invariant, and the stage costs (8) and `l_phi` are
//! `s^2` times their leading order (the `b` terms of `Q` are of order `s^3` and `s^4`). So near
//! `x*` OCP (18) is, up to relative terms of order `s^2`, the problem
//!
//! `min_u  J(u, p)  s.t.  a_M = phi_M = 0 (linear in u),  b_0 + Y(u, p) = 0`,
//!
//! with `p = (a_0, phi_0)`, `J` a convex quadratic (the exact integral of the leading-order
//! stage costs over each step of the zero-order hold) and `Y(u, p) = sum_k (dt u1_k phi_k +
//! dt^2 u1_k u2_k / 2)` the lateral displacement, a quadratic form: a quadratic program with one
//! quadratic equality constraint (a generalized trust-region subproblem). Its global minimum is
//! the stationary point `u(nu)` of the Lagrangian whose multiplier `nu` keeps `H + nu B` positive
//! semidefinite and meets the constraint (Moré, *Generalizations of the trust region problem*,
//! 1993). After the linear constraints are eliminated and `H` and `B` are diagonalized together
//! (once, in [`NearTarget::new`]), `u(nu)` and the constraint are sums of scalar rational terms
//! and `nu` is the root of a decreasing function on an interval, found by a safeguarded Newton
//! iteration (or, in the hard case of a nearly pure lateral offset, an end of the interval with
//! a maneuver along the extreme eigenvector): a few microseconds per step, no allocation.
//!
//! The SQP refines the prediction on the full OCP and the step is certified as every warm step is
//! (the prediction only changes where the SQP starts).

use crate::cost::StageKind;
use crate::model::{Input, State};
use crate::ocp::Ocp;
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

/// Most Newton or bisection steps of the secular equation (each halves the bracket at least
/// when Newton is not taken: 200 bisections reach any f64 root).
const SECULAR_ITERATIONS: usize = 200;

/// `|1 + nu mu_i|` below which an eigenvalue counts as equal to the extreme one in the hard
/// case ([`NearTarget::hard_case`]).
const HARD_CASE_GAP: f64 = 1e-12;

/// The hard case is taken only where the secular iteration closed in on a pole: some
/// `1 + nu mu_i` at most this (an iteration that stopped elsewhere gives no prediction).
const HARD_CASE_POLE: f64 = 1e-3;

/// The secular equation counts as solved when `|psi|` is below this fraction of its terms'
/// scale (`|b_0|`, the constant part of `Y` and the magnitude of its other terms).
const SECULAR_RELTOL: f64 = 1e-13;

/// The leading-order problem of an OCP near its target, diagonalized.
#[derive(Debug, Clone)]
pub(crate) struct NearTarget {
    /// Steps `M = N + 4`.
    m: usize,
    /// Target heading (cosine, sine) and the target.
    cos_t: f64,
    sin_t: f64,
    target: State,
    /// `u = K p + T w_hat` (K is `n x 2`, T is `n x r`, `n = 2M`, `r = n - 2`).
    k: DMatrix<f64>,
    t: DMatrix<f64>,
    /// `g_hat = G_hat p`, `c_hat = C_hat p` (`r x 2`).
    g_hat: DMatrix<f64>,
    c_hat: DMatrix<f64>,
    /// The generalized eigenvalues of `(B_r, H_r)`.
    mu: DVector<f64>,
    /// The interval `(-1 / mu_max, -1 / mu_min)` of the multipliers that keep `H + nu B`
    /// positive semidefinite.
    ends: (f64, f64),
    /// The constant part of `Y` after elimination: `p' S_e p`.
    s_e: Matrix2<f64>,
    /// Buffers of one prediction.
    gh: DVector<f64>,
    ch: DVector<f64>,
    wh: DVector<f64>,
    u: DVector<f64>,
}

/// `int_0^h (r1 + t s1)(r2 + t s2)' dt`, added to `m` (times `w`), symmetrized.
fn add_integral(
    m: &mut DMatrix<f64>,
    w: f64,
    h: f64,
    (r1, s1): (&DVector<f64>, &DVector<f64>),
    (r2, s2): (&DVector<f64>, &DVector<f64>),
) {
    let mut o = r1 * r2.transpose() * h;
    o += (r1 * s2.transpose() + s1 * r2.transpose()) * (0.5 * h * h);
    o += s1 * s2.transpose() * (h * h * h / 3.0);
    *m += (&o + o.transpose()) * (0.5 * w);
}

impl NearTarget {
    /// Build the leading-order problem of `ocp` and diagonalize it. `None` if the reduced cost
    /// is not positive definite (it is for every valid OCP: `R` is).
    pub(crate) fn new(ocp: &Ocp) -> Option<Self> {
        let m = ocp.steps();
        let n = 2 * m;
        let r = n - 2;
        let dt = ocp.model().dt();
        let target = *ocp.target();
        let (sin_t, cos_t) = target[2].sin_cos();
        let q = ocp.cost().q();
        let rw = ocp.cost().r();
        // Q in the target frame, leading order: the a-a, a-phi and phi-phi entries
        let q_aa =
            cos_t * cos_t * q[(0, 0)] + 2.0 * cos_t * sin_t * q[(0, 1)] + sin_t * sin_t * q[(1, 1)];
        let q_ap = cos_t * q[(0, 2)] + sin_t * q[(1, 2)];
        let q_pp = q[(2, 2)];
        // z = (u_0, ..., u_{M-1}, a_0, phi_0); J = z' Jz z, Y = z' S z
        let nz = n + 2;
        let unit = |i: usize| {
            let mut e = DVector::zeros(nz);
            e[i] = 1.0;
            e
        };
        let mut jz = DMatrix::zeros(nz, nz);
        let mut sz = DMatrix::zeros(nz, nz);
        let mut alpha = unit(n);
        let mut phi = unit(n + 1);
        let zero = DVector::zeros(nz);
        for k in 0..m {
            let (ev, ew) = (unit(2 * k), unit(2 * k + 1));
            // a(t) = a_k + t u1_k, phi(t) = phi_k + t u2_k over the step
            let a = (&alpha, &ev);
            let f = (&phi, &ew);
            add_integral(&mut jz, q_aa, dt, a, a);
            add_integral(&mut jz, 2.0 * q_ap, dt, a, f);
            add_integral(&mut jz, q_pp, dt, f, f);
            let c = match ocp.stage_kind(k) {
                StageKind::Regular => dt,
                StageKind::Terminal => (1.0 + ocp.cost().beta()) * dt,
            };
            for i in 0..2 {
                for j in 0..2 {
                    jz[(2 * k + i, 2 * k + j)] += c * rw[(i, j)];
                }
            }
            // b_{k+1} - b_k = u1_k (dt phi_k + dt^2/2 u2_k)
            let lat = &phi * dt + &ew * (0.5 * dt * dt);
            add_integral(&mut sz, 1.0 / dt, dt, (&ev, &zero), (&lat, &zero));
            alpha += &ev * dt;
            phi += &ew * dt;
        }
        // J = 1/2 z' Hz z with Hz = 2 Jz; Y = 1/2 z' Bz z with Bz = 2 S
        let hz = jz * 2.0;
        let bz = sz * 2.0;
        let h = hz.view((0, 0), (n, n)).into_owned();
        let g = hz.view((0, n), (n, 2)).into_owned();
        let b = bz.view((0, 0), (n, n)).into_owned();
        let c = bz.view((0, n), (n, 2)).into_owned();
        // a_M = a_0 + dt sum u1 = 0, phi_M = phi_0 + dt sum u2 = 0: u = K p + Z w, the last
        // step's inputs taking up the rest
        let mut kk = DMatrix::zeros(n, 2);
        kk[(n - 2, 0)] = -1.0 / dt;
        kk[(n - 1, 1)] = -1.0 / dt;
        let mut z = DMatrix::zeros(n, r);
        for j in 0..r {
            z[(j, j)] = 1.0;
            z[(n - 2 + j % 2, j)] = -1.0;
        }
        let h_r = z.transpose() * &h * &z;
        let b_r = z.transpose() * &b * &z;
        let p_g = z.transpose() * (&h * &kk + &g);
        let p_c = z.transpose() * (&b * &kk + &c);
        let kbk = kk.transpose() * &b * &kk;
        let kc = kk.transpose() * &c;
        let s_e = Matrix2::new(
            0.5 * kbk[(0, 0)] + kc[(0, 0)],
            0.5 * (kbk[(0, 1)] + kc[(0, 1)] + kc[(1, 0)]),
            0.5 * (kbk[(1, 0)] + kc[(0, 1)] + kc[(1, 0)]),
            0.5 * kbk[(1, 1)] + kc[(1, 1)],
        );
        // H_r = L L'; L^-1 B_r L^-T = V diag(mu) V'; w = L^-T V w_hat
        let chol = h_r.cholesky()?;
        let l = chol.l();
        let l_inv = l.clone().try_inverse()?;
        let mm = &l_inv * b_r * l_inv.transpose();
        let mm = (&mm + mm.transpose()) * 0.5;
        let eig = mm.symmetric_eigen();
        let v = eig.eigenvectors;
        let t = z * l_inv.transpose() * &v;
        let g_hat = v.transpose() * &l_inv * p_g;
        let c_hat = v.transpose() * &l_inv * p_c;
        if !(t
            .iter()
            .chain(g_hat.iter())
            .chain(c_hat.iter())
            .all(|x| x.is_finite())
            && eig.eigenvalues.iter().all(|x| x.is_finite()))
        {
            return None;
        }
        // H + nu B >= 0 on [lo, hi] (B is indefinite: both ends finite)
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for &mu in eig.eigenvalues.iter() {
            if mu > 0.0 {
                lo = lo.max(-1.0 / mu);
            } else if mu < 0.0 {
                hi = hi.min(-1.0 / mu);
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        Some(Self {
            m,
            cos_t,
            sin_t,
            target,
            k: kk,
            t,
            g_hat,
            c_hat,
            mu: eig.eigenvalues,
            ends: (lo, hi),
            s_e,
            gh: DVector::zeros(r),
            ch: DVector::zeros(r),
            wh: DVector::zeros(r),
            u: DVector::zeros(n),
        })
    }

    /// The offset of `x` from the target in the target's frame: `(a, b, phi)`.
    pub(crate) fn offset(&self, x: &State) -> State {
        let (dx, dy) = (x[0] - self.target[0], x[1] - self.target[1]);
        State::new(
            self.cos_t * dx + self.sin_t * dy,
            -self.sin_t * dx + self.cos_t * dy,
            x[2] - self.target[2],
        )
    }

    /// `psi(nu)` (the constraint's value at `u(nu)`), its derivative and the magnitude of its
    /// terms (the sum of their absolute values); fills `wh`.
    fn secular(&mut self, nu: f64, constant: f64) -> (f64, f64, f64) {
        let (mut psi, mut dpsi, mut size) = (constant, 0.0, 0.0);
        for i in 0..self.mu.len() {
            let (g, c, mu) = (self.gh[i], self.ch[i], self.mu[i]);
            let den = 1.0 + nu * mu;
            let w = -(g + nu * c) / den;
            self.wh[i] = w;
            psi += 0.5 * mu * w * w + c * w;
            size += (0.5 * mu * w * w).abs() + (c * w).abs();
            let num = c - mu * g;
            dpsi -= num * num / (den * den * den);
        }
        (psi, dpsi, size)
    }

    /// The hard case of the trust-region subproblem (Moré 1993): the multiplier sits at an end
    /// `nu_e` of the interval, where `1 + nu_e mu_e = 0` for an extreme eigenvalue `mu_e`; the
    /// other components of `w_hat` follow from `nu_e`, the free component `e` solves the
    /// constraint (a quadratic in it; of its two roots the one of lower cost). A pure lateral
    /// offset is such a case (`g_hat = c_hat = 0`: a maneuver along the extreme eigenvector),
    /// and a nearly pure one nearly (its root lies within rounding of the pole). False if the
    /// constraint has no real root there. Fills `wh`.
    fn hard_case(&mut self, nu_e: f64, constant: f64) -> bool {
        let Some(e) = (0..self.mu.len()).min_by(|&i, &j| {
            (1.0 + nu_e * self.mu[i])
                .abs()
                .total_cmp(&(1.0 + nu_e * self.mu[j]).abs())
        }) else {
            return false;
        };
        let mut rest = constant;
        for i in 0..self.mu.len() {
            let den = 1.0 + nu_e * self.mu[i];
            // the extreme eigenvalue, and any equal to it: free components, set to zero but one
            if i == e || den.abs() <= HARD_CASE_GAP {
                self.wh[i] = 0.0;
                continue;
            }
            let (g, c, mu) = (self.gh[i], self.ch[i], self.mu[i]);
            let w = -(g + nu_e * c) / den;
            self.wh[i] = w;
            rest += 0.5 * mu * w * w + c * w;
        }
        let (a, b) = (0.5 * self.mu[e], self.ch[e]);
        let disc = b * b - 4.0 * a * rest;
        if a == 0.0 || disc.is_nan() || disc < 0.0 {
            return false;
        }
        // the two roots without cancellation: q / a and rest / q
        let q = -0.5 * (b + b.signum() * disc.sqrt());
        let roots = [q / a, if q == 0.0 { 0.0 } else { rest / q }];
        let g = self.gh[e];
        let cost = |t: f64| 0.5 * t * t + g * t;
        let t = if cost(roots[1]) < cost(roots[0]) {
            roots[1]
        } else {
            roots[0]
        };
        self.wh[e] = t;
        t.is_finite()
    }

    /// The leading-order optimal inputs from `x` into `out` (`N + 4` of them). Where the
    /// secular equation has no root inside the interval (or none resolved to
    /// [`SECULAR_RELTOL`] within [`SECULAR_ITERATIONS`] steps), the hard case. `None` when `x` is
    /// the target or the hard case's quadratic has no real root: the SQP then starts as it
    /// would without the prediction.
    pub(crate) fn predict(&mut self, x: &State, out: &mut [Input]) -> Option<()> {
        debug_assert_eq!(out.len(), self.m);
        let o = self.offset(x);
        let p = Vector2::new(o[0], o[2]);
        let b0 = o[1];
        for i in 0..self.mu.len() {
            self.gh[i] = self.g_hat[(i, 0)] * p[0] + self.g_hat[(i, 1)] * p[1];
            self.ch[i] = self.c_hat[(i, 0)] * p[0] + self.c_hat[(i, 1)] * p[1];
        }
        let constant = b0 + (p.transpose() * self.s_e * p)[0];
        if b0 == 0.0 && p == Vector2::zeros() {
            return None;
        }
        let (end_lo, end_hi) = self.ends;
        let (mut lo, mut hi) = self.ends;
        // safeguarded Newton on the decreasing psi, bracketed in (lo, hi)
        let mut nu = 0.0;
        let mut solved = false;
        for _ in 0..SECULAR_ITERATIONS {
            let (psi, dpsi, size) = self.secular(nu, constant);
            if !psi.is_finite() {
                break;
            }
            let scale = b0.abs() + constant.abs() + size;
            if psi.abs() <= SECULAR_RELTOL * scale.max(f64::MIN_POSITIVE) {
                solved = true;
                break;
            }
            if psi > 0.0 {
                lo = nu;
            } else {
                hi = nu;
            }
            let newton = nu - psi / dpsi;
            let next = if dpsi < 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if next == nu || next <= lo || next >= hi {
                break;
            }
            nu = next;
        }
        // no root resolved inside: the hard case at the end the bracket closed in on (the root
        // lies beyond it, or within rounding of its pole), if it did close in on one
        if !solved {
            let (mu_min, mu_max) = (self.mu.min(), self.mu.max());
            let (den_hi, den_lo) = (1.0 + nu * mu_min, 1.0 + nu * mu_max);
            if den_hi.min(den_lo) > HARD_CASE_POLE {
                return None;
            }
            let end = if den_hi < den_lo { end_hi } else { end_lo };
            if !self.hard_case(end, constant) {
                return None;
            }
        }
        // u = K p + T w_hat
        self.u.gemv(1.0, &self.t, &self.wh, 0.0);
        for (k, u) in out.iter_mut().enumerate() {
            for j in 0..2 {
                u[j] = self.u[2 * k + j]
                    + self.k[(2 * k + j, 0)] * p[0]
                    + self.k[(2 * k + j, 1)] * p[1];
            }
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ocp::OcpSpec;

    /// Dilation of the target-frame offset and of the inputs.
    fn dilate(nt: &NearTarget, o: &State, s: f64) -> State {
        let (a, b, phi) = (s * o[0], s * s * o[1], s * o[2]);
        let t = nt.target;
        State::new(
            t[0] + nt.cos_t * a - nt.sin_t * b,
            t[1] + nt.sin_t * a + nt.cos_t * b,
            t[2] + phi,
        )
    }

    #[test]
    fn the_prediction_reaches_the_target_and_scales_as_the_dilation() {
        let ocp = Ocp::new(OcpSpec::pentagon(2)).unwrap();
        let mut nt = NearTarget::new(&ocp).unwrap();
        let m = ocp.steps();
        let o = State::new(0.02, -0.0007, 0.03);
        let mut u = vec![Input::zeros(); m];
        let mut us = vec![Input::zeros(); m];
        for s in [1.0, 1e-1, 1e-2] {
            let x = dilate(&nt, &o, s);
            nt.predict(&x, &mut u).unwrap();
            let xs = ocp.model().rollout(&x, &u);
            let miss = nt.offset(&xs[m]);
            // the exact model misses x* by the terms of order s^3 the leading order drops
            assert!(miss[0].abs() <= 1e-2 * s * s * s && miss[2].abs() <= 1e-12 * s);
            assert!(miss[1].abs() <= 1e-2 * s * s * s, "{miss:?} at {s}");
            let x2 = dilate(&nt, &o, 2.0 * s);
            nt.predict(&x2, &mut us).unwrap();
            for (a, b) in u.iter().zip(&us) {
                assert!((b - a * 2.0).amax() <= 1e-12 * s, "{a} {b}");
            }
        }
    }

    /// Against the cold multistart of the full OCP (an independent global search) at offsets of
    /// the size a robot hovers at under noise: the prediction is the optimum up to the terms of
    /// order `s^2` the leading order drops (the dilation test above pins the leading order
    /// itself).
    #[test]
    fn the_prediction_is_the_cold_optimum_near_the_target() {
        use crate::controller::{Controller, ControllerSettings};
        let mut uniform = crate::test_support::uniform_source(0x6e74u64);
        // a target heading, unequal position weights (pentagon) and cross terms of Q
        let tilted = OcpSpec {
            target: State::new(0.3, -0.2, 0.4),
            q: nalgebra::Matrix3::new(1.0, 0.2, 0.1, 0.2, 1.5, -0.05, 0.1, -0.05, 0.3),
            ..OcpSpec::paper(2)
        };
        for spec in [
            OcpSpec::paper(1),
            OcpSpec::paper(5),
            OcpSpec::pentagon(3),
            tilted,
        ] {
            let mut ctrl = Controller::new(spec, ControllerSettings::default()).unwrap();
            let mut nt = NearTarget::new(ctrl.ocp()).unwrap();
            let m = ctrl.ocp().steps();
            let mut u = vec![Input::zeros(); m];
            let (mut close, mut worst_cost) = (0, 0.0_f64);
            let trials = 10;
            for _ in 0..trials {
                let s = 0.01 + 0.04 * uniform();
                let o = State::new(
                    s * (2.0 * uniform() - 1.0),
                    s * s * (2.0 * uniform() - 1.0),
                    s * (2.0 * uniform() - 1.0),
                );
                let x = dilate(&nt, &o, 1.0);
                let sol = ctrl.solve(&x).unwrap();
                nt.predict(&x, &mut u).unwrap();
                let size = sol.inputs.iter().fold(0.0_f64, |a, v| a.max(v.amax()));
                let err = sol
                    .inputs
                    .iter()
                    .zip(&u)
                    .fold(0.0_f64, |a, (p, q)| a.max((p - q).amax()));
                close += usize::from(err <= 1e-2 * size);
                let (e, _) = ctrl.ocp().evaluate(&x, &u).unwrap();
                worst_cost = worst_cost.max((e.cost - sol.cost).abs() / sol.cost);
            }
            // a mirror image of the optimum (the other of two maneuvers of equal leading-order
            // cost) may differ in its inputs, never in its cost
            assert!(
                close >= trials - 1,
                "{close} of {trials} predictions at the optimum"
            );
            assert!(
                worst_cost <= 1e-3,
                "prediction's cost {worst_cost:e} off the optimum"
            );
        }
    }

    /// The hard case: a pure lateral offset (no root of the secular equation inside the
    /// interval) and nearly pure ones (a root within rounding of the pole), both signs, and the
    /// pure longitudinal and heading offsets on either side of it: each prediction costs the
    /// cold optimum up to the leading order's error (the optimum of a pure lateral offset is one
    /// of two mirror-image maneuvers, so the costs are compared, not the inputs) and reaches x*
    /// to third order.
    #[test]
    fn the_hard_case_of_a_lateral_offset_is_predicted_too() {
        use crate::controller::{Controller, ControllerSettings};
        for spec in [OcpSpec::paper(1), OcpSpec::pentagon(3)] {
            let mut ctrl = Controller::new(spec, ControllerSettings::default()).unwrap();
            let mut nt = NearTarget::new(ctrl.ocp()).unwrap();
            let m = ctrl.ocp().steps();
            let mut u = vec![Input::zeros(); m];
            for o in [
                [0.0, 1e-3, 0.0],
                [0.0, -1e-3, 0.0],
                [1e-12, 1e-3, 0.0],
                [1e-9, -1e-3, 1e-9],
                [1e-6, 1e-3, 0.0],
                [0.0, 1e-3, -1e-6],
                [0.0, 0.0, 1e-2],
                [-1e-2, 0.0, 0.0],
            ] {
                let x = dilate(&nt, &State::new(o[0], o[1], o[2]), 1.0);
                assert!(nt.predict(&x, &mut u).is_some(), "no prediction at {o:?}");
                let sol = ctrl.solve(&x).unwrap();
                let (e, states) = ctrl.ocp().evaluate(&x, &u).unwrap();
                let gap = (e.cost - sol.cost) / sol.cost;
                // relative error of the leading order: of the order of s^2 = |b| (the dropped
                // lateral weight; 2e-3 at the pentagon's Q)
                assert!(
                    gap.abs() <= 5e-3,
                    "{o:?}: prediction {:e}, optimum {:e}",
                    e.cost,
                    sol.cost
                );
                let miss = nt.offset(&states[m]).amax();
                let size = o[0].abs().max(o[2].abs()).max(o[1].abs().sqrt());
                assert!(
                    miss <= 4.0 * size.powi(3),
                    "{o:?}: the prediction misses x* by {miss:e}"
                );
            }
        }
    }
}
