"""The numerical experiment of Section VI of the paper.

Schulze Darup & Worthmann, *Tailored MPC for mobile robots with very short
prediction horizons*, Section VI: a differential-drive robot with
``b = d = 0.1 m``, ``omega_max = 5 rad/s``, sampling period ``dt = 0.5 s``,
workspace ``C = [-2, 2]^2``, ``eta = 0.75``, ``Q = diag(1, 1, 0.2)``,
``R = diag(1.5, 0.5)``, ``beta = 10``, target ``x* = (1.5, 1.5, 0)`` and the
three initial states (26), simulated for the horizons ``N = 1`` and ``N = 5``.

This module holds that setup as constants, builds the matching
:class:`tmpc.Controller`, runs the six closed loops, checks the value decrease
(25) at every step, prints a table and writes ``summary.json`` together with the
figures ``fig3.png`` and ``fig4.png`` (see :mod:`tmpc_studies.plots`).

The compiled extension is imported lazily inside the functions that need it, so
the constants and the pure helpers (:func:`reference_constants`,
:func:`settle_step`, :func:`decrease_check`, :func:`format_table`) work without
it.

Examples
--------
>>> from tmpc_studies import paper
>>> paper.INITIAL_STATES.shape
(3, 3)
>>> summary = paper.run("out/paper", steps=60)  # doctest: +SKIP
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType, ModuleType
from typing import Any

import numpy as np
import tmpc as _tmpc

__all__ = [
    "BETA",
    "CASE_LABELS",
    "CONVERGENCE_TOL",
    "DECREASE_REL_TOL",
    "DT",
    "ETA",
    "FIG3",
    "FIG4",
    "GIF",
    "HORIZONS",
    "INITIAL_STATES",
    "OMEGA_MAX",
    "PAPER_PRINTED",
    "QUICK_HORIZONS",
    "QUICK_STEPS",
    "ROBOT",
    "STEPS",
    "SUMMARY",
    "TARGET",
    "TRACK_WIDTH",
    "WHEEL_DIAMETER",
    "WORKSPACE",
    "Q",
    "R",
    "controller",
    "decrease_check",
    "format_table",
    "motion_facts",
    "parking_statement",
    "reference_constants",
    "robot",
    "run",
    "settle_step",
    "summarize_run",
    "table_footer",
    "workspace",
]


def _frozen(a: Any) -> np.ndarray:
    """Return a read-only float copy of ``a`` (module constants must not be mutated)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


# --- Section VI parameters -------------------------------------------------------------

# The setup is defined once, in the Rust core (``OcpSpec::paper``); ``tmpc.setup("paper")``
# gives its parameters.
_SETUP = _tmpc.setup("paper")
_VERTICES = np.asarray(_SETUP["vertices"])

#: Wheel diameter ``d`` [m].
WHEEL_DIAMETER: float = float(_SETUP["wheel_diameter"])
#: Track width ``b`` [m].
TRACK_WIDTH: float = float(_SETUP["track_width"])
#: Bound ``omega_max`` on the wheel angular speeds [rad/s], see (2) and (4).
OMEGA_MAX: float = float(_SETUP["omega_max"])
#: Keyword arguments of :class:`tmpc.Robot` for the Section VI robot.
ROBOT: Mapping[str, float] = MappingProxyType(
    {
        "wheel_diameter": WHEEL_DIAMETER,
        "track_width": TRACK_WIDTH,
        "omega_max": OMEGA_MAX,
    }
)
#: Keyword arguments of :meth:`tmpc.Workspace.box`: ``C = {p : ||p||_inf <= 2 m}``.
WORKSPACE: Mapping[str, float] = MappingProxyType(
    {
        "xmin": float(_VERTICES[:, 0].min()),
        "xmax": float(_VERTICES[:, 0].max()),
        "ymin": float(_VERTICES[:, 1].min()),
        "ymax": float(_VERTICES[:, 1].max()),
    }
)
#: Sampling period ``dt`` [s].
DT: float = float(_SETUP["dt"])
#: Parameter ``eta`` of the rotation bound ``D`` (11).
ETA: float = float(_SETUP["eta"])
#: State weight ``Q`` of the stage cost (8).
Q: np.ndarray = _frozen(_SETUP["Q"])
#: Input weight ``R`` of the stage cost (8).
R: np.ndarray = _frozen(_SETUP["R"])
#: Extra input weight ``beta`` of the terminal stage cost ``l_phi`` (Section VI value).
BETA: float = float(_SETUP["beta"])
#: Target state ``x*`` [m, m, rad].
TARGET: np.ndarray = _frozen(_SETUP["target"])
#: The three initial states (26), one per row [m, m, rad].
INITIAL_STATES: np.ndarray = _frozen(
    [
        [-1.5, 1.5, 0.5 * math.pi],
        [-1.5, -1.5, math.pi],
        [1.5, -1.5, 0.0],
    ]
)
#: Short ASCII labels of the three initial states (26); the third is parallel parking.
CASE_LABELS: tuple[str, ...] = (
    "(-1.5, 1.5, pi/2)",
    "(-1.5, -1.5, pi)",
    "(1.5, -1.5, 0) parking",
)
#: Prediction horizons of Section VI.
HORIZONS: tuple[int, ...] = (1, 5)
#: Default number of closed-loop steps.
STEPS: int = 60
#: ``--quick``: horizons and steps (3 loops of 30 steps instead of 6 of 60).
QUICK_HORIZONS: tuple[int, ...] = (1,)
QUICK_STEPS: int = 30
#: Index (1-based) of the parallel-parking start in (26).
PARKING_CASE: int = 3
#: Values printed in Section VI; ``q`` there is ``q_any_target`` (see ERRATA.md).
PAPER_PRINTED: Mapping[str, float] = MappingProxyType(
    {"r": 0.0931, "q": 33.9739, "q_over_r": 365.1064}
)

#: ``||x_k - x*||_2`` below which the robot counts as arrived.
CONVERGENCE_TOL: float = 1e-3
#: (25) counts as held at step k if the margin is >= ``-DECREASE_REL_TOL * max(1, V_N(x_k))``.
DECREASE_REL_TOL: float = 1e-9

#: File names written by :func:`run` inside its output directory.
SUMMARY: str = "summary.json"
FIG3: str = "fig3.png"
FIG4: str = "fig4.png"
GIF: str = "paper.gif"

_Q_NOTE = (
    "q is computed by its definition (21), q = max over X∩E of ||x - x*||_Q^2 for the "
    "target x* = (1.5, 1.5, 0): q = 3.5^2 + 3.5^2 + 0.2 pi^2 ≈ {q:.4f}. The paper prints "
    "q ≈ 33.9739 = 4^2 + 4^2 + 0.2 pi^2, which is q_any_target ≈ {q_any:.4f}, the "
    "largest Q-distance between any two points of X∩E (the worst target anywhere in C); "
    "likewise its q/r ≈ 365.1064 is beta_min_any_target ≈ {b_any:.4f}, while "
    "beta_min = q/r ≈ {b_min:.4f}. r ≈ {r:.4f} agrees with the paper. beta = {beta:g} is "
    "below beta_min, so Theorem 6 does not formally cover these runs; the value decrease "
    "(25) is checked numerically at every step instead. See the paper's ERRATA.md."
)


def _tmpc() -> ModuleType:
    """Import and return the :mod:`tmpc` package with its compiled core.

    Kept in one place so the extension is only needed by the functions that
    build controllers or run simulations.

    Returns
    -------
    module
        The :mod:`tmpc` package.
    """
    import tmpc

    return tmpc


# --- building the Section VI objects -----------------------------------------------------


def robot() -> Any:
    """Build the Section VI robot.

    Returns
    -------
    tmpc.Robot
        ``Robot(wheel_diameter=0.1, track_width=0.1, omega_max=5.0)``.
    """
    return _tmpc().Robot(**ROBOT)


def workspace() -> Any:
    """Build the Section VI workspace ``C = [-2, 2]^2``.

    Returns
    -------
    tmpc.Workspace
        The box workspace.
    """
    return _tmpc().Workspace.box(**WORKSPACE)


def controller(horizon: int = 5, **overrides: Any) -> Any:
    """Build the Section VI controller for one prediction horizon.

    Parameters
    ----------
    horizon : int, default 5
        Prediction horizon ``N`` (the OCP (18) has ``N + 4`` steps).
    **overrides
        Replace any Section VI argument: ``robot`` (a :class:`tmpc.Robot`),
        ``workspace`` (a :class:`tmpc.Workspace`), or any keyword of
        :class:`tmpc.Controller` (``target``, ``dt``, ``eta``, ``Q``, ``R``,
        ``beta``, ...). Keywords are passed on unchanged.

    Returns
    -------
    tmpc.Controller
        The controller.

    Raises
    ------
    tmpc.TmpcError
        If the extension rejects an argument (for example ``horizon < 1``).
    """
    tmpc = _tmpc()
    kwargs: dict[str, Any] = {
        "target": np.array(TARGET),
        "dt": DT,
        "horizon": int(horizon),
        "eta": ETA,
        "Q": np.array(Q),
        "R": np.array(R),
        "beta": BETA,
    }
    rob = overrides.pop("robot", None)
    ws = overrides.pop("workspace", None)
    kwargs.update(overrides)
    if rob is None:
        rob = tmpc.Robot(**ROBOT)
    if ws is None:
        ws = tmpc.Workspace.box(**WORKSPACE)
    return tmpc.Controller(rob, ws, **kwargs)


# --- pure checks -------------------------------------------------------------------------


def reference_constants(
    *,
    wheel_diameter: float = WHEEL_DIAMETER,
    track_width: float = TRACK_WIDTH,
    omega_max: float = OMEGA_MAX,
    vertices: np.ndarray | None = None,
    target: Sequence[float] = tuple(TARGET),
    Q: np.ndarray = Q,
    R: np.ndarray = R,
    beta: float = BETA,
) -> dict[str, float | bool]:
    """Compute the constants ``r``, ``q`` of (21) in plain numpy, as a cross-check.

    ``r = min over the boundary of U of ||u||_R^2``, where ``U`` (4) is the diamond
    ``2|u1| + b|u2| <= d omega_max``: the minimum of a convex quadratic over each
    of its four edges. ``q = max over X∩E of ||x - x*||_Q^2``: a convex function
    on the polytope ``C x [x3* - pi, x3* + pi]``, so its maximum is at a vertex.
    ``q_any_target`` is the same maximum for the worst target anywhere in ``C``,
    the largest ``Q``-distance of two points of ``C`` with heading difference up
    to ``pi``; it is the value the paper prints as ``q`` (see ERRATA.md).

    Parameters
    ----------
    wheel_diameter, track_width, omega_max : float
        Robot parameters ``d``, ``b``, ``omega_max``.
    vertices : ndarray of shape (n, 2), optional
        Vertices of the convex workspace ``C``; default the Section VI box.
    target : sequence of 3 floats
        Target ``x*``.
    Q : ndarray of shape (3, 3)
        State weight.
    R : ndarray of shape (2, 2)
        Input weight.
    beta : float
        The ``beta`` to test against ``beta_min = q / r``.

    Returns
    -------
    dict
        Keys ``r``, ``q``, ``beta_min``, ``q_any_target``, ``beta_min_any_target``
        (floats) and ``beta_satisfies_theorem`` (bool, ``beta >= beta_min``).
    """
    Qm = np.asarray(Q, dtype=float)
    Rm = np.asarray(R, dtype=float)
    if vertices is None:
        w = WORKSPACE
        vertices = np.array(
            [
                [w["xmin"], w["ymin"]],
                [w["xmax"], w["ymin"]],
                [w["xmax"], w["ymax"]],
                [w["xmin"], w["ymax"]],
            ]
        )
    verts = np.asarray(vertices, dtype=float)
    xs = np.asarray(target, dtype=float)

    # (21), r: the diamond U has vertices (+-d w / 2, 0) and (0, +-d w / b).
    a = 0.5 * wheel_diameter * omega_max
    c = wheel_diameter * omega_max / track_width
    corners = [np.array(v) for v in ([a, 0.0], [0.0, c], [-a, 0.0], [0.0, -c])]
    r = math.inf
    for v1, v2 in zip(corners, corners[1:] + corners[:1]):
        e = v2 - v1
        # minimize (v1 + t e)^T R (v1 + t e) over t in [0, 1]
        t = float(np.clip(-(v1 @ Rm @ e) / (e @ Rm @ e), 0.0, 1.0))
        u = v1 + t * e
        r = min(r, float(u @ Rm @ u))

    # (21), q: vertices of C x {x3* - pi, x3* + pi}.
    q = 0.0
    for p in verts:
        for s in (-math.pi, math.pi):
            dx = np.array([p[0] - xs[0], p[1] - xs[1], s])
            q = max(q, float(dx @ Qm @ dx))
    q_any = 0.0
    for p in verts:
        for p2 in verts:
            for s in (-math.pi, math.pi):
                dx = np.array([p[0] - p2[0], p[1] - p2[1], s])
                q_any = max(q_any, float(dx @ Qm @ dx))
    return {
        "r": r,
        "q": q,
        "beta_min": q / r,
        "q_any_target": q_any,
        "beta_min_any_target": q_any / r,
        "beta_satisfies_theorem": bool(beta >= q / r),
    }


def settle_step(errors: Iterable[float], tol: float = CONVERGENCE_TOL) -> int | None:
    """First step after which the error stays within ``tol``.

    Parameters
    ----------
    errors : iterable of float
        ``||x_k - x*||_2`` for ``k = 0..K``.
    tol : float
        Tolerance.

    Returns
    -------
    int or None
        The smallest ``k`` with ``errors[j] <= tol`` for every ``j >= k``, or
        ``None`` if the last error is above ``tol`` (or not finite).

    Examples
    --------
    >>> settle_step([1.0, 1e-4, 1.0, 1e-4, 0.0], tol=1e-3)
    3
    """
    e = np.asarray(list(errors), dtype=float)
    outside = np.flatnonzero(~(e <= tol))  # NaN counts as outside
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return None if last == e.size - 1 else last + 1


def decrease_check(
    margin: Iterable[float], value: Iterable[float], rel_tol: float = DECREASE_REL_TOL
) -> tuple[bool, float]:
    """Check the value decrease (25) along a closed loop.

    (25) reads ``V_N(x_{k+1}) <= V_N(x_k) - l(x_k, u_k)``, i.e. a non-negative
    margin ``V_N(x_k) - l(x_k, u_k) - V_N(x_{k+1})``. A step counts as passing if
    its margin is ``>= -rel_tol * max(1, V_N(x_k))`` (round-off allowance).

    Parameters
    ----------
    margin : iterable of float
        Decrease margins for ``k = 0..K-1``.
    value : iterable of float
        ``V_N(x_k)``; only the first ``K`` entries are used.
    rel_tol : float
        Relative tolerance.

    Returns
    -------
    held : bool
        Whether (25) held at every step (``False`` if any margin is NaN).
    min_margin : float
        The smallest margin (``nan`` for an empty loop).
    """
    m = np.asarray(list(margin), dtype=float)
    v = np.asarray(list(value), dtype=float)[: m.size]
    if m.size == 0:
        return True, math.nan
    if v.size != m.size:
        raise ValueError(f"need {m.size} values V_N(x_k), got {v.size}")
    floor = -rel_tol * np.maximum(1.0, np.abs(v))
    return bool(np.all(m >= floor)), float(np.min(m))


def _first_run(mask: np.ndarray) -> list[int] | None:
    """``[first, last]`` of the first run of consecutive ``True`` entries, or None."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    a = b = int(idx[0])
    while b + 1 < mask.size and mask[b + 1]:
        b += 1
    return [a, b]


def motion_facts(
    x: Any, u: Any, *, target: Sequence[float], dt: float
) -> dict[str, Any]:
    """How a closed loop drives: direction, side, extent; the facts behind the README's words.

    The unicycle drives at the constant speed ``u1`` over a step, so the path length of
    step ``k`` is ``|u1_k| dt``: forward where ``u1 > 0``, backward where ``u1 < 0``. The
    side is measured against the straight line from ``x_0`` to ``x*``: the signed distance
    of every closed-loop position from it, positive to the left (looking from ``x_0``
    towards ``x*``).

    Parameters
    ----------
    x : array of shape (K + 1, 3)
        Closed-loop states.
    u : array of shape (K, 2)
        Applied inputs.
    target : sequence of 3 floats
        ``x*``.
    dt : float
        Sampling period [s].

    Returns
    -------
    dict
        ``direction`` (``"forward"`` if the forward path is at least the backward one, else
        ``"backward"``), ``run``: ``[first, last]`` steps of the first run of steps driving in
        that direction (``u1 > 0`` resp. ``u1 < 0``; None if there is none),
        ``forward_m``, ``backward_m`` (path lengths [m]), ``side`` (``"left"`` or
        ``"right"``: where the path goes farther from the line; ``"straight"`` if equally
        far), ``left_m``, ``right_m`` (the largest distances to each side [m]) and
        ``min_x1``, ``max_x1``, ``min_x2``, ``max_x2`` [m].
    """
    xs = np.asarray(x, dtype=float).reshape(-1, 3)
    us = np.asarray(u, dtype=float).reshape(-1, 2)
    u1 = us[:, 0]
    forward = float(np.sum(np.maximum(u1, 0.0)) * dt)
    backward = float(np.sum(np.maximum(-u1, 0.0)) * dt)
    direction = "forward" if forward >= backward else "backward"
    run = _first_run(u1 > 0.0 if direction == "forward" else u1 < 0.0)
    s = xs[0, :2]
    d = np.asarray(target, dtype=float)[:2] - s
    length = float(np.hypot(d[0], d[1]))
    if length > 0.0:
        lateral = (d[0] * (xs[:, 1] - s[1]) - d[1] * (xs[:, 0] - s[0])) / length
    else:
        lateral = np.zeros(xs.shape[0])
    left = max(float(lateral.max()), 0.0)
    right = max(float(-lateral.min()), 0.0)
    side = "left" if left > right else ("right" if right > left else "straight")
    return {
        "direction": direction,
        "run": run,
        "forward_m": forward,
        "backward_m": backward,
        "side": side,
        "left_m": left,
        "right_m": right,
        "min_x1": float(xs[:, 0].min()),
        "max_x1": float(xs[:, 0].max()),
        "min_x2": float(xs[:, 1].min()),
        "max_x2": float(xs[:, 1].max()),
    }


def _motion_clause(row: Mapping[str, Any]) -> str:
    """``u1 > 0 for steps 0–26, 3.20 m forward, smallest x1 1.24 m, then ...`` of one row."""
    m = row["motion"]
    fwd = m["direction"] == "forward"
    main, other = (m["forward_m"], m["backward_m"]) if fwd else (m["backward_m"], m["forward_m"])
    parts = []
    if m["run"] is not None:
        a, b = m["run"]
        parts.append(f"u1 {'>' if fwd else '<'} 0 for steps {a}–{b}")
    parts.append(f"{main:.2f} m {m['direction']}")
    parts.append(f"smallest x1 {m['min_x1']:.2f} m")
    text = ", ".join(parts)
    if round(other, 2) > 0:
        text += f", then {other:.2f} m {'backward' if fwd else 'forward'} onto x*"
    return text


def parking_statement(rows: Sequence[Mapping[str, Any]], case: int | None = None) -> str:
    """The README's sentence on the parallel-parking case, written from the rows' facts.

    Parameters
    ----------
    rows : sequence of mapping
        Rows of :func:`summarize_run` (with ``motion``); those of ``case`` are used.
    case : int, optional
        The case described; default the parallel-parking start (26), case 3.

    Returns
    -------
    str
        One sentence, e.g. "In the parallel-parking case both horizons drive forward around
        the left of the line from x0 to x* (N = 1: u1 > 0 for steps 0–26, ...)."

    Raises
    ------
    ValueError
        If no row has that case.
    """
    case = PARKING_CASE if case is None else int(case)
    mine = sorted((r for r in rows if r["case"] == case), key=lambda r: r["N"])
    if not mine:
        raise ValueError(f"no row of case {case}")
    how = {(r["motion"]["direction"], r["motion"]["side"]) for r in mine}
    line = "of the line from x0 to x*"
    if len(how) == 1:
        direction, side = how.pop()
        who = (
            f"N = {mine[0]['N']} drives"
            if len(mine) == 1
            else ("both horizons drive" if len(mine) == 2 else "every horizon drives")
        )
        if len(mine) == 1:
            detail = _motion_clause(mine[0])
        else:
            detail = "; ".join(f"N = {r['N']}: {_motion_clause(r)}" for r in mine)
        return f"In the parallel-parking case {who} {direction} around the {side} {line} ({detail})."
    each = "; ".join(
        f"N = {r['N']} drives {r['motion']['direction']} around the {r['motion']['side']} "
        f"({_motion_clause(r)})"
        for r in mine
    )
    return f"In the parallel-parking case (sides {line}), {each}."


def summarize_run(
    cl: Any,
    *,
    case: int,
    horizon: int,
    x0: Sequence[float],
    target: Sequence[float],
    constants: Mapping[str, Any],
    tol: float = CONVERGENCE_TOL,
    label: str | None = None,
) -> dict[str, Any]:
    """Reduce one closed loop to a row of the Section VI table.

    Parameters
    ----------
    cl : tmpc closed-loop result
        Anything with the attributes of the result of :func:`tmpc.simulate` used
        here: ``x``, ``value``, ``decrease_margin``, ``fallbacks``,
        ``solve_time``, ``max_violation``.
    case : int
        1-based index of the initial state in (26).
    horizon : int
        Prediction horizon ``N``.
    x0 : sequence of 3 floats
        Initial state.
    target : sequence of 3 floats
        Target ``x*``.
    constants : mapping
        ``Controller.constants()``; ``beta_satisfies_theorem`` is copied.
    tol : float
        Convergence tolerance on ``||x_k - x*||_2``.
    label : str, optional
        Label of the initial state; default ``CASE_LABELS[case - 1]`` if any.

    Returns
    -------
    dict
        Keys ``case``, ``label``, ``x0``, ``N``, ``steps``, ``V0``,
        ``settle_step``, ``final_error``, ``decrease_held``, ``min_margin``,
        ``fallbacks``, ``median_step_us``, ``max_step_us``, ``max_violation``,
        ``beta_satisfies_theorem`` and ``motion`` (:func:`motion_facts`; the
        sampling period is ``constants["dt"]`` if given, else :data:`DT`).
    """
    x = np.asarray(cl.x, dtype=float)
    value = np.asarray(cl.value, dtype=float)
    times = np.asarray(cl.solve_time, dtype=float)
    err = np.linalg.norm(x - np.asarray(target, dtype=float), axis=1)
    held, min_margin = decrease_check(cl.decrease_margin, value)
    if label is None:
        label = (
            CASE_LABELS[case - 1] if 1 <= case <= len(CASE_LABELS) else f"case {case}"
        )
    return {
        "case": int(case),
        "label": label,
        "x0": [float(v) for v in x0],
        "N": int(horizon),
        "steps": int(x.shape[0] - 1),
        "V0": float(value[0]),
        "settle_step": settle_step(err, tol),
        "final_error": float(err[-1]),
        "decrease_held": held,
        "min_margin": min_margin,
        "fallbacks": int(cl.fallbacks),
        "median_step_us": float(np.median(times) * 1e6) if times.size else math.nan,
        "max_step_us": float(np.max(times) * 1e6) if times.size else math.nan,
        "max_violation": float(cl.max_violation),
        "beta_satisfies_theorem": bool(constants["beta_satisfies_theorem"]),
        "motion": motion_facts(
            x, cl.u, target=target, dt=float(constants.get("dt", DT))
        ),
    }


# --- the table ---------------------------------------------------------------------------


def _fmt_float(fmt: str) -> Any:
    """Return a formatter that prints floats with ``fmt`` and ``-`` for None/NaN."""

    def f(v: Any) -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "-"
        return format(v, fmt)

    return f


def _fmt_settle(row: Mapping[str, Any]) -> str:
    """Format the settle step, ``>K`` if the loop did not stay within the tolerance."""
    k = row.get("settle_step")
    return f">{row.get('steps', '?')}" if k is None else str(k)


def _yes_no(v: Any) -> str:
    """Format a bool as ``yes``/``no``."""
    return "yes" if v else "no"


# (header, formatter of the row, right-aligned); the rows are in the order of the cases, and
# what the headers abbreviate is said by table_footer.
_COLUMNS: tuple[tuple[str, Any, bool], ...] = (
    ("x0", lambda r: str(r.get("label", "")), False),
    ("N", lambda r: str(r["N"]), True),
    ("V_N(x0)", lambda r: _fmt_float(".4f")(r["V0"]), True),
    ("settle", _fmt_settle, True),
    ("final err", lambda r: _fmt_float(".2e")(r["final_error"]), True),
    ("(25)", lambda r: _yes_no(r["decrease_held"]), False),
    ("min margin", lambda r: _fmt_float(".2e")(r["min_margin"]), True),
    ("fallbacks", lambda r: str(r["fallbacks"]), True),
    ("med us", lambda r: _fmt_float(".0f")(r["median_step_us"]), True),
    ("max us", lambda r: _fmt_float(".0f")(r["max_step_us"]), True),
)


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Format rows of :func:`summarize_run` as an aligned plain-text table.

    Parameters
    ----------
    rows : sequence of mapping
        Rows as in ``summary["rows"]``.

    Returns
    -------
    str
        Header line, a dashed rule and one line per row (no trailing newline).
    """
    cells = [[h for h, _, _ in _COLUMNS]]
    cells += [[f(row) for _, f, _ in _COLUMNS] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(_COLUMNS))]

    def line(items: Sequence[str]) -> str:
        parts = [
            s.rjust(w) if right else s.ljust(w)
            for s, w, (_, _, right) in zip(items, widths, _COLUMNS)
        ]
        return "  ".join(parts).rstrip()

    out = [line(cells[0]), "  ".join("-" * w for w in widths)]
    out += [line(c) for c in cells[1:]]
    return "\n".join(out)


def table_footer(summary: Mapping[str, Any]) -> str:
    """The lines printed under :func:`format_table`: what the columns mean, Theorem 6's condition.

    Parameters
    ----------
    summary : mapping
        The result of :func:`run` (``rows``, ``constants``, ``tolerances``).

    Returns
    -------
    str
        Lines of at most 100 characters (no trailing newline).
    """
    rows = summary["rows"]
    tol = summary.get("tolerances", {}).get("convergence", CONVERGENCE_TOL)
    k = summary.get("constants", {})
    held = {bool(r["beta_satisfies_theorem"]) for r in rows}
    if held == {False}:
        theorem = (
            f"beta = {BETA:g} < q/r = {k.get('beta_min', math.nan):.1f}: Theorem 6's condition "
            "does not hold; (25) is checked numerically."
        )
    elif held == {True}:
        theorem = "beta >= q/r in every run: Theorem 6 guarantees (25)."
    else:
        theorem = "beta >= q/r in some runs only (see summary.json, beta_satisfies_theorem)."
    return "\n".join(
        [
            f"settle: the step from which ||x_k - x*|| <= {tol:g}; (25): the value decrease held "
            "at every step;",
            "min margin: its smallest margin; med/max us: step times in microseconds (max: the "
            "cold step 0).",
            theorem,
        ]
    )


# --- the experiment ----------------------------------------------------------------------


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats into JSON-safe values."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def run(
    out_dir: str | Path,
    steps: int = STEPS,
    horizons: Sequence[int] = HORIZONS,
    progress: bool = True,
    *,
    print_table: bool = True,
    animate: bool = False,
) -> dict[str, Any]:
    """Run the Section VI experiment and write its summary and figures.

    For every initial state of (26) and every horizon, the Section VI controller
    is built and :func:`tmpc.simulate` runs ``steps`` closed-loop steps. Each run
    is reduced to a row (:func:`summarize_run`); the decrease (25) is checked at
    every step whatever ``beta`` is.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created if missing). Receives ``summary.json``,
        ``fig3.png`` and ``fig4.png``.
    steps : int, default 60
        Closed-loop steps ``K`` per run (``>= 1``).
    horizons : sequence of int, default (1, 5)
        Prediction horizons ``N`` (each ``>= 1``).
    progress : bool, default True
        Print one progress line per run to stderr, one before the figures are drawn, and
        with ``animate`` the counters of the plans and frames.
    print_table : bool, default True
        Print the result table to stdout.
    animate : bool, default False
        Also write ``paper.gif`` (:func:`tmpc_studies.animate.animate`): the closed loops
        side by side per horizon, with the controller's plan at every step
        (:func:`tmpc_studies.animate.plans_along`).

    Returns
    -------
    dict
        The content of ``summary.json``: keys ``experiment``, ``parameters``,
        ``constants``, ``paper_printed``, ``note``, ``tolerances``, ``rows``,
        ``all_decrease_held``, ``all_converged``, ``statements`` (sentences of the
        README written from the rows, :func:`parking_statement`), ``files``; with
        ``animate``, also ``animation`` (what :func:`tmpc_studies.animate.animate`
        reports).

    Raises
    ------
    ValueError
        If ``steps`` or a horizon is not a positive integer.
    tmpc.TmpcError, tmpc.SolverError
        From the extension.
    """
    from tmpc_studies import plots

    steps = int(steps)
    hs = tuple(int(n) for n in horizons)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if not hs or min(hs) < 1:
        raise ValueError(f"horizons must be positive integers, got {list(horizons)}")
    tmpc = _tmpc()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    rows: list[dict[str, Any]] = []
    traces: list[dict[str, Any]] = []
    loops: list[dict[str, Any]] = []
    constants: dict[str, Any] = {}
    ws_vertices = None
    radius = 0.0
    n_runs = len(INITIAL_STATES) * len(hs)
    for i, x0 in enumerate(INITIAL_STATES, start=1):
        for n in hs:
            ctrl = controller(n)
            if not constants:
                constants = {k: _jsonable(v) for k, v in ctrl.constants().items()}
                ws_vertices = np.asarray(ctrl.workspace.vertices, dtype=float)
                # the footprint (tmpc.Robot(..., radius=...)) where the core has one
                radius = float(getattr(ctrl.robot, "radius", 0.0) or 0.0)
            t0 = time.perf_counter()
            cl = tmpc.simulate(ctrl, np.array(x0), steps=steps)
            wall = time.perf_counter() - t0
            row = summarize_run(
                cl,
                case=i,
                horizon=n,
                x0=x0,
                target=TARGET,
                constants=ctrl.constants(),
            )
            rows.append(row)
            traces.append(
                {
                    "case": i,
                    "N": n,
                    "predicted_x": np.asarray(cl.predicted_x, dtype=float),
                    "x": np.asarray(cl.x, dtype=float),
                    "value": np.asarray(cl.value, dtype=float),
                    "wheel_speeds": np.asarray(cl.wheel_speeds, dtype=float),
                }
            )
            if animate:
                loops.append(
                    {
                        "x": np.asarray(cl.x, dtype=float),
                        "u": np.asarray(cl.u, dtype=float),
                        "ctrl": ctrl,
                        "case": i,
                        "N": n,
                    }
                )
            if progress:
                print(
                    f"[tmpc paper] run {len(rows)}/{n_runs}: case {i} {CASE_LABELS[i - 1]}, "
                    f"N={n}: {steps} steps in {wall:.2f} s, V_N(x0)={row['V0']:.4f}, "
                    f"final err {row['final_error']:.1e}, fallbacks {row['fallbacks']}",
                    file=sys.stderr,
                    flush=True,
                )

    q_note = _Q_NOTE.format(
        q=constants.get("q", math.nan),
        q_any=constants.get("q_any_target", math.nan),
        b_any=constants.get("beta_min_any_target", math.nan),
        b_min=constants.get("beta_min", math.nan),
        r=constants.get("r", math.nan),
        beta=BETA,
    )
    summary: dict[str, Any] = {
        "experiment": "Schulze Darup & Worthmann, Tailored MPC for mobile robots, Section VI",
        "parameters": {
            "wheel_diameter": WHEEL_DIAMETER,
            "track_width": TRACK_WIDTH,
            "omega_max": OMEGA_MAX,
            "dt": DT,
            "workspace": dict(WORKSPACE),
            "eta": ETA,
            "Q": Q,
            "R": R,
            "beta": BETA,
            "target": TARGET,
            "initial_states": INITIAL_STATES,
            "horizons": list(hs),
            "steps": steps,
        },
        "constants": constants,
        "paper_printed": dict(PAPER_PRINTED),
        "note": q_note,
        "tolerances": {
            "convergence": CONVERGENCE_TOL,
            "decrease_rel": DECREASE_REL_TOL,
        },
        "rows": rows,
        "all_decrease_held": all(r["decrease_held"] for r in rows),
        "all_converged": all(r["settle_step"] is not None for r in rows),
        "statements": {},
        "files": {"summary": SUMMARY, "fig3": FIG3, "fig4": FIG4},
    }
    if any(r["case"] == PARKING_CASE for r in rows):
        summary["statements"]["parking"] = parking_statement(rows)
    if animate:
        summary["animation"] = _write_animation(out / GIF, loops, ws_vertices, progress)
        summary["files"]["animation"] = GIF
    summary = _jsonable(summary)
    with open(out / SUMMARY, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2, allow_nan=False, ensure_ascii=False)
        fh.write("\n")

    labels = {i: f"case {i}: {lab}" for i, lab in enumerate(CASE_LABELS, start=1)}
    if progress:
        print(f"[tmpc paper] writing {FIG3} and {FIG4}", file=sys.stderr, flush=True)
    plots.plot_fig3(
        out / FIG3,
        traces,
        workspace=ws_vertices,
        target=TARGET,
        case_labels=labels,
        footprint_radius=radius,
    )
    plots.plot_fig4(out / FIG4, traces, omega_max=OMEGA_MAX, case_labels=labels)

    if print_table:
        print(format_table(rows), flush=True)
        print(table_footer(summary), flush=True)
    return summary


def _write_animation(
    path: Path, loops: Sequence[Mapping[str, Any]], vertices: Any, progress: bool
) -> dict[str, Any]:
    """Write the paper's GIF: one panel per horizon, the three cases in their colours."""
    from tmpc_studies import animate as anim

    items = []
    bar = anim.Progress("tmpc paper: plans", len(loops), enabled=progress)
    for lp in loops:
        plans, mismatch = anim.plans_along(lp["ctrl"], lp["x"], lp["u"])
        items.append(
            {
                "x": lp["x"],
                "plans": plans,
                "plan_mismatch": mismatch,
                "panel": f"N = {lp['N']}",
                "color": f"C{(int(lp['case']) - 1) % 10}",
                "label": f"case {lp['case']}: {CASE_LABELS[int(lp['case']) - 1]}",
            }
        )
        bar.update(note=f"case {lp['case']}, N = {lp['N']}")
    report = anim.animate(
        items,
        vertices,
        path,
        target=TARGET,
        robot=loops[0]["ctrl"].robot if loops else None,
        dt=DT,
        progress=progress,
    )
    report["plan_mismatch_max"] = max(
        (float(np.max(it["plan_mismatch"], initial=0.0)) for it in items), default=0.0
    )
    return report
