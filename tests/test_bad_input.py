"""Bad input: every row of the Python table of docs/bad_input.md, and hypothesis tests.

The table is parsed from the document, so the document and the test cannot drift apart. The
hypothesis tests feed arbitrary floats (NaN, ±inf, huge, tiny, ordinary) into the constructors
and methods of the Python API: every call returns within a bound (run in a thread with a
timeout), raises only ``TmpcError`` / ``SolverError``, and never returns a NaN input; the
inputs a controller returns lie in U and D. ``TMPC_HYPOTHESIS_EXAMPLES`` (default 40) sets the
number of examples per test.
"""

from __future__ import annotations

import math
import os
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import tmpc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DOC = Path(__file__).resolve().parents[1] / "docs" / "bad_input.md"
EXAMPLES = int(os.environ.get("TMPC_HYPOTHESIS_EXAMPLES", "40"))
CALL_TIMEOUT = 60.0  # s, per call (generous: CI machines are shared)

nan, inf = math.nan, math.inf
Q = np.diag([1.0, 1.0, 0.2])
R = np.diag([1.5, 0.5])
T = (1.5, 1.5, 0.0)
D = B = 0.1
OMEGA_MAX, DT, ETA = 5.0, 0.5, 0.75

robot = tmpc.Robot(wheel_diameter=D, track_width=B, omega_max=OMEGA_MAX)
ws = tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)


def mk(**kw: Any) -> tmpc.Controller:
    """A Section VI controller (N = 1) with some arguments replaced."""
    args: dict[str, Any] = {
        "target": T, "dt": DT, "horizon": 1, "eta": ETA, "Q": Q, "R": R, "beta": 10.0,
    }  # fmt: skip
    rob = kw.pop("robot", robot)
    w = kw.pop("workspace", ws)
    args.update(kw)
    return tmpc.Controller(rob, w, **args)


_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="bounded")


def bounded(f: Callable[..., Any], *args: Any, **kw: Any) -> Any:
    """Run ``f`` in a thread; fail if it does not return within ``CALL_TIMEOUT``."""
    return _pool.submit(f, *args, **kw).result(timeout=CALL_TIMEOUT)


# --- the table of docs/bad_input.md ---------------------------------------------------------


def _python_rows() -> list[tuple[str, str, str]]:
    text = DOC.read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        m = re.match(r"^\| ([a-z0-9-]+) \| `(.+)` \| (.+?) \| .*\|$", line)
        if m:
            rows.append((m.group(1), m.group(2), m.group(3).strip()))
    return rows


ROWS = _python_rows()


def test_the_table_is_complete() -> None:
    ids = [r[0] for r in ROWS]
    assert len(ids) >= 140 and len(ids) == len(set(ids))
    # every public callable of the Python API appears in the table
    calls = " ".join(r[1] for r in ROWS)
    for name in [
        "tmpc.Robot(", "wheel_speeds(", "input_from_wheel_speeds(", "Workspace.box(",
        "Workspace.polygon(", "Workspace.from_halfspaces(", ".contains(", "mk(",
        "tmpc.Controller(", ".solve(", ".step(", ".stage_cost(", ".evaluate(",
        "tmpc.simulate(", "tmpc.xi(", "tmpc.discretize(", "tmpc.aux_point(",
        "tmpc.stage_cost(", "tmpc.maneuvers(", "tmpc.constants(",
        "tmpc.Map(", "tmpc.Navigator(", ".clearance(",
    ]:  # fmt: skip
        assert name in calls, name


@pytest.fixture(scope="module")
def namespace() -> dict[str, Any]:
    return {
        "tmpc": tmpc, "np": np, "nan": nan, "inf": inf, "robot": robot, "ws": ws,
        "ctrl": mk(), "mk": mk, "Q": Q, "R": R, "T": T, "U9": np.zeros((5, 2)),
    }  # fmt: skip


def _check_ok(value: Any) -> None:
    if isinstance(value, np.ndarray):
        assert np.all(np.isfinite(value))
    elif isinstance(value, tmpc.Solution):
        assert math.isfinite(value.cost) and np.all(np.isfinite(value.u))
    elif isinstance(value, tmpc.ClosedLoop):
        assert np.all(np.isfinite(value.x))


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_table_row(row: tuple[str, str, str], namespace: dict[str, Any]) -> None:
    rid, call, result = row
    call = call.replace("\\|", "|")

    def run() -> Any:
        return eval(call, dict(namespace))  # the document's own expressions

    m = re.match(r"^(TmpcError|SolverError|TypeError) ?(?:`(.+)`)?$", result)
    if m:
        exc = {"TmpcError": tmpc.TmpcError, "SolverError": tmpc.SolverError}.get(
            m.group(1), TypeError
        )
        with pytest.raises(exc) as info:
            bounded(run)
        if exc is TypeError:
            assert not isinstance(info.value, tmpc.TmpcError)
        if m.group(2):
            assert f"`{m.group(2)}`" in str(info.value), str(info.value)
        return
    assert result == "ok", f"row {rid}: unknown result {result!r}"
    value = bounded(run)
    if rid.startswith("step-"):
        _check_input(value)
    elif rid == "eval-overflow":
        assert value == (inf, inf)
    else:
        _check_ok(value)
    if rid == "poly-cw":
        v = value.vertices
        e1, e2 = v[1] - v[0], v[2] - v[1]
        assert e1[0] * e2[1] - e1[1] * e2[0] > 0  # counter-clockwise
    if rid == "hs-redundant":
        assert len(value) == 3


def _check_input(u: Any, d: float = D, b: float = B, w: float = OMEGA_MAX) -> None:
    u = np.asarray(u)
    assert u.shape == (2,) and u.dtype == np.float64
    assert np.all(np.isfinite(u)), u
    assert 2 * abs(u[0]) + b * abs(u[1]) <= d * w * (1 + 1e-9) + 1e-12, u
    assert abs(u[1]) <= ETA * math.pi / DT * (1 + 1e-9), u


# --- hypothesis -------------------------------------------------------------------------------

SPECIAL = [nan, inf, -inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, 1e16, math.pi]
floats = st.one_of(
    st.floats(-10.0, 10.0),
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True),
    st.builds(
        lambda e, s: s * 10.0**e, st.integers(-320, 308), st.sampled_from([-1.0, 1.0])
    ),
)


def near(base: float) -> st.SearchStrategy[float]:
    """Mostly ``base`` or close to it (so that most controllers are valid), sometimes wild."""
    w = max(abs(base), 1.0)
    close = st.floats(base - 0.5 * w, base + 0.5 * w)
    return st.tuples(st.integers(0, 5), close, floats).map(
        lambda t: base if t[0] <= 2 else t[1] if t[0] <= 4 else t[2]
    )


HYP = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    derandomize=bool(os.environ.get("CI")),
)
ALLOWED = (tmpc.TmpcError, tmpc.SolverError)


@HYP
@given(floats, floats, floats, floats, floats)
def test_robot_arbitrary_floats(
    d: float, b: float, w: float, u1: float, u2: float
) -> None:
    try:
        r = bounded(tmpc.Robot, wheel_diameter=d, track_width=b, omega_max=w)
    except tmpc.TmpcError as e:
        names = r"(wheel_diameter|track_width|omega_max)"
        assert re.search(rf"`{names}(, {names})*`", str(e)), str(e)
        return
    for f, arg in ((r.wheel_speeds, [u1, u2]), (r.input_from_wheel_speeds, [u1, u2])):
        try:
            out = bounded(f, arg)
        except tmpc.TmpcError:
            continue
        assert np.all(np.isfinite(out))


@HYP
@given(st.lists(st.tuples(floats, floats), max_size=7))
def test_polygon_arbitrary_floats(pts: list[tuple[float, float]]) -> None:
    arr = np.array(pts, dtype=float).reshape(-1, 2)
    try:
        c = bounded(tmpc.Workspace.polygon, arr)
    except tmpc.TmpcError as e:
        assert "`vertices`" in str(e)
        return
    v = c.vertices
    assert len(c) >= 3 and np.all(np.isfinite(v))
    assert np.all(np.isfinite(c.normals)) and np.all(np.isfinite(c.offsets))
    scale = max(1.0, float(np.abs(v).max()))
    assert all(c.contains(p, tol=1e-9 * scale) for p in v)


@HYP
@given(
    st.lists(st.tuples(floats, floats), min_size=0, max_size=6),
    st.lists(st.one_of(floats, st.floats(-2, 2)), min_size=0, max_size=6),
)
def test_halfspaces_arbitrary_floats(
    a: list[tuple[float, float]], b: list[float]
) -> None:
    try:
        c = bounded(tmpc.Workspace.from_halfspaces, np.array(a).reshape(-1, 2), b)
    except tmpc.TmpcError as e:
        assert re.search(r"`(A|a|b)`", str(e))
        return
    assert len(c) >= 3 and np.all(np.isfinite(c.vertices))


@settings(HYP, max_examples=3 * EXAMPLES)
@given(
    target=st.tuples(near(1.5), near(1.5), near(0.0)),
    dt=near(DT),
    eta=near(ETA),
    beta=near(10.0),
    q=st.tuples(near(1.0), near(1.0), near(0.2)),
    r=st.tuples(near(1.5), near(0.5)),
    horizon=st.tuples(st.integers(0, 5), st.integers(1, 3), st.integers(-5, 0)).map(
        lambda t: t[1] if t[0] <= 3 else t[2] if t[0] == 4 else 2**70
    ),
    xs=st.lists(st.tuples(near(-1.0), near(0.5), floats), min_size=1, max_size=3),
)
def test_controller_arbitrary_floats(
    target: tuple[float, float, float],
    dt: float,
    eta: float,
    beta: float,
    q: tuple[float, float, float],
    r: tuple[float, float],
    horizon: int,
    xs: list[tuple[float, float, float]],
) -> None:
    try:
        c = bounded(
            mk, target=target, dt=dt, eta=eta, beta=beta, Q=np.diag(q), R=np.diag(r),
            horizon=horizon, time_budget=0.2,
        )  # fmt: skip
    except tmpc.TmpcError:
        return
    lim_u, lim_d = D * OMEGA_MAX, c.eta * math.pi / c.dt
    for x in xs:
        for call in (c.step, c.solve):
            try:
                out = bounded(call, x)
            except ALLOWED:
                continue
            if call == c.step:
                u = np.asarray(out)
                assert u.shape == (2,) and np.all(np.isfinite(u)), u
                assert 2 * abs(u[0]) + B * abs(u[1]) <= lim_u * (1 + 1e-9) + 1e-12
                assert abs(u[1]) <= lim_d * (1 + 1e-9)
            else:
                assert np.all(np.isfinite(out.u)) and math.isfinite(out.cost)
        for terminal in (False, True):
            try:
                v = bounded(c.stage_cost, x, [0.1, 0.2], terminal)
            except tmpc.TmpcError:
                continue
            assert math.isfinite(v) and v >= 0.0


@HYP
@given(floats, st.tuples(floats, floats, floats), st.tuples(floats, floats), floats)
def test_model_functions_arbitrary_floats(
    t: float, x: tuple[float, float, float], u: tuple[float, float], dt: float
) -> None:
    for f, args in (
        (tmpc.xi, (t, x, u)),
        (tmpc.discretize, (x, u, dt)),
        (tmpc.aux_point, (x, u, dt)),
    ):
        try:
            out = bounded(f, *args)
        except tmpc.TmpcError:
            continue
        assert np.all(np.isfinite(out)), (f, args, out)
    try:
        v = bounded(
            tmpc.stage_cost, x, u, dt=dt, Q=Q, R=R, target=T, beta=abs(t) or 1.0
        )
    except tmpc.TmpcError:
        return
    assert math.isfinite(v) and v >= 0.0


@HYP
@given(st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-math.pi, math.pi)),
                min_size=1, max_size=6))  # fmt: skip
def test_states_in_x_and_e_never_raise(
    states: list[tuple[float, float, float]],
) -> None:
    # measured states anywhere in X∩E (non-nominal warm steps): no error, inputs in U and D
    c = _warm_ctrl
    for x in states:
        _check_input(bounded(c.step, x))


_warm_ctrl = mk(horizon=3)


# --- misread inputs, conversion errors and messages --------------------------------------------

# array-likes that numpy would convert to floats but that are not arrays of real numbers
MISREAD_STATES = {
    "numeric-strings": ["0.5", "0.5", "0"],
    "tuple-with-a-string": (0.5, "0.5", 0),
    "numpy-str-entry": [np.str_("0.5"), 0.5, 0],
    "bytes-entries": [b"1", b"1", b"0"],
    "bytes": b"\x01\x01\x01",
    "bytearray": bytearray(b"\x01\x01\x01"),
    "str": "0.5",
    "numpy-str-array": np.array(["0.5", "0.5", "0"]),
    "numpy-bytes-array": np.array([b"1", b"1", b"0"]),
    "numpy-object-strings": np.array(["0.5", "0.5", "0"], dtype=object),
    "masked": np.ma.array([0.5, 0.5, 0.0], mask=[False, True, False]),
    "masked-all": np.ma.masked_all(3),
    "none-entry": [None, 0.0, 0.0],
    "complex-entry": [0.5, 0.5j, 0.0],
}


@pytest.mark.parametrize("bad", MISREAD_STATES.values(), ids=MISREAD_STATES.keys())
def test_misread_array_likes_are_rejected(bad: Any) -> None:
    c = _warm_ctrl
    for call, name in ((c.step, "x"), (c.solve, "x0"), (tmpc.xi, "x")):
        args = (bad,) if call != tmpc.xi else (1.0, bad, [0.1, 0.2])
        with pytest.raises(tmpc.TmpcError, match=f"`{name}`"):
            call(*args)


def test_misread_matrices_and_vertices_are_rejected() -> None:
    sq = [["1", "0", "0"], ["0", "1", "0"], ["0", "0", "0.2"]]
    with pytest.raises(tmpc.TmpcError, match="`Q`"):
        mk(Q=sq)
    with pytest.raises(tmpc.TmpcError, match="`R`"):
        mk(R=np.ma.array(R, mask=[[False, False], [False, True]]))
    with pytest.raises(tmpc.TmpcError, match="`vertices`"):
        tmpc.Workspace.polygon([["0", "0"], ["1", "0"], ["0", "1"]])
    with pytest.raises(tmpc.TmpcError, match="`b`"):
        tmpc.Workspace.from_halfspaces([[1, 0], [0, 1], [-1, -1]], b"\x01\x01\x01")


def test_numeric_array_likes_are_still_accepted() -> None:
    from fractions import Fraction

    ref = tmpc.xi(1.0, [0.5, -0.5, 0.0], [0.1, 0.2])
    ok: Any
    for ok in (
        (0.5, -0.5, 0),
        np.array([0.5, -0.5, 0.0], dtype=np.float32),
        [np.float64(0.5), np.int64(0) - 0.5, False],
        [Fraction(1, 2), Fraction(-1, 2), 0],  # objects with __float__
        np.ma.array(
            [0.5, -0.5, 0.0]
        ),  # a masked array without masked entries: its data
        np.array([0.5, -0.5, 0.0]).data,  # a memoryview: a typed buffer of doubles
    ):
        np.testing.assert_array_equal(tmpc.xi(1.0, ok, [0.1, 0.2]), ref)
        _check_input(_warm_ctrl.step(ok))


class _FloatRaises:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __float__(self) -> float:
        raise self.exc


class _ArrayRaises:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        raise self.exc


@pytest.mark.parametrize(
    "exc", [KeyboardInterrupt, MemoryError, SystemExit, RecursionError]
)
def test_other_errors_in_argument_conversion_propagate_unchanged(
    exc: type[BaseException],
) -> None:
    c = _warm_ctrl
    bad: Any
    for bad in ([_FloatRaises(exc()), 0.0, 0.0], _ArrayRaises(exc())):
        with pytest.raises(exc) as info:
            c.step(bad)
        assert type(info.value) is exc
    with pytest.raises(exc):
        mk(Q=[[_FloatRaises(exc()), 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(exc):
        tmpc.Workspace.polygon(_ArrayRaises(exc()))


@pytest.mark.parametrize("exc", [TypeError, ValueError, OverflowError])
def test_conversion_failures_name_the_argument(exc: type[BaseException]) -> None:
    c = _warm_ctrl
    bad: Any
    for bad in ([_FloatRaises(exc("nope")), 0.0, 0.0], _ArrayRaises(exc("nope"))):
        with pytest.raises(tmpc.TmpcError, match="`x`"):
            c.step(bad)


def test_messages_say_what_is_wrong() -> None:
    none_entry: Any = [None, 0, 0]
    with pytest.raises(tmpc.TmpcError, match=r"`x`: entry 0 is None, not a number"):
        _warm_ctrl.step(none_entry)
    with pytest.raises(
        tmpc.TmpcError, match=r"`Q`: entry \(1, 1\) is None, not a number"
    ):
        mk(Q=[[1, 0, 0], [0, None, 0], [0, 0, 1]])
    with pytest.raises(tmpc.TmpcError, match=r"`x`: entry 2 is a string"):
        _warm_ctrl.step([0, 0, "0"])  # type: ignore[arg-type]
    with pytest.raises(tmpc.TmpcError, match=r"`x`: entry 1 is not finite \(NaN\)"):
        _warm_ctrl.step([0, nan, 0])
    with pytest.raises(tmpc.TmpcError, match=r"`x`: entry 1 is masked"):
        _warm_ctrl.step(np.ma.array([0.5, 0.5, 0.0], mask=[False, True, False]))
    with pytest.raises(tmpc.TmpcError, match=r"`time_budget`: .*1 ns"):
        mk(time_budget=1e-12)
    mk(time_budget=1e-9)  # one nanosecond is the smallest budget


def test_simulate_steps_are_bounded_before_the_controller_is_touched() -> None:
    c = mk()
    c.step([0.0, 0.0, 0.0])
    for steps in (10**7 + 1, 10**10, 2**62, 2**70):
        with pytest.raises(tmpc.TmpcError, match=r"`steps`.*10000000"):
            tmpc.simulate(c, [0.0, 0.0, 0.0], steps=steps)
    assert c.last_step is not None  # rejected before the warm start was reset


def test_tolerance_keywords_default_to_the_core_settings() -> None:
    import inspect

    c = mk()
    params = inspect.signature(tmpc.Controller).parameters
    for name in ("state_tolerance", "nominal_tolerance", "accept_tolerance"):
        assert getattr(c, name) == params[name].default, name
    c2 = mk(state_tolerance=2e-6, nominal_tolerance=1e-9, accept_tolerance=2e-7)
    assert (c2.state_tolerance, c2.nominal_tolerance, c2.accept_tolerance) == (
        2e-6,
        1e-9,
        2e-7,
    )
    c2.step([0.0, 0.0, 0.0])
    assert c2.last_step is not None and c2.last_step.projection == 0.0


def test_a_state_just_outside_is_projected() -> None:
    c = mk()
    u = c.step([2.0 + 1e-7, 0.0, 0.0])
    _check_input(u)
    info = c.last_step
    assert info is not None and 0.0 < info.projection <= c.state_tolerance
    with pytest.raises(tmpc.TmpcError, match="`x`"):
        mk(state_tolerance=1e-8).step([2.0 + 1e-7, 0.0, 0.0])


def test_huge_workspace_inputs_are_rejected_at_once() -> None:
    # a list of 1e7 vertices was converted (3 s with the GIL held, deaf to Ctrl-C) before the
    # core's MAX_SIDES check; its length is checked first now
    import time

    big: Any = [[0.0, 0.0]] * 10**7
    t = time.perf_counter()
    with pytest.raises(tmpc.TmpcError, match="`vertices`: at most 256 vertices"):
        tmpc.Workspace.polygon(big)
    with pytest.raises(tmpc.TmpcError, match="`A`: at most 256 half-spaces"):
        tmpc.Workspace.from_halfspaces(big, [1.0, 1.0, 1.0])
    with pytest.raises(tmpc.TmpcError, match="`b`: at most 256 half-spaces"):
        tmpc.Workspace.from_halfspaces([[1, 0], [0, 1], [-1, -1]], big)
    assert time.perf_counter() - t < 0.5
