"""Closed loops of Section VI: the three initial states (26) for N = 1 and N = 5, 60 steps.

Checked at every step: the value decrease (25), inputs in U (4) and D (11), and the
continuous-time constraints between samples; at the end, convergence to the target. The dense
check is repeated here independently of the Rust core with a numpy implementation of (6)/(7).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import tmpc

D = B = 0.1
OMEGA_MAX = 5.0
DT = 0.5
ETA = 0.75
Q = np.diag([1.0, 1.0, 0.2])
R = np.diag([1.5, 0.5])
BETA = 10.0
TARGET = np.array([1.5, 1.5, 0.0])
BOX = 2.0  # C = [-2, 2]^2
STEPS = 60
STARTS = {
    "(-1.5, 1.5, pi/2)": (-1.5, 1.5, math.pi / 2),
    "(-1.5, -1.5, pi)": (-1.5, -1.5, math.pi),
    "(1.5, -1.5, 0)": (1.5, -1.5, 0.0),
}
CASES = [(label, n) for label in STARTS for n in (1, 5)]
SAMPLES_PER_STEP = 100
TOL = 1e-9


def xi_numpy(t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(6), and its limit (7) for u2 -> 0, evaluated at the times ``t``; shape (len(t), 3).

    Written from the paper's formulas, independently of the Rust core (which uses a sinc form).
    For 0 < |u2| < 1e-4 the cancellation in (6) would cost accuracy, so the second-order
    expansion of (6) in u2 is used (truncation error below t^3 |u1| u2^2 / 6 < 1e-10 m).
    """
    t = np.asarray(t, dtype=float)
    x1, x2, x3 = x
    u1, u2 = u
    if u2 == 0.0:  # (7)
        return np.column_stack(
            [x1 + t * u1 * np.cos(x3), x2 + t * u1 * np.sin(x3), np.full_like(t, x3)]
        )
    if abs(u2) < 1e-4:
        return np.column_stack(
            [
                x1 + u1 * (t * np.cos(x3) - 0.5 * t**2 * u2 * np.sin(x3)),
                x2 + u1 * (t * np.sin(x3) + 0.5 * t**2 * u2 * np.cos(x3)),
                x3 + t * u2,
            ]
        )
    th = x3 + t * u2
    return np.column_stack(
        [
            x1 + u1 / u2 * (np.sin(th) - np.sin(x3)),
            x2 + u1 / u2 * (np.cos(x3) - np.cos(th)),
            th,
        ]
    )


Case = tuple[str, int]
Loops = dict[Case, tuple[tmpc.Controller, tmpc.ClosedLoop]]


@pytest.fixture(scope="module")
def loops() -> Loops:
    out: Loops = {}
    robot = tmpc.Robot(wheel_diameter=D, track_width=B, omega_max=OMEGA_MAX)
    ws = tmpc.Workspace.box(xmin=-BOX, xmax=BOX, ymin=-BOX, ymax=BOX)
    for label, n in CASES:
        ctrl = tmpc.Controller(
            robot, ws, target=TARGET, dt=DT, horizon=n, eta=ETA, Q=Q, R=R, beta=BETA
        )
        out[(label, n)] = (
            ctrl,
            tmpc.simulate(ctrl, np.array(STARTS[label]), steps=STEPS),
        )
    return out


def ids(case: Case) -> str:
    return f"{case[0]}-N{case[1]}"


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_shapes_and_start(loops: Loops, case: Case) -> None:
    ctrl, cl = loops[case]
    n = case[1]
    assert cl.x.shape == (STEPS + 1, 3) and cl.u.shape == (STEPS, 2)
    assert cl.value.shape == (STEPS + 1,) and cl.decrease_margin.shape == (STEPS,)
    assert cl.predicted_x.shape == (n + 5, 3) and cl.predicted_u.shape == (n + 4, 2)
    np.testing.assert_array_equal(cl.x[0], STARTS[case[0]])
    assert cl.paths[0] == "cold" and len(cl.paths) == STEPS
    assert np.all(cl.solve_time > 0)
    # V_N(x_0) is the cost of the predicted sequence, which is feasible and applied first
    cost, viol = ctrl.evaluate(cl.x[0], cl.predicted_u)
    assert cost == pytest.approx(cl.value[0], rel=1e-12)
    # within the controller's acceptance tolerance for applied sequences (1e-7, README)
    assert viol <= 1e-7
    np.testing.assert_allclose(cl.u[0], cl.predicted_u[0], rtol=0, atol=0)


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_value_decreases_at_every_step(loops: Loops, case: Case) -> None:
    """(25): V_N(x_{k+1}) <= V_N(x_k) - l(x_k, u_k), up to round-off."""
    ctrl, cl = loops[case]
    v = cl.value
    # the margins are what they claim to be, with l recomputed from (8)
    stage = np.array([ctrl.stage_cost(cl.x[k], cl.u[k]) for k in range(STEPS)])
    np.testing.assert_allclose(cl.stage_cost, stage, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(
        cl.decrease_margin, v[:-1] - stage - v[1:], rtol=0, atol=1e-12
    )
    floor = -1e-9 * np.maximum(1.0, v[:-1])
    bad = np.flatnonzero(cl.decrease_margin < floor)
    assert bad.size == 0, (
        f"(25) violated at steps {bad.tolist()}: {cl.decrease_margin[bad]}"
    )
    assert np.all(v >= 0)


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_converges_to_the_target(loops: Loops, case: Case) -> None:
    _, cl = loops[case]
    err = np.linalg.norm(cl.x[-1] - TARGET)
    assert err <= 1e-3, f"||x_60 - x*|| = {err:.3e}"


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_applied_inputs_are_admissible(loops: Loops, case: Case) -> None:
    _ctrl, cl = loops[case]
    u = cl.u
    load = 2 * np.abs(u[:, 0]) + B * np.abs(u[:, 1])
    assert np.all(load <= D * OMEGA_MAX + TOL), f"U violated: max load {load.max()}"
    assert np.all(np.abs(u[:, 1]) <= ETA * math.pi / DT + TOL)  # D of (11)
    # wheel speeds (2) of the applied inputs, within the limit omega_max
    w = np.column_stack(
        [(2 * u[:, 0] - B * u[:, 1]) / D, (2 * u[:, 0] + B * u[:, 1]) / D]
    )
    np.testing.assert_allclose(cl.wheel_speeds, w, rtol=1e-14, atol=1e-14)
    assert np.all(np.abs(cl.wheel_speeds) <= OMEGA_MAX + TOL / D)


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_dense_continuous_time_violation(loops: Loops, case: Case) -> None:
    """Between samples the robot stays in C and E: the core's own dense check, and the same
    check here with xi of (6) sampled 100 times per step."""
    _, cl = loops[case]
    assert cl.max_violation <= TOL
    t = np.linspace(0.0, DT, SAMPLES_PER_STEP + 1)
    worst = 0.0
    for k in range(STEPS):
        arc = xi_numpy(t, cl.x[k], cl.u[k])
        # the sampled-data model: the arc ends at the next state
        np.testing.assert_allclose(arc[-1], cl.x[k + 1], rtol=0, atol=1e-9)
        worst = max(
            worst,
            float(np.max(np.abs(arc[:, :2]) - BOX)),  # C = [-2, 2]^2
            float(np.max(np.abs(arc[:, 2] - TARGET[2]) - math.pi)),  # E of (14)
        )
    assert worst <= TOL, f"continuous-time violation {worst:.3e}"


def test_numpy_xi_matches_the_core() -> None:
    """The reference used above agrees with tmpc.xi (including u2 = 0 and tiny u2)."""
    t = np.linspace(0.0, DT, 11)
    for x, u in [
        ((0.1, -0.2, 0.3), (0.2, 0.0)),
        ((0.1, -0.2, 0.3), (0.2, 5e-5)),
        ((0.1, -0.2, 0.3), (-0.2, -3e-3)),
        ((1.0, 1.0, -2.0), (0.1, 4.0)),
    ]:
        ref = xi_numpy(t, np.array(x), np.array(u))
        core = np.array([tmpc.xi(ti, x, u) for ti in t])
        np.testing.assert_allclose(core, ref, rtol=0, atol=1e-10)
