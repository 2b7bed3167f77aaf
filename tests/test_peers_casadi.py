"""Tests of the independent CasADi formulation of OCP (18) in ``tmpc/peers.py``.

They need only casadi, numpy and scipy: ``peers.py`` is loaded from its file, so neither
tmpc's Rust extension nor the package ``__init__`` is imported.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

_PEERS_PATH = Path(__file__).resolve().parents[1] / "studies" / "tmpc_studies" / "peers.py"


def _load_peers():
    name = "tmpc_peers_standalone"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, _PEERS_PATH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


P = _load_peers()
PAPER = P.paper_setup()
SECOND = P.second_setup()


def _ode(t, x, u):
    """Kinematics (1): x' = (u1 cos x3, u1 sin x3, u2)."""
    return [u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), u[1]]


def _ode_solution(x, u, t_end):
    sol = solve_ivp(
        _ode, (0.0, t_end), x, args=(u,), method="DOP853", rtol=1e-13, atol=1e-14
    )
    assert sol.success
    return sol.y[:, -1]


# A function f_ca(x, u) built from the symbolic (CasADi) code path.
_xs = ca.SX.sym("x", 3)
_us = ca.SX.sym("u", 2)
F_CA = ca.Function("f", [_xs, _us], [P.f(PAPER, _xs, _us)])
L_CA = ca.Function("l", [_xs, _us], [P.stage_cost(PAPER, _xs, _us)])
LPHI_CA = ca.Function("lphi", [_xs, _us], [P.stage_cost_phi(PAPER, _xs, _us)])
G_CA = ca.Function("g", [_xs, _us], [P.g_point(PAPER, _xs, _us)])

# Inputs over the allowed range: D allows |u2| <= eta pi / dt; terminal steps allow large u1.
U2MAX = PAPER.u2_max
TEST_INPUTS = [
    (0.25, 0.0),
    (-0.2, 0.0),
    (3.0, 0.0),
    (0.1, 1e-12),
    (0.1, -1e-9),
    (0.3, 1e-6),
    (0.2, 2 * 0.05 / PAPER.dt * 0.999),
    (0.2, 2 * 0.05 / PAPER.dt * 1.001),  # around the Taylor switch
    (0.0, 2.0),
    (0.15, -3.0),
    (-6.0, 0.5),
    (11.0, -0.01),
    (0.2, U2MAX),
    (-0.2, -U2MAX),
]
TEST_STATES = [(-1.5, 1.5, 0.5 * math.pi), (0.3, -0.7, -2.5), (1.9, 1.2, 3.1)]


@pytest.mark.parametrize("u", TEST_INPUTS)
@pytest.mark.parametrize("x", TEST_STATES)
def test_f_matches_ode(x, u):
    ref = _ode_solution(np.array(x), np.array(u), PAPER.dt)
    got_ca = np.array(F_CA(x, u)).ravel()
    got_np = P.f(PAPER, np.array(x), np.array(u))
    assert np.max(np.abs(got_ca - ref)) <= 1e-10
    assert np.max(np.abs(got_np - ref)) <= 1e-10


def test_xi_intermediate_times_match_ode():
    x = np.array([0.2, -0.4, 1.0])
    u = np.array([0.7, 2.5])
    for t in (0.0, 0.1, 0.37, 0.5):
        ref = _ode_solution(x, u, t) if t > 0 else x
        assert np.max(np.abs(P.xi(t, x, u) - ref)) <= 1e-10


def test_sinc_tanc_smooth_and_accurate():
    a = ca.SX.sym("a")
    fs = ca.Function(
        "s", [a], [P.sinc(a), ca.gradient(P.sinc(a), a), ca.hessian(P.sinc(a), a)[0]]
    )
    ft = ca.Function(
        "t", [a], [P.tanc(a), ca.gradient(P.tanc(a), a), ca.hessian(P.tanc(a), a)[0]]
    )

    def sinc_ref(v):  # value, first and second derivative in closed form
        if v == 0:
            return 1.0, 0.0, -1.0 / 3.0
        s, c = math.sin(v), math.cos(v)
        return s / v, (v * c - s) / v**2, (-(v**2) * s - 2 * v * c + 2 * s) / v**3

    def tanc_ref(v):
        if v == 0:
            return 1.0, 0.0, 2.0 / 3.0
        t = math.tan(v)
        sec2 = 1 + t * t
        d1 = (v * sec2 - t) / v**2
        d2 = (2 * v**2 * sec2 * t - 2 * v * sec2 + 2 * t) / v**3
        return t / v, d1, d2

    # away from 0 the closed forms are accurate; compare on both sides of the switch
    for v in (0.0, 1e-8, 0.01, 0.049, 0.051, 0.3, 1.0, 1.4):
        got = [float(z) for z in fs(v)]
        ref = sinc_ref(v) if v == 0 or v > 0.04 else None
        if ref is not None:
            assert np.allclose(got, ref, rtol=1e-10, atol=1e-10), (v, got, ref)
        got = [float(z) for z in ft(v)]
        ref = tanc_ref(v) if v == 0 or v > 0.04 else None
        if ref is not None:
            assert np.allclose(got, ref, rtol=1e-10, atol=1e-10), (v, got, ref)
    # continuity of value and derivatives across the Taylor switch at 0.05
    for fn in (fs, ft):
        lo = np.array([float(z) for z in fn(0.05 - 1e-12)])
        hi = np.array([float(z) for z in fn(0.05 + 1e-12)])
        assert np.max(np.abs(lo - hi)) <= 1e-11
    # no NaN at exactly 0 in any derivative
    for fn in (fs, ft):
        assert all(math.isfinite(float(z)) for z in fn(0.0))


def test_dynamics_jacobian_matches_finite_differences():
    J = ca.Function(
        "J", [_xs, _us], [ca.jacobian(P.f(PAPER, _xs, _us), ca.vertcat(_xs, _us))]
    )
    for x in TEST_STATES:
        for u in [(0.2, 0.0), (0.2, 1e-7), (1.0, 3.0)]:
            z0 = np.r_[x, u]
            num = np.zeros((3, 5))
            h = 1e-6
            for i in range(5):
                e = np.zeros(5)
                e[i] = h
                num[:, i] = (
                    P.f(PAPER, (z0 + e)[:3], (z0 + e)[3:])
                    - P.f(PAPER, (z0 - e)[:3], (z0 - e)[3:])
                ) / (2 * h)
            assert np.max(np.abs(np.array(J(x, u)) - num)) <= 1e-8


def _cost_quad(setup, x, u, phi=False):
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)

    def integrand(t):
        e = _closed_form_xi(t, x, u) - setup.target
        return float(e @ setup.Q @ e)

    val, _ = quad(integrand, 0.0, setup.dt, epsabs=0.0, epsrel=1e-13, limit=200)
    extra = (1 + (setup.beta if phi else 0.0)) * setup.dt * float(u @ setup.R @ u)
    return val + extra


def _closed_form_xi(t, x, u):
    """(6)/(7) of the paper, written independently of peers.xi."""
    if abs(u[1]) < 1e-300:
        return x + t * u[0] * np.array([math.cos(x[2]), math.sin(x[2]), 0.0])
    # (6) with the differences of sines/cosines written as products (no cancellation)
    r = u[0] / u[1]
    h = t * u[1]
    c = 2 * math.sin(h / 2)
    return x + np.array(
        [r * c * math.cos(x[2] + h / 2), r * c * math.sin(x[2] + h / 2), h]
    )


@pytest.mark.parametrize(
    "u", [u for u in TEST_INPUTS if abs(u[1]) == 0 or abs(u[1]) > 1e-3]
)
@pytest.mark.parametrize("x", TEST_STATES)
def test_stage_cost_matches_quad(x, u):
    for fn, phi in ((L_CA, False), (LPHI_CA, True)):
        ref = _cost_quad(PAPER, x, u, phi)
        got = float(fn(x, u))
        assert abs(got - ref) <= 1e-12 * abs(ref), (got, ref)
    got_np = P.stage_cost(PAPER, np.array(x), np.array(u))
    assert abs(got_np - _cost_quad(PAPER, x, u)) <= 1e-12 * _cost_quad(PAPER, x, u)


def test_stage_cost_second_setup_matches_quad():
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = np.r_[rng.uniform(-3, 1.5, 2), rng.uniform(-3, 4)]
        u = np.array([rng.uniform(-8, 8), rng.uniform(-SECOND.u2_max, SECOND.u2_max)])
        ref = _cost_quad(SECOND, x, u, phi=True)
        got = P.stage_cost_phi(SECOND, x, u)
        assert abs(got - ref) <= 1e-12 * abs(ref)


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def test_g_point_is_tangent_intersection():
    """g of (12) is the intersection of the arc's tangents at t = 0 and t = dt (Lemma 1)."""
    x = np.array([0.1, -0.3, 0.7])
    for u in ([0.4, 1.5], [-0.3, -2.0], [0.5, 1e-9]):
        u = np.array(u)
        gp = np.array(G_CA(x, u)).ravel()
        x1 = P.f(PAPER, x, u)
        d0 = np.array([math.cos(x[2]), math.sin(x[2])])
        d1 = np.array([math.cos(x1[2]), math.sin(x1[2])])
        # gp - x is along d0 and x1 - gp is along d1
        assert abs(_cross(d0, gp - x[:2])) <= 1e-12
        assert abs(_cross(d1, x1[:2] - gp)) <= 1e-9


def test_setups_are_consistent():
    for s in (PAPER, SECOND):
        assert s.in_workspace(s.target)
        assert np.all(s.A @ s.vertices.T <= s.bvec[:, None] + 1e-12)
    starts = P.random_starts(SECOND, 60, seed=1)
    assert len(starts) == 60
    for x0 in starts:
        assert SECOND.in_workspace(x0[:2])
        assert abs(x0[2] - SECOND.target[2]) <= math.pi
    # fixed seed: reproducible
    assert np.array_equal(
        np.array(starts), np.array(P.random_starts(SECOND, 60, seed=1))
    )
    assert not SECOND.box and PAPER.box == (-2.0, 2.0, -2.0, 2.0)


@pytest.mark.parametrize("setup", [PAPER, SECOND], ids=["paper", "second"])
def test_structured_guesses_are_feasible(setup):
    starts = P.paper_starts() if setup is PAPER else P.random_starts(setup, 15, seed=2)
    for x0 in starts:
        guesses = [
            g for g in P.initial_guesses(setup, 2, x0) if g[0].startswith("zeros")
        ]
        assert guesses
        for _, u, x in guesses:
            viol = P.constraint_violation(setup, 2, x0, u, x)
            assert viol["max"] <= 1e-12, viol


def _independent_check(setup, horizon, x0, u, x, tol):
    """Every constraint of (18), checked with this file's own code (ODE solver included)."""
    M = horizon + 4
    rob = setup.robot
    assert u.shape == (M, 2) and x.shape == (M + 1, 3)
    assert np.max(np.abs(x[0] - x0)) <= tol
    assert np.max(np.abs(x[M] - setup.target)) <= tol  # terminal equality
    for k in range(M):
        ref = _ode_solution(x[k], u[k], setup.dt)
        assert np.max(np.abs(x[k + 1] - ref)) <= 1e-8
        assert abs(u[k, 1]) <= setup.u2_max + tol  # D
        if k < horizon:  # U
            assert (
                2 * abs(u[k, 0]) + rob.track_width * abs(u[k, 1])
                <= rob.speed_bound + tol
            )
        if 1 <= k:  # X and E for x_1..x_{M-1}
            assert np.all(setup.A @ x[k, :2] <= setup.bvec + tol)
            assert abs(x[k, 2] - setup.target[2]) <= math.pi + tol
        ux, uy = u[k]
        s = (
            setup.dt
            * ux
            / 2
            * (
                math.tan(setup.dt * uy / 2) / (setup.dt * uy / 2)
                if abs(uy) > 1e-12
                else 1.0
            )
        )
        gp = x[k, :2] + s * np.array([math.cos(x[k, 2]), math.sin(x[k, 2])])
        assert np.all(setup.A @ gp <= setup.bvec + tol)
        # Lemma 1: then the continuous-time path stays in C
        for t in np.linspace(0, setup.dt, 11):
            p = _closed_form_xi(t, x[k], u[k])[:2]
            assert np.all(setup.A @ p <= setup.bvec + tol)


@pytest.fixture(scope="module")
def ipopt_paper():
    return {N: P.CasadiOCP(PAPER, N, "ipopt") for N in (1, 5)}


@pytest.mark.parametrize("N", [1, 5])
def test_ipopt_paper_solution_satisfies_all_constraints(ipopt_paper, N):
    for x0 in P.paper_starts():
        r = ipopt_paper[N].solve(x0)
        assert r.success, r.status
        _independent_check(PAPER, N, x0, r.u, r.x, 1e-8)
        # reported value is the objective of (18) at the returned point
        recomputed = sum(
            _cost_quad(PAPER, r.x[k], r.u[k], phi=k >= N) for k in range(N + 4)
        )
        assert abs(r.cost - recomputed) <= 1e-9 * recomputed
        # and it beats the feasible initial guess (24)
        u0, x0g = ipopt_paper[N].default_guess(x0)
        assert r.cost <= P.total_cost(PAPER, N, x0g, u0) + 1e-9


def test_multistart_not_worse_than_plain(ipopt_paper):
    for N, x0 in [(5, P.paper_starts()[1]), (1, P.paper_starts()[0])]:
        ms = P.best_cold(PAPER, N, x0, n_random=6, seed=4, ocp=ipopt_paper[N])
        assert ms.best is not None and ms.plain is not None
        assert ms.best.cost <= ms.plain.cost + 1e-12
        assert ms.best.cost == min(c for _, c, ok in ms.values if ok)
        assert len(ms.values) >= 6 + 3
    # second setup, a few random starts
    ocp = P.CasadiOCP(SECOND, P.SECOND_HORIZON, "ipopt")
    for x0 in P.random_starts(SECOND, 3, seed=11):
        ms = P.best_cold(SECOND, P.SECOND_HORIZON, x0, n_random=3, seed=1, ocp=ocp)
        assert ms.best is not None
        if ms.plain.success:
            assert ms.best.cost <= ms.plain.cost + 1e-12
        _independent_check(SECOND, P.SECOND_HORIZON, x0, ms.best.u, ms.best.x, 1e-8)


@pytest.mark.parametrize("solver", ["fatrop", "sqpmethod"])
def test_other_solvers_reach_ipopt_value(ipopt_paper, solver):
    x0 = P.paper_starts()[0]
    for N in (1, 5):
        ref = ipopt_paper[N].solve(x0)
        ocp = P.CasadiOCP(PAPER, N, solver)
        # same starting point for both: the structured guess that IPOPT used
        r = ocp.solve(x0)
        assert r.success, r.status
        assert abs(r.cost - ref.cost) <= 1e-6 * ref.cost, (r.cost, ref.cost)
        assert r.violation <= 1e-9  # FATROP relaxes bounds by ~1e-8 unless tightened


def test_warm_started_closed_loop_decreases_value():
    """A few steps of the MPC loop (19)-(20): value decrease (25) and feasibility."""
    ctrl = P.CasadiController(PAPER, 1, "ipopt")
    x = P.paper_starts()[2].copy()
    values = []
    for _ in range(6):
        u = ctrl.step(x)
        r = ctrl.last
        assert r.success
        values.append((r.cost, P.stage_cost(PAPER, x, u)))
        x = P.f(PAPER, x, u)
        assert PAPER.in_workspace(x[:2], 1e-9)
    for (v0, l0), (v1, _) in zip(values, values[1:]):
        assert v1 <= v0 - l0 + 1e-6 * v0


def test_shift_solution_keeps_terminal_condition():
    ocp = P.CasadiOCP(PAPER, 1, "ipopt")
    x0 = P.paper_starts()[0]
    r = ocp.solve(x0)
    x1 = P.f(PAPER, x0, r.u[0])
    us, xs = P.shift_solution(PAPER, r.u, r.x, x1)
    assert us.shape == r.u.shape and xs.shape == r.x.shape
    assert np.array_equal(us[-1], np.zeros(2))
    assert np.allclose(xs[-1], PAPER.target) and np.allclose(xs[0], x1)
    assert np.allclose(P.simulate(PAPER, x1, us)[-1], PAPER.target, atol=1e-8)


def _independent_violation(setup, horizon, x0, u, x):
    """Per-family violation of (18), computed with this file's own formulas."""
    M = horizon + 4
    rob = setup.robot
    dyn = 0.0
    for k in range(M):
        dyn = max(
            dyn, float(np.max(np.abs(x[k + 1] - _closed_form_xi(setup.dt, x[k], u[k]))))
        )
    gv = 0.0
    for k in range(M):
        a = setup.dt * u[k, 1] / 2
        tc = math.tan(a) / a if a != 0 else 1.0
        p = x[k, :2] + setup.dt * u[k, 0] / 2 * tc * np.array(
            [math.cos(x[k, 2]), math.sin(x[k, 2])]
        )
        gv = max(gv, float(np.max(setup.A @ p - setup.bvec)))
    return {
        "initial": float(np.max(np.abs(x[0] - x0))),
        "dynamics": dyn,
        "terminal": float(np.max(np.abs(x[M] - setup.target))),
        "U": max(
            0.0,
            max(
                2 * abs(u[k, 0]) + rob.track_width * abs(u[k, 1]) - rob.speed_bound
                for k in range(horizon)
            ),
        ),
        "D": max(0.0, float(np.max(np.abs(u[:, 1]) - setup.u2_max))),
        "C": max(
            0.0,
            max(float(np.max(setup.A @ x[k, :2] - setup.bvec)) for k in range(1, M)),
        ),
        "E": max(0.0, float(np.max(np.abs(x[1:M, 2] - setup.target[2]) - math.pi))),
        "g": max(0.0, gv),
    }


@pytest.mark.parametrize("solver", ["ipopt", "fatrop", "sqpmethod"])
@pytest.mark.parametrize("setup", [PAPER, SECOND], ids=["paper", "second"])
def test_nlp_encodes_every_constraint(setup, solver):
    """The NLP handed to each solver measures every constraint family of (18) exactly."""
    N = 2
    ocp = P.CasadiOCP(setup, N, solver)
    rng = np.random.default_rng(17)
    lo = setup.vertices.min(axis=0) - 0.5
    hi = setup.vertices.max(axis=0) + 0.5
    seen = set()
    for trial in range(40):
        x0 = np.r_[rng.uniform(lo, hi), setup.target[2] + rng.uniform(-4, 4)]
        u = np.c_[
            rng.normal(scale=0.6, size=N + 4),
            rng.normal(scale=0.9 * setup.u2_max, size=N + 4),
        ]
        if (
            trial % 2
        ):  # consistent states: only the inequality families and x_M are violated
            x = P.simulate(setup, x0, u)
        else:
            x = np.c_[
                rng.uniform(lo, hi, size=(N + 5, 2)),
                setup.target[2] + rng.uniform(-4, 4, size=N + 5),
            ]
        x0_given = x[0] + (rng.normal(scale=0.1, size=3) if trial % 4 == 0 else 0.0)
        ref = _independent_violation(setup, N, x0_given, u, x)
        got = ocp.nlp_violation(x0_given, u, x)
        mine = P.constraint_violation(setup, N, x0_given, u, x)
        for fam, v in ref.items():
            assert abs(got[fam] - v) <= 1e-7 * max(1.0, v), (fam, got[fam], v)
            assert abs(mine[fam] - v) <= 1e-9 * max(1.0, v), (fam, mine[fam], v)
            if v > 1e-3:
                seen.add(fam)
    # every family was exercised by some trajectory
    assert seen == set(ref), set(ref) - seen
    # and a feasible trajectory is feasible for the NLP
    x0 = P.paper_starts()[0] if setup is PAPER else P.random_starts(setup, 1, seed=9)[0]
    u_ok, x_ok = ocp.default_guess(x0)
    assert ocp.nlp_violation(x0, u_ok, x_ok)["max"] <= 1e-9
