"""Objects of the Python API as values: result arrays are read-only (a cached solution cannot be
changed through them), and every class pickles (every protocol), copies and deep-copies to an
equal object, also through a ``spawn`` multiprocessing pool."""

from __future__ import annotations

import copy
import inspect
import multiprocessing
import pickle
from typing import Any

import numpy as np
import pytest
import tmpc

Q = np.diag([1.0, 1.0, 0.2])
R = np.diag([1.5, 0.5])
X0 = np.array([1.5, -1.5, 0.0])


def robot() -> tmpc.Robot:
    return tmpc.Robot(wheel_diameter=0.1, track_width=0.1, omega_max=5.0)


def box() -> tmpc.Workspace:
    return tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)


def mk(horizon: int = 1, **kw: Any) -> tmpc.Controller:
    return tmpc.Controller(
        kw.pop("robot", robot()), kw.pop("workspace", box()), target=(1.5, 1.5, 0.0),
        dt=0.5, horizon=horizon, eta=0.75, Q=Q, R=R, beta=10.0, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def results() -> dict[str, Any]:
    c = mk()
    sol = c.solve(X0)
    c.step(X0)
    info = c.last_step
    cl = tmpc.simulate(c, X0, steps=4)
    return {"ctrl": c, "sol": sol, "info": info, "cl": cl}


def public_fields(obj: Any) -> dict[str, Any]:
    """The public data attributes (properties) of ``obj``."""
    out = {}
    for name in dir(type(obj)):
        if name.startswith("_"):
            continue
        attr = inspect.getattr_static(type(obj), name)
        if callable(attr) and not hasattr(attr, "__get__"):
            continue
        value = getattr(obj, name)
        if callable(value):
            continue
        out[name] = value
    return out


def assert_same(a: Any, b: Any, skip: tuple[str, ...] = ()) -> None:
    assert type(a) is type(b)
    fa, fb = public_fields(a), public_fields(b)
    assert fa.keys() == fb.keys() and fa, (fa.keys(), fb.keys())
    for name in fa:
        if name in skip:
            continue
        va, vb = fa[name], fb[name]
        if isinstance(va, np.ndarray):
            assert isinstance(vb, np.ndarray) and va.dtype == vb.dtype, name
            np.testing.assert_array_equal(va, vb, err_msg=name)
            assert not vb.flags.writeable, name
        elif isinstance(va, (tmpc.Robot, tmpc.Workspace, tmpc.StepInfo)):
            assert_same(va, vb)
        else:
            assert va == vb, (name, va, vb)


# --- read-only arrays ---------------------------------------------------------------------------

ARRAYS = {
    "sol": ["u", "x"],
    "info": ["u"],
    "cl": ["x", "u", "value", "stage_cost", "decrease_margin", "wheel_speeds", "solve_time",
           "predicted_x", "predicted_u"],
    "ctrl": ["target", "Q", "R"],
}  # fmt: skip


@pytest.mark.parametrize(
    "owner, attr", [(k, a) for k, attrs in ARRAYS.items() for a in attrs]
)
def test_result_and_property_arrays_are_read_only(
    results: dict[str, Any], owner: str, attr: str
) -> None:
    obj = results[owner]
    arr = getattr(obj, attr)
    before = arr.copy()
    assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        arr[(0,) * arr.ndim] = 123.0
    with pytest.raises(ValueError):
        arr.setflags(write=True)  # the flag cannot be turned back on either
    np.testing.assert_array_equal(getattr(obj, attr), before)


@pytest.mark.parametrize("attr", ["vertices", "normals", "offsets"])
def test_workspace_arrays_are_read_only(attr: str) -> None:
    ws = box()
    arr = getattr(ws, attr)
    before = arr.copy()
    with pytest.raises(ValueError, match="read-only"):
        arr[0] = 123.0
    np.testing.assert_array_equal(getattr(ws, attr), before)


def test_cached_solution_cannot_be_changed(results: dict[str, Any]) -> None:
    sol = results["sol"]
    u = sol.u
    with pytest.raises(ValueError):
        u[0, 0] = 123.0
    assert sol.u is u and sol.u[0, 0] != 123.0
    # a copy is writable and independent
    w = np.array(sol.u)
    w[0, 0] = 123.0
    assert sol.u[0, 0] != 123.0


def test_function_results_stay_writable(results: dict[str, Any]) -> None:
    # fresh arrays of calls (not attributes) belong to the caller
    c = results["ctrl"]
    u = c.step(X0)
    u[0] = 1.0
    assert tmpc.xi(1.0, X0, [0.1, 0.2]).flags.writeable
    m = tmpc.maneuvers(X0, target=(1.5, 1.5, 0.0), dt=0.5, eta=0.75, workspace=box())
    assert m[0]["u"].flags.writeable


# --- pickle and copy ---------------------------------------------------------------------------


def workspaces() -> list[tmpc.Workspace]:
    return [
        box(),
        tmpc.Workspace.polygon([[0, 0], [0, 1], [1, 0]]),  # clockwise input
        tmpc.Workspace.from_halfspaces(
            [[1, 0], [0, 1], [-1, -1], [1, 1]], [1, 1, 1, 100]
        ),
        tmpc.Workspace.polygon(
            [
                [3 * np.cos(2 * np.pi * k / 7) + 0.1, 2.8 * np.sin(2 * np.pi * k / 7)]
                for k in range(7)
            ]
        ),
    ]


def round_trips(obj: Any) -> list[Any]:
    out = [
        pickle.loads(pickle.dumps(obj, protocol=p))
        for p in range(pickle.HIGHEST_PROTOCOL + 1)
    ]
    return [*out, copy.copy(obj), copy.deepcopy(obj)]


def test_robot_round_trips() -> None:
    r = tmpc.Robot(wheel_diameter=0.15, track_width=0.3, omega_max=8.0)
    for r2 in round_trips(r):
        assert_same(r, r2)
        assert repr(r2) == repr(r)


@pytest.mark.parametrize("i", range(4))
def test_workspace_round_trips(i: int) -> None:
    ws = workspaces()[i]
    for w2 in round_trips(ws):
        assert_same(ws, w2)
        assert len(w2) == len(ws) and repr(w2) == repr(ws)


@pytest.mark.parametrize("name", ["sol", "info", "cl"])
def test_results_round_trip(results: dict[str, Any], name: str) -> None:
    obj = results[name]
    for o2 in round_trips(obj):
        assert_same(obj, o2)
        assert repr(o2) == repr(obj)


def test_controller_round_trips_with_its_settings() -> None:
    c = mk(
        3, normalize_heading=False, max_iterations=50, kkt_tolerance=1e-7, time_budget=0.3,
        hessian="gauss_newton", multistart_threads=2, qp_failure_period=5,
        state_tolerance=1e-5, nominal_tolerance=1e-9, accept_tolerance=2e-7,
        workspace=workspaces()[3], robot=tmpc.Robot(wheel_diameter=0.15, track_width=0.3,
                                                    omega_max=8.0),
    )  # fmt: skip
    c.step([0.3, 0.1, 0.0])
    for c2 in round_trips(c):
        assert_same(c, c2, skip=("last_step", "plan"))
        assert c2.last_step is None and c2.plan is None  # the warm start does not travel
        assert c2.constants() == c.constants()
        assert repr(c2) == repr(c)


def test_controller_copy_solves_the_same() -> None:
    c = mk()
    c2 = pickle.loads(pickle.dumps(c))
    a, b = c.solve(X0), c2.solve(X0)
    assert a.cost == b.cost  # deterministic multistart: bit for bit
    np.testing.assert_array_equal(a.u, b.u)
    # independent: stepping the copy leaves the original cold
    c2.step(X0)
    assert c.last_step is None and c2.last_step is not None


# --- spawn pool ---------------------------------------------------------------------------------


def _solve_in_worker(args: tuple[tmpc.Controller, np.ndarray]) -> tuple[Any, ...]:
    ctrl, x0 = args
    sol = ctrl.solve(x0)
    ctrl.step(x0)
    cl = tmpc.simulate(ctrl, x0, steps=3)
    return sol, ctrl.last_step, cl, ctrl.robot, ctrl.workspace, ctrl


def test_objects_travel_through_a_spawn_pool() -> None:
    c = mk(workspace=workspaces()[3])
    x0 = np.array([0.3, 0.1, 0.0])
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        sol, info, cl, rob, ws, c2 = pool.map(_solve_in_worker, [(c, x0)])[0]
        echoed = pool.map(copy.copy, [rob, ws, sol, info, cl])
    local = _solve_in_worker((mk(workspace=workspaces()[3]), x0))
    assert_same(local[0], sol, skip=("solve_time",))
    assert_same(local[1], info, skip=("solve_time",))
    assert_same(local[2], cl, skip=("solve_time",))
    assert_same(c.robot, rob)
    assert_same(c.workspace, ws)
    assert_same(c, c2, skip=("last_step",))
    for a, b in zip([rob, ws, sol, info, cl], echoed):
        assert_same(a, b)


def test_a_simulation_error_pickles_with_its_loop() -> None:
    # so that a pool worker's failed simulation reaches the parent with the loop it did
    with pytest.raises(tmpc.TmpcError) as info:
        tmpc.simulate(mk(), [3.0, 0.0, 0.0], steps=3)
    e2 = pickle.loads(pickle.dumps(info.value))
    assert type(e2) is tmpc.TmpcError and str(e2) == str(info.value)
    assert e2.step == 0  # type: ignore[attr-defined]
    assert_same(info.value.closed_loop, e2.closed_loop)  # type: ignore[attr-defined]
