"""The Python API contract of tmpc: shapes, dtypes, argument conversion, errors naming the
argument, heading normalization (Remark 3), GIL release, the package docstring, and the model
functions (6)/(7), (8), (12), Lemma 2 and (21) against independent references."""

from __future__ import annotations

import doctest
from pathlib import Path
import math
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

import numpy as np
import pytest
import tmpc
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp  # type: ignore[import-untyped]

# --- the setup of Section VI --------------------------------------------------------------

D = B = 0.1
OMEGA_MAX = 5.0
DT = 0.5
ETA = 0.75
Q = np.diag([1.0, 1.0, 0.2])
R = np.diag([1.5, 0.5])
BETA = 10.0
TARGET = np.array([1.5, 1.5, 0.0])
STARTS = [
    np.array([-1.5, 1.5, math.pi / 2]),
    np.array([-1.5, -1.5, math.pi]),
    np.array([1.5, -1.5, 0.0]),
]


def robot() -> tmpc.Robot:
    return tmpc.Robot(wheel_diameter=D, track_width=B, omega_max=OMEGA_MAX)


def box() -> tmpc.Workspace:
    return tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)


def controller(horizon: int = 5, **kw: Any) -> tmpc.Controller:
    args: dict[str, Any] = {
        "target": TARGET,
        "dt": DT,
        "horizon": horizon,
        "eta": ETA,
        "Q": Q,
        "R": R,
        "beta": BETA,
    }
    args.update(kw)
    rob = args.pop("robot", None) or robot()
    ws = args.pop("workspace", None) or box()
    return tmpc.Controller(rob, ws, **args)


@pytest.fixture(scope="module")
def ctrl5() -> tmpc.Controller:
    return controller(5)


def assert_f64(a: Any, shape: tuple[int, ...]) -> None:
    assert isinstance(a, np.ndarray)
    assert a.dtype == np.float64
    assert a.shape == shape


# --- the package ---------------------------------------------------------------------------


def test_package_docstring_runs() -> None:
    res = doctest.testmod(tmpc, optionflags=doctest.ELLIPSIS, verbose=False)
    assert res.attempted >= 8
    assert res.failed == 0


def test_all_names_resolve_and_the_library_is_lean() -> None:
    expected = {
        "Robot", "Workspace", "Controller", "Solution", "StepInfo", "ClosedLoop",
        "simulate", "xi", "discretize", "aux_point", "stage_cost", "maneuvers",
        "constants", "setup", "TmpcError", "SolverError",
        "Map", "Navigator", "NavigatorStepInfo", "NavigationLoop",
    }  # fmt: skip
    assert expected == set(tmpc.__all__) - {"__version__"}
    for name in tmpc.__all__:
        assert getattr(tmpc, name) is not None, name
    from tmpc_studies import cli, paper, plots

    assert paper.__name__ == "tmpc_studies.paper" and plots.__name__ == "tmpc_studies.plots"
    assert callable(cli.main)
    with pytest.raises(AttributeError):
        _ = tmpc.no_such_name  # type: ignore[attr-defined]
    # `import tmpc` imports numpy and nothing else of the studies' dependencies; the studies'
    # package imports its heavy dependencies only on use
    code = (
        "import sys, tmpc, tmpc_studies, tmpc_studies.cli, tmpc_studies.peers; "
        "print('matplotlib' in sys.modules, 'casadi' in sys.modules, "
        "'tmpc_studies.plots' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["False", "False", "False"]
    # the installed library holds no study module
    pkg = Path(tmpc.__file__).parent
    assert {p.name for p in pkg.glob("*.py")} == {"__init__.py", "__main__.py"}


def test_exception_hierarchy() -> None:
    assert issubclass(tmpc.TmpcError, ValueError)
    assert issubclass(tmpc.SolverError, RuntimeError)
    assert not issubclass(tmpc.TmpcError, RuntimeError)
    assert not issubclass(tmpc.SolverError, ValueError)
    assert tmpc.TmpcError.__module__ == "tmpc._core"


# --- shapes, dtypes and argument conversion -------------------------------------------------


def test_robot_properties_and_wheel_speeds() -> None:
    rob = robot()
    assert (rob.wheel_diameter, rob.track_width, rob.omega_max) == (D, B, OMEGA_MAX)
    w = rob.wheel_speeds([0.1, 0])  # list with an int
    assert_f64(w, (2,))
    np.testing.assert_allclose(w, [2.0, 2.0], rtol=0, atol=1e-15)
    # (2): omega_1 = (2 u1 - b u2) / d, omega_2 = (2 u1 + b u2) / d
    u = np.array([0.07, -1.3])
    np.testing.assert_allclose(
        rob.wheel_speeds(u),
        [(2 * u[0] - B * u[1]) / D, (2 * u[0] + B * u[1]) / D],
        rtol=1e-15,
    )
    np.testing.assert_allclose(
        rob.input_from_wheel_speeds(rob.wheel_speeds(u)), u, rtol=1e-14
    )
    assert_f64(rob.input_from_wheel_speeds(np.array([1, 2])), (2,))  # int array
    assert "Robot(" in repr(rob)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-10, 10, allow_nan=False),
    st.floats(-10, 10, allow_nan=False),
    st.floats(0.01, 1.0),
    st.floats(0.01, 1.0),
)
def test_wheel_speed_round_trip(u1: float, u2: float, d: float, b: float) -> None:
    rob = tmpc.Robot(wheel_diameter=d, track_width=b, omega_max=1.0)
    back = rob.input_from_wheel_speeds(rob.wheel_speeds([u1, u2]))
    np.testing.assert_allclose(back, [u1, u2], rtol=1e-12, atol=1e-12)


def test_workspace_shapes_and_orientation() -> None:
    ws = box()
    assert_f64(ws.vertices, (4, 2))
    assert_f64(ws.normals, (4, 2))
    assert_f64(ws.offsets, (4,))
    assert len(ws) == 4
    np.testing.assert_allclose(np.linalg.norm(ws.normals, axis=1), 1.0, rtol=1e-15)
    # each vertex lies on the edge it starts (and on the previous one)
    v, n, b = ws.vertices, ws.normals, ws.offsets
    np.testing.assert_allclose(np.sum(n * v, axis=1), b, atol=1e-15)
    np.testing.assert_allclose(
        np.sum(n * np.roll(v, -1, axis=0), axis=1), b, atol=1e-15
    )
    # clockwise input comes back counter-clockwise (positive signed area)
    cw = tmpc.Workspace.polygon([[0, 0], [0, 1], [1, 1], [1, 0]])
    x, y = cw.vertices.T
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) == pytest.approx(1.0)
    assert ws.contains([2, 2]) and ws.contains(np.array([2.0 + 5e-10, 0.0]))
    assert not ws.contains([2.0 + 2e-9, 0.0])
    assert ws.contains([2.1, 0.0], tol=0.2)
    tri = tmpc.Workspace.from_halfspaces(
        np.array([[0, -2], [-1, 0], [1, 1]]), [0, 0, 1]
    )
    np.testing.assert_allclose(
        np.sort(tri.vertices, axis=0),
        np.sort([[0, 0], [1, 0], [0, 1]], axis=0),
        atol=1e-14,
    )
    assert tri.contains([0.25, 0.25]) and not tri.contains([0.6, 0.6])
    same = tmpc.Workspace.from_halfspaces(
        [[1, 0], [0, 1], [-1, 0], [0, -1]], np.array([2, 2, 2, 2])
    )
    np.testing.assert_allclose(
        np.sort(same.vertices, axis=0), np.sort(ws.vertices, axis=0), atol=1e-14
    )


def test_model_function_shapes_accept_lists_and_int_arrays() -> None:
    assert_f64(tmpc.xi(1, [0, 0, 0], [1, 0]), (3,))
    np.testing.assert_allclose(
        tmpc.xi(2, np.array([0, 0, 0]), np.array([1, 0])), [2, 0, 0]
    )
    assert_f64(tmpc.discretize((0, 0, 0), (1, 1), 1), (3,))
    assert_f64(tmpc.aux_point([0, 0, 0], [1, 1], 1), (2,))
    # non-contiguous views are fine
    big = np.arange(12.0).reshape(3, 4) * 0.1
    np.testing.assert_array_equal(
        tmpc.xi(0.3, big[:, 0], big[0, ::2]),
        tmpc.xi(0.3, big[:, 0].copy(), big[0, ::2].copy()),
    )
    c = tmpc.stage_cost(
        [0, 0, 0],
        [1, 0],
        dt=1,
        Q=np.eye(3, dtype=int),
        R=[[1, 0], [0, 1]],
        target=(0, 0, 0),
    )
    assert isinstance(c, float)


def test_controller_properties(ctrl5: tmpc.Controller) -> None:
    c = ctrl5
    assert c.horizon == 5 and isinstance(c.horizon, int)
    assert (c.dt, c.eta, c.beta) == (DT, ETA, BETA)
    assert_f64(c.target, (3,))
    np.testing.assert_array_equal(c.target, TARGET)
    assert_f64(c.Q, (3, 3))
    assert_f64(c.R, (2, 2))
    np.testing.assert_array_equal(c.Q, Q)
    np.testing.assert_array_equal(c.R, R)
    assert isinstance(c.robot, tmpc.Robot) and c.robot.omega_max == OMEGA_MAX
    assert isinstance(c.workspace, tmpc.Workspace)
    np.testing.assert_array_equal(c.workspace.vertices, box().vertices)
    assert c.normalize_heading is True
    assert (c.max_iterations, c.kkt_tolerance, c.time_budget, c.hessian) == (
        100,
        1e-8,
        None,
        "exact_augmented",
    )
    assert c.multistart_threads == 1 and isinstance(c.multistart_threads, int)
    assert "Controller(" in repr(c)


def test_multistart_threads_give_the_same_solution(ctrl5: tmpc.Controller) -> None:
    two = controller(5, multistart_threads=2)
    assert two.multistart_threads == 2
    for x0 in STARTS:
        a, b = ctrl5.solve(x0), two.solve(x0)
        assert a.cost == b.cost  # bit for bit: the runs are merged in a fixed order
        np.testing.assert_array_equal(a.u, b.u)
        assert a.starts == b.starts and a.total_iterations == b.total_iterations


def test_controller_accepts_array_likes() -> None:
    c = tmpc.Controller(
        robot(),
        box(),
        [1, 1, 0],
        1,
        2,
        0.5,
        np.eye(3, dtype=np.int64),
        [[2, 0], [0, 1]],
        3,
    )  # positional, ints everywhere
    assert c.horizon == 2 and c.dt == 1.0 and c.beta == 3.0
    assert_f64(c.step([0, 0, 0]), (2,))
    with pytest.raises(TypeError):  # the settings are keyword-only
        tmpc.Controller(robot(), box(), TARGET, DT, 5, ETA, Q, R, BETA, True)  # type: ignore[misc]


def test_solve_shapes_and_values(ctrl5: tmpc.Controller) -> None:
    sol = ctrl5.solve(STARTS[2])
    assert_f64(sol.u, (9, 2))
    assert_f64(sol.x, (10, 3))
    np.testing.assert_array_equal(sol.x[0], STARTS[2])
    np.testing.assert_allclose(sol.x[-1], TARGET, atol=1e-8)
    assert sol.status == "converged"
    assert isinstance(sol.iterations, int) and sol.iterations >= 1
    assert sol.total_iterations >= sol.iterations
    assert isinstance(sol.qp_iterations, int) and sol.qp_iterations >= sol.iterations
    assert 0 <= sol.kkt_residual <= 1e-8
    assert 0 <= sol.max_violation <= 1e-8
    assert isinstance(sol.solve_time, float) and 0 < sol.solve_time < 60
    assert sol.starts >= sol.converged_starts >= 1
    assert sol.heading_shift == 0.0
    cost, viol = ctrl5.evaluate(STARTS[2], sol.u)
    assert cost == pytest.approx(sol.cost, rel=1e-12)
    assert viol <= 1e-8
    assert "Solution(" in repr(sol)
    # the rollout of the returned inputs is the returned state sequence
    x = sol.x[0]
    for k in range(9):
        x = tmpc.discretize(x, sol.u[k], DT)
        np.testing.assert_allclose(x, sol.x[k + 1], atol=1e-12)
    # solve leaves the warm start alone
    assert ctrl5.last_step is None or ctrl5.last_step.path in (
        "cold",
        "sqp",
        "fallback",
    )


def test_step_info_says_when_the_feasibility_correction_ended_the_sqp() -> None:
    """Under state noise of 1e-2 (seeded) some warm steps' SQP runs end with the feasibility
    correction instead of one more QP: converged, and their plans are applied like any other."""
    rng = np.random.default_rng(7)
    corrected, steps = 0, 0
    for horizon in (1, 5):
        c = controller(horizon)
        for x0 in STARTS:
            c.reset()
            x = x0.copy()
            for _ in range(40):
                u = c.step(x)
                info = c.last_step
                assert info is not None and isinstance(info.feasibility_corrected, bool)
                if info.feasibility_corrected:
                    assert info.status == "converged" and info.iterations >= 1
                    corrected += 1
                steps += 1
                x = tmpc.discretize(x, u, DT) + rng.normal(0.0, 1e-2, 3)
                x[:2] = np.clip(x[:2], -2.0, 2.0)
    # measured: 17 of 240 steps
    assert corrected >= 2, f"{corrected} of {steps} steps ended with the correction"


def test_step_last_step_and_reset() -> None:
    c = controller(1)
    assert c.last_step is None
    u = c.step(STARTS[0])
    assert_f64(u, (2,))
    info = c.last_step
    assert (
        info is not None
        and info.path == "cold"
        and not info.fallback
        and not info.nominal
    )
    np.testing.assert_array_equal(info.u, u)
    assert_f64(info.u, (2,))
    for name in (
        "value",
        "candidate_cost",
        "kkt_residual",
        "max_violation",
        "solve_time",
        "heading_shift",
    ):
        assert isinstance(getattr(info, name), float), name
    for name in ("iterations", "qp_iterations"):
        assert isinstance(getattr(info, name), int), name
    assert info.feasibility_corrected is False  # a cold step
    assert info.status in (
        "converged",
        "iteration_limit",
        "time_limit",
        "infeasible_subproblem",
        "numerical_failure",
    )
    assert info.beta_satisfies_theorem is False
    x1 = tmpc.discretize(STARTS[0], u, DT)
    c.step(x1)
    info2 = c.last_step
    assert info2 is not None and info2.nominal and info2.path in ("sqp", "fallback")
    assert info2.fallback == (info2.path == "fallback")
    assert info2.value <= info2.candidate_cost + 1e-12
    # (25) between the two steps
    assert info2.value <= info.value - c.stage_cost(STARTS[0], u) + 1e-9 * max(
        1, info.value
    )
    assert "StepInfo(" in repr(info2)
    c.reset()
    assert c.last_step is None
    c.step(x1)
    assert c.last_step is not None and c.last_step.path == "cold"


@pytest.mark.parametrize(
    "hessian", ["exact_augmented", "exact_projected", "gauss_newton"]
)
def test_hessian_modes_give_feasible_solutions(hessian: str) -> None:
    c = controller(1, hessian=hessian, max_iterations=200)
    assert c.hessian == hessian
    sol = c.solve(STARTS[1])
    assert sol.max_violation <= 1e-8
    np.testing.assert_allclose(sol.x[-1], TARGET, atol=1e-8)


def test_time_budget_is_a_status_not_an_error() -> None:
    c = controller(5, time_budget=1e-7)
    assert c.time_budget == pytest.approx(1e-7)
    sol = c.solve(STARTS[0])
    # every start runs out of time, the best feasible (certified) sequence is still returned
    assert sol.max_violation <= 1e-8
    assert sol.status != "converged"
    np.testing.assert_allclose(sol.x[-1], TARGET, atol=1e-8)
    u = c.step(STARTS[0])
    assert np.all(np.isfinite(u))


def test_simulate_shapes() -> None:
    c = controller(1)
    cl = tmpc.simulate(c, STARTS[2].tolist(), steps=7)
    assert_f64(cl.x, (8, 3))
    assert_f64(cl.u, (7, 2))
    assert_f64(cl.value, (8,))
    assert_f64(cl.stage_cost, (7,))
    assert_f64(cl.decrease_margin, (7,))
    assert_f64(cl.wheel_speeds, (7, 2))
    assert_f64(cl.solve_time, (7,))
    assert_f64(cl.predicted_x, (6, 3))
    assert_f64(cl.predicted_u, (5, 2))
    assert isinstance(cl.fallbacks, int) and isinstance(cl.max_violation, float)
    assert cl.paths[0] == "cold" and len(cl.paths) == 7
    assert set(cl.paths) <= {"cold", "sqp", "fallback"}
    assert cl.fallbacks == cl.paths.count("fallback")
    assert "ClosedLoop(" in repr(cl)
    # the arrays are stored: the same object on every access
    assert cl.x is cl.x
    zero = tmpc.simulate(c, STARTS[2], steps=0)
    assert (
        zero.x.shape == (1, 3) and zero.u.shape == (0, 2) and zero.value.shape == (1,)
    )


# --- errors name the argument ---------------------------------------------------------------

NAN, INF = float("nan"), float("inf")
BAD_CONTROLLER: list[tuple[dict[str, Any], str]] = [
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.5}, "dt"),
    ({"dt": NAN}, "dt"),
    ({"eta": 0.4}, "eta"),
    ({"eta": 1.0}, "eta"),
    ({"eta": INF}, "eta"),
    ({"beta": 0.0}, "beta"),
    ({"beta": -1.0}, "beta"),
    ({"horizon": 0}, "horizon"),
    ({"horizon": -3}, "horizon"),
    ({"Q": np.diag([1.0, 1.0, 0.0])}, "Q"),  # singular
    ({"Q": np.diag([1.0, -1.0, 1.0])}, "Q"),  # indefinite
    ({"Q": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, "Q"),  # not symmetric
    ({"Q": np.eye(2)}, "Q"),  # wrong shape
    ({"Q": [[1, 0, 0], [0, NAN, 0], [0, 0, 1]]}, "Q"),
    ({"R": [[1.0, 2.0], [2.0, 1.0]]}, "R"),  # symmetric, indefinite
    ({"R": [[1.0, 0.1], [0.0, 1.0]]}, "R"),  # not symmetric
    ({"R": np.eye(3)}, "R"),
    ({"R": np.zeros(2)}, "R"),
    ({"target": (3.0, 0.0, 0.0)}, "target"),  # outside the workspace
    ({"target": (1.0, 0.0)}, "target"),
    ({"target": (1.0, 0.0, INF)}, "target"),
    ({"target": [[1.0, 0.0, 0.0]]}, "target"),
    ({"max_iterations": 0}, "max_iterations"),
    ({"kkt_tolerance": 0.0}, "kkt_tolerance"),
    ({"time_budget": 0.0}, "time_budget"),
    ({"time_budget": -1.0}, "time_budget"),
    ({"time_budget": NAN}, "time_budget"),
    ({"hessian": "newton"}, "hessian"),
]


@pytest.mark.parametrize("bad, name", BAD_CONTROLLER)
def test_controller_rejects_bad_arguments(bad: dict[str, Any], name: str) -> None:
    with pytest.raises(tmpc.TmpcError, match=f"`{name}`"):
        controller(**{"horizon": 5, **bad})


def _raises(name: str, f: Callable[[], Any]) -> None:
    with pytest.raises(tmpc.TmpcError, match=f"`{name}`"):
        f()


def test_model_functions_reject_bad_arguments() -> None:
    x, u = [0.0, 0.0, 0.0], [0.1, 0.2]
    _raises("x", lambda: tmpc.xi(1.0, [0.0, 0.0], u))
    _raises("x", lambda: tmpc.xi(1.0, [[0.0, 0.0, 0.0]], u))
    _raises("u", lambda: tmpc.xi(1.0, x, [0.1, 0.2, 0.3]))
    _raises("u", lambda: tmpc.xi(1.0, x, [0.1, NAN]))
    _raises("x", lambda: tmpc.xi(1.0, [0.0, INF, 0.0], u))
    _raises("t", lambda: tmpc.xi(INF, x, u))
    _raises("x", lambda: tmpc.xi(1.0, ["a", "b", "c"], u))
    _raises("x", lambda: tmpc.xi(1.0, np.array([1j, 0, 0]), u))
    _raises("dt", lambda: tmpc.discretize(x, u, 0.0))
    _raises("dt", lambda: tmpc.discretize(x, u, -1.0))
    _raises("dt", lambda: tmpc.discretize(x, u, NAN))
    _raises("dt", lambda: tmpc.aux_point(x, u, -0.5))
    _raises(
        "u", lambda: tmpc.aux_point(x, [0.0, 2 * math.pi], 0.5)
    )  # |dt u2/2| >= pi/2
    kw: dict[str, Any] = {"dt": DT, "Q": Q, "R": R, "target": TARGET}
    _raises("dt", lambda: tmpc.stage_cost(x, u, **{**kw, "dt": 0.0}))
    _raises("Q", lambda: tmpc.stage_cost(x, u, **{**kw, "Q": -Q}))
    _raises("R", lambda: tmpc.stage_cost(x, u, **{**kw, "R": [[1, 1], [1, 1]]}))
    _raises("beta", lambda: tmpc.stage_cost(x, u, **kw, beta=0.0))
    _raises("target", lambda: tmpc.stage_cost(x, u, **{**kw, "target": [0, 0]}))
    _raises(
        "wheel_diameter",
        lambda: tmpc.Robot(wheel_diameter=0, track_width=B, omega_max=1),
    )
    _raises(
        "track_width", lambda: tmpc.Robot(wheel_diameter=D, track_width=-B, omega_max=1)
    )
    _raises(
        "omega_max", lambda: tmpc.Robot(wheel_diameter=D, track_width=B, omega_max=NAN)
    )
    _raises("u", lambda: robot().wheel_speeds([1.0]))
    _raises("w", lambda: robot().input_from_wheel_speeds([1.0, INF]))


def test_workspace_rejects_bad_arguments() -> None:
    _raises("xmax", lambda: tmpc.Workspace.box(xmin=1.0, xmax=1.0, ymin=0.0, ymax=1.0))
    _raises("ymax", lambda: tmpc.Workspace.box(xmin=0.0, xmax=1.0, ymin=2.0, ymax=1.0))
    _raises("xmin", lambda: tmpc.Workspace.box(xmin=NAN, xmax=1.0, ymin=0.0, ymax=1.0))
    # non-convex (a dart) and self-intersecting (a bow tie)
    _raises(
        "vertices",
        lambda: tmpc.Workspace.polygon(
            [[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [1.0, 2.0]]
        ),
    )
    _raises(
        "vertices", lambda: tmpc.Workspace.polygon([[0, 0], [1, 1], [1, 0], [0, 1]])
    )
    _raises("vertices", lambda: tmpc.Workspace.polygon([[0, 0], [1, 0]]))
    _raises(
        "vertices", lambda: tmpc.Workspace.polygon([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    )
    _raises(
        "vertices", lambda: tmpc.Workspace.polygon([[0.0, 0.0], [1.0, NAN], [0.0, 1.0]])
    )
    _raises(
        "A",
        lambda: tmpc.Workspace.from_halfspaces([[1, 0], [0, 1], [-1, 0]], [1, 1, 1]),
    )  # unbounded
    _raises("A", lambda: tmpc.Workspace.from_halfspaces([[1, 0, 0]], [1]))
    _raises(
        "b", lambda: tmpc.Workspace.from_halfspaces([[1, 0], [0, 1], [-1, -1]], [1, 1])
    )
    _raises(
        "b",
        lambda: tmpc.Workspace.from_halfspaces([[1, 0], [0, 1], [-1, -1]], [[1, 1, 1]]),
    )
    _raises(
        "b",
        lambda: tmpc.Workspace.from_halfspaces(
            [[1, 0], [0, 1], [-1, -1]], [-1, -1, -1]
        ),
    )  # empty
    _raises("p", lambda: box().contains([0.0, 0.0, 0.0]))
    _raises("tol", lambda: box().contains([0.0, 0.0], tol=NAN))


def test_controller_calls_reject_bad_arguments(ctrl5: tmpc.Controller) -> None:
    c = ctrl5
    _raises("x0", lambda: c.solve([3.0, 0.0, 0.0]))  # start outside the workspace
    _raises("x0", lambda: c.solve([0.0, 0.0]))
    _raises("x0", lambda: c.solve([0.0, NAN, 0.0]))
    _raises("x", lambda: c.step([0.0, -2.5, 0.0]))
    _raises("x", lambda: c.step([0.0, 0.0, INF]))
    _raises("x", lambda: c.step(np.zeros((3, 1))))
    _raises("x0", lambda: tmpc.simulate(c, [2.5, 0.0, 0.0], steps=3))
    _raises("steps", lambda: tmpc.simulate(c, [0.0, 0.0, 0.0], steps=-1))
    _raises("u_seq", lambda: c.evaluate([0.0, 0.0, 0.0], np.zeros((8, 2))))
    _raises("u_seq", lambda: c.evaluate([0.0, 0.0, 0.0], np.full((9, 2), NAN)))
    _raises("x0", lambda: c.evaluate([0.0, 0.0], np.zeros((9, 2))))
    _raises("u", lambda: c.stage_cost([0.0, 0.0, 0.0], [0.0]))
    with pytest.raises(TypeError):
        c.solve()  # type: ignore[call-arg]
    # a failed call leaves the controller usable
    assert_f64(c.step(STARTS[0]), (2,))


def test_functions_reject_states_outside_their_sets() -> None:
    ws = box()
    _raises(
        "x",
        lambda: tmpc.maneuvers(
            [2.5, 0, 0], target=TARGET, dt=DT, eta=ETA, workspace=ws
        ),
    )
    _raises(
        "target",
        lambda: tmpc.maneuvers(
            [0, 0, 0], target=[0, 3, 0], dt=DT, eta=ETA, workspace=ws
        ),
    )
    _raises(
        "eta",
        lambda: tmpc.maneuvers([0, 0, 0], target=TARGET, dt=DT, eta=0.4, workspace=ws),
    )
    _raises(
        "eta",
        lambda: tmpc.maneuvers([0, 0, 0], target=TARGET, dt=DT, eta=1.0, workspace=ws),
    )
    _raises(
        "dt",
        lambda: tmpc.maneuvers([0, 0, 0], target=TARGET, dt=0.0, eta=ETA, workspace=ws),
    )
    # x outside E = {|x3 - x3*| <= pi}
    _raises(
        "x",
        lambda: tmpc.maneuvers(
            [0, 0, 4.0], target=TARGET, dt=DT, eta=ETA, workspace=ws
        ),
    )
    _raises("target", lambda: tmpc.constants(robot(), ws, [5, 0, 0], Q, R))
    _raises("Q", lambda: tmpc.constants(robot(), ws, TARGET, np.zeros((3, 3)), R))
    _raises("R", lambda: tmpc.constants(robot(), ws, TARGET, Q, np.ones((2, 2))))


# --- Remark 3: heading normalization ----------------------------------------------------------


def test_heading_normalization_remark_3() -> None:
    x = np.array([-1.0, 0.5, 1e3])
    c = controller(5)
    u = c.step(x)
    info = c.last_step
    assert info is not None
    j = round((1e3 - TARGET[2]) / (2 * math.pi))
    assert info.heading_shift == pytest.approx(2 * math.pi * j, rel=1e-15)
    assert j != 0
    # a valid input: in U and D
    assert 2 * abs(u[0]) + B * abs(u[1]) <= D * OMEGA_MAX + 1e-9
    assert abs(u[1]) <= ETA * math.pi / DT + 1e-9
    # it is the input for the same pose with the heading brought into E
    x_e = x.copy()
    x_e[2] -= info.heading_shift
    assert abs(x_e[2] - TARGET[2]) <= math.pi
    np.testing.assert_allclose(controller(5).step(x_e), u, atol=1e-9)
    sol = c.solve(x)
    assert sol.heading_shift == info.heading_shift
    assert sol.x[0, 2] == pytest.approx(1e3)  # states reported in the caller's frame
    # the closed loop keeps working from there
    cl = tmpc.simulate(c, x, steps=30)
    assert cl.max_violation <= 1e-9
    # with normalization off, a heading outside E is rejected
    strict = controller(5, normalize_heading=False)
    assert strict.normalize_heading is False
    _raises("x", lambda: strict.step(x))
    _raises("x0", lambda: strict.solve(x))
    _raises("x0", lambda: tmpc.simulate(strict, x, steps=2))
    assert_f64(strict.step(x_e), (2,))  # inside E it works


# --- the GIL is released -------------------------------------------------------------------


def test_parallel_solves_equal_sequential_ones() -> None:
    ctrls = [controller(5), controller(5)]
    jobs = [(0, STARTS[0]), (1, STARTS[1]), (0, STARTS[2]), (1, STARTS[0])]
    seq = [ctrls[i].solve(x) for i, x in jobs]

    def run(i: int) -> list[tmpc.Solution]:
        return [ctrls[i].solve(x) for k, x in jobs if k == i]

    with ThreadPoolExecutor(max_workers=2) as pool:
        par = list(pool.map(run, [0, 1]))
    par_flat = {0: iter(par[0]), 1: iter(par[1])}
    for (i, _), s in zip(jobs, seq):
        p = next(par_flat[i])
        assert p.cost == s.cost
        np.testing.assert_array_equal(p.u, s.u)
        np.testing.assert_array_equal(p.x, s.x)
        assert p.status == s.status and p.iterations == s.iterations


def test_solve_releases_the_gil() -> None:
    """A Python thread keeps running while a solve runs in Rust (it could not with the GIL)."""
    c = controller(5)
    stop = threading.Event()
    ticks: list[float] = []

    def spin() -> None:
        while not stop.is_set():
            ticks.append(time.perf_counter())

    t = threading.Thread(target=spin)
    windows = []
    t.start()
    try:
        for x in STARTS:
            t0 = time.perf_counter()
            c.solve(x)
            t1 = time.perf_counter()
            windows.append((t0 + 0.1 * (t1 - t0), t1 - 0.1 * (t1 - t0)))
    finally:
        stop.set()
        t.join()
    arr = np.array(ticks)
    inside = sum(int(np.sum((arr > a) & (arr < b))) for a, b in windows)
    assert inside > 30, f"only {inside} ticks of the other thread during the solves"


def test_concurrent_steps_on_one_controller_are_serialized() -> None:
    c = controller(1)
    with ThreadPoolExecutor(max_workers=2) as pool:
        us = list(pool.map(c.step, [STARTS[0]] * 2 + [STARTS[1]] * 2))
    assert all(u.shape == (2,) and np.all(np.isfinite(u)) for u in us)


# --- (6)/(7), (12), (8) against independent references ----------------------------------------


def unicycle(_t: float, s: np.ndarray, u: np.ndarray) -> list[float]:
    """(1): x1' = u1 cos x3, x2' = u1 sin x3, x3' = u2."""
    return [u[0] * math.cos(s[2]), u[0] * math.sin(s[2]), u[1]]


@pytest.mark.parametrize(
    "x, u",
    [
        ([0.0, 0.0, 0.0], [0.2, 0.0]),  # straight line, limit (7)
        ([0.3, -1.0, 2.0], [-0.15, 1e-9]),  # nearly straight
        ([1.0, 1.0, -0.5], [0.25, 2.0]),
        ([-1.2, 0.4, 3.0], [0.1, -4.7]),
        ([0.0, 0.0, 1e3], [0.2, 0.3]),
        ([0.5, 0.5, 0.0], [0.0, 1.0]),  # rotation on the spot
    ],
)
def test_xi_and_discretize_match_the_ode(x: list[float], u: list[float]) -> None:
    ts = [0.0, 0.1, 0.25, 0.5, 1.0]
    ref = solve_ivp(
        unicycle,
        (0.0, 1.0),
        x,
        args=(np.array(u),),
        t_eval=ts,
        rtol=1e-12,
        atol=1e-13,
        method="DOP853",
    )
    for k, t in enumerate(ts):
        np.testing.assert_allclose(
            tmpc.xi(t, x, u), ref.y[:, k], rtol=1e-10, atol=1e-10
        )
    np.testing.assert_array_equal(tmpc.discretize(x, u, 0.5), tmpc.xi(0.5, x, u))


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.floats(-0.5, 0.5),
    st.floats(-6, 6),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
def test_xi_is_a_flow(
    x: list[float], u1: float, u2: float, t1: float, t2: float
) -> None:
    """xi(t1 + t2, x, u) = xi(t2, xi(t1, x, u), u) for a constant input."""
    u = [u1, u2]
    np.testing.assert_allclose(
        tmpc.xi(t1 + t2, x, u),
        tmpc.xi(t2, tmpc.xi(t1, x, u), u),
        rtol=1e-12,
        atol=1e-12,
    )


@pytest.mark.parametrize("u2", [0.0, 1e-7, 0.8, -2.5, 4.0])
def test_aux_point_is_the_apex_of_the_tangent_triangle(u2: float) -> None:
    """(12)/Lemma 1: g is where the tangents at both ends of the arc meet, equidistant from
    the ends, and the triangle (start, g, end) contains the whole arc."""
    x, u, dt = np.array([0.3, -0.2, 0.7]), np.array([0.2, u2]), 0.5
    g = tmpc.aux_point(x, u, dt)
    x1 = tmpc.discretize(x, u, dt)
    p0, p1 = x[:2], x1[:2]
    d0 = np.array([math.cos(x[2]), math.sin(x[2])])
    d1 = np.array([math.cos(x1[2]), math.sin(x1[2])])
    cross = lambda a, b: a[0] * b[1] - a[1] * b[0]
    assert abs(cross(g - p0, d0)) <= 1e-14
    assert abs(cross(p1 - g, d1)) <= 1e-14
    assert np.linalg.norm(g - p0) == pytest.approx(
        np.linalg.norm(p1 - g), rel=1e-12, abs=1e-15
    )
    if u2 == 0.0:
        np.testing.assert_allclose(g, 0.5 * (p0 + p1), atol=1e-15)
    elif abs(u2) > 1e-3:  # a non-degenerate triangle
        tri = tmpc.Workspace.polygon(np.array([p0, g, p1]))
        for t in np.linspace(0.0, dt, 50):
            assert tri.contains(tmpc.xi(t, x, u)[:2], tol=1e-12)


def test_stage_cost_matches_adaptive_quadrature(ctrl5: tmpc.Controller) -> None:
    x, u = np.array([-1.0, 0.3, 2.0]), np.array([0.2, -3.0])

    def integrand(t: float) -> float:
        e = tmpc.xi(t, x, u) - TARGET
        return float(e @ Q @ e)

    integral, _ = quad(integrand, 0.0, DT, epsabs=0.0, epsrel=1e-13, limit=200)
    uru = float(u @ R @ u)
    expected = integral + DT * uru
    got = tmpc.stage_cost(x, u, dt=DT, Q=Q, R=R, target=TARGET, beta=BETA)
    assert got == pytest.approx(expected, rel=1e-13)
    got_phi = tmpc.stage_cost(
        x, u, dt=DT, Q=Q, R=R, target=TARGET, beta=BETA, terminal=True
    )
    assert got_phi == pytest.approx(expected + BETA * DT * uru, rel=1e-13)
    assert ctrl5.stage_cost(x, u) == got
    assert ctrl5.stage_cost(x, u, terminal=True) == got_phi


# --- Lemma 2 and (21) --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "x0",
    [
        *STARTS,
        np.array([1.5, 1.5, 0.0]),
        np.array([1.5, 1.5, -3.0]),
        np.array([2.0, -2.0, math.pi]),
        np.array([0.0, 0.0, -math.pi]),
    ],
)
def test_maneuvers_reach_the_target(x0: np.ndarray) -> None:
    ms = tmpc.maneuvers(x0, target=TARGET, dt=DT, eta=ETA, workspace=box())
    assert isinstance(ms, list) and len(ms) >= 1
    for m in ms:
        assert set(m) == {"u", "x", "direction", "split", "heading"}
        assert_f64(m["u"], (4, 2))
        assert_f64(m["x"], (5, 3))
        assert m["direction"] in ("forward", "backward")
        assert m["split"] in ("first_rotation", "last_rotation", "drive")
        assert isinstance(m["heading"], float)
        np.testing.assert_array_equal(m["x"][0], x0)
        np.testing.assert_allclose(m["x"][-1], TARGET, atol=1e-12)
        x = x0
        for k in range(4):
            uk = m["u"][k]
            assert abs(uk[1]) <= ETA * math.pi / DT + 1e-9  # D of (11)
            assert uk[0] == 0.0 or uk[1] == 0.0  # rotate or drive
            g = tmpc.aux_point(x, uk, DT)
            assert box().contains(g)  # g of (12) in C
            x = tmpc.discretize(x, uk, DT)
            np.testing.assert_allclose(x, m["x"][k + 1], atol=1e-12)
            assert abs(x[2] - TARGET[2]) <= math.pi + 1e-9  # E of (14)


def test_constants_of_section_vi(ctrl5: tmpc.Controller) -> None:
    k = tmpc.constants(robot(), box(), TARGET, Q, R)
    assert set(k) == {"r", "q", "beta_min", "q_any_target", "beta_min_any_target"}
    assert k["r"] == pytest.approx(0.0931, abs=5e-5)
    a = np.array([2.0, B])  # r = (d omega_max)^2 / (a^T R^-1 a) for diagonal R
    assert k["r"] == pytest.approx(
        (D * OMEGA_MAX) ** 2 / (a @ np.linalg.solve(R, a)), rel=1e-12
    )
    assert k["q"] == pytest.approx(26.4739, abs=5e-5)
    assert k["q"] == pytest.approx(2 * 3.5**2 + 0.2 * math.pi**2, rel=1e-12)
    assert k["q_any_target"] == pytest.approx(33.9739, abs=5e-5)
    assert k["beta_min"] == pytest.approx(k["q"] / k["r"], rel=1e-12)
    assert k["beta_min_any_target"] == pytest.approx(
        k["q_any_target"] / k["r"], rel=1e-12
    )
    kc = ctrl5.constants()
    assert kc["beta_satisfies_theorem"] is False
    for key in ("r", "q", "beta_min", "q_any_target", "beta_min_any_target"):
        assert dict(kc)[key] == dict(k)[key], key
    assert controller(1, beta=290.0).constants()["beta_satisfies_theorem"] is True


def test_the_named_setups_are_the_papers_and_the_pentagon() -> None:
    """``tmpc.setup`` (the one definition, in the Rust core) against the numbers of Section VI
    as printed in the paper, and the pentagon of the studies."""
    p = tmpc.setup("paper")
    assert (p["wheel_diameter"], p["track_width"], p["omega_max"]) == (D, B, OMEGA_MAX)
    assert (p["dt"], p["eta"], p["beta"]) == (DT, ETA, BETA)
    np.testing.assert_array_equal(p["Q"], Q)
    np.testing.assert_array_equal(p["R"], R)
    np.testing.assert_array_equal(p["target"], TARGET)
    # C = {p : ||p||_inf <= 2}, counter-clockwise from (-2, -2)
    np.testing.assert_array_equal(p["vertices"], [[-2, -2], [2, -2], [2, 2], [-2, 2]])
    q = tmpc.setup("pentagon")
    np.testing.assert_array_equal(
        q["vertices"], [[-3, -1], [1, -1], [1.5, 0.8], [0, 2], [-3, 1.5]]
    )
    assert q["target"][2] == math.pi / 4
    # the dict builds a controller as it is
    kw = dict(p)
    rob = tmpc.Robot(kw.pop("wheel_diameter"), kw.pop("track_width"), kw.pop("omega_max"))
    ws = tmpc.Workspace.polygon(kw.pop("vertices"))
    ctrl = tmpc.Controller(rob, ws, horizon=1, **kw)
    assert ctrl.constants()["beta_min"] == pytest.approx(284.5, abs=0.1)
    with pytest.raises(tmpc.TmpcError, match="name"):
        tmpc.setup("hexagon")


def test_real_time_keyword() -> None:
    """``real_time=True``: one QP per warm step, certified; the loop converges and keeps (25),
    and the setting survives a pickle round trip."""
    import pickle

    ctrl = controller(5, real_time=True)
    assert ctrl.real_time is True
    cl = tmpc.simulate(ctrl, STARTS[2], steps=60)
    assert np.linalg.norm(cl.x[-1] - TARGET) <= 1e-3
    assert np.all(cl.decrease_margin >= -1e-9 * np.maximum(1.0, cl.value[:-1]))
    assert pickle.loads(pickle.dumps(ctrl)).real_time is True
    assert controller(1).real_time is False
