"""Parking in rooms with static obstacles: random starts in three maps.

``python -m tmpc_studies rooms [--quick] [--starts N] [--horizon N] [--seed S] --out DIR``

For each map (an L-shaped room, a room with four obstacles, a narrow corridor with a parking
bay) a :class:`tmpc.Navigator` with the footprint radius :data:`RADIUS` parks the robot of
Section VI (``d = b = 0.1`` m, ``omega_max = 5`` rad/s, ``dt = 0.5`` s, ``eta = 0.75``,
``Q = diag(1, 1, 0.2)``, ``R = diag(1.5, 0.5)``, ``beta = 10``) at the map's target from random
starts: positions uniform in the union of the shrunk cells (the positions the cover can start
from; the share of the footprint-free positions it covers is reported), headings uniform in
``[-pi, pi)``.

Per run it records whether and when the robot parked (position within :data:`PARK_TOL` m of
x*, heading within :data:`PARK_TOL` rad modulo ``2 pi``, from that step on), the steps and the
time to park, the step times (every step, switches apart) and collisions by a *dense check
independent of the controller*: :data:`DENSE` points per sampling period of the continuous
path (:func:`tmpc.xi`) are tested against the room and the obstacle polygons with plain numpy
geometry (point-in-polygon and point-to-segment distances); a point whose distance to a wall
or an obstacle is below ``RADIUS - COLLISION_TOL`` (or that lies outside the free space) is a
collision.

Writes ``DIR/rooms.json`` (summary and per-run rows) and ``DIR/rooms.png`` (the maps, their
cells, waypoints and closed loops), and prints a table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAPS", "RADIUS", "clearance", "main", "plot_rooms", "run", "sample_starts"]

#: Footprint radius of the robot [m].
RADIUS = 0.1
#: Parking tolerance (m for the position, rad for the heading).
PARK_TOL = 1e-3
#: Points per sampling period of the dense footprint check.
DENSE = 64
#: Clearance below ``RADIUS - COLLISION_TOL`` counts as a collision [m]: the controllers keep
#: the reference point in the shrunk cells to SET_TOL = 1e-9 m; the rest is rounding.
COLLISION_TOL = 1e-8
#: Steps simulated per run (a run that has not parked by then is a failure).
MAX_STEPS = 600

ROBOT = {"wheel_diameter": 0.1, "track_width": 0.1, "omega_max": 5.0}
PARAMS: dict[str, Any] = {
    "dt": 0.5,
    "eta": 0.75,
    "Q": np.diag([1.0, 1.0, 0.2]),
    "R": np.diag([1.5, 0.5]),
    "beta": 10.0,
}

#: The maps: room vertices, convex obstacles, target pose.
MAPS: dict[str, dict[str, Any]] = {
    "L-shaped room": {
        "room": [(0.0, 0.0), (4.0, 0.0), (4.0, 1.5), (1.5, 1.5), (1.5, 4.0), (0.0, 4.0)],
        "obstacles": [],
        "target": (0.75, 3.3, 0.5 * math.pi),
    },
    "room with 4 obstacles": {
        "room": [(0.0, 0.0), (5.0, 0.0), (5.0, 4.0), (0.0, 4.0)],
        "obstacles": [
            [(1.0, 1.0), (1.6, 1.0), (1.6, 1.6), (1.0, 1.6)],
            [(3.0, 0.6), (3.8, 0.8), (3.3, 1.5)],
            [(1.2, 2.5), (2.8, 2.5), (2.8, 2.9), (1.2, 2.9)],
            [(3.6, 2.2), (4.2, 2.4), (4.1, 3.0), (3.6, 3.1), (3.3, 2.6)],
        ],
        "target": (4.4, 3.5, 0.0),
    },
    "corridor with a parking bay": {
        "room": [
            (0.0, 0.0), (2.0, 0.0), (2.0, 0.8), (5.0, 0.8), (5.0, 0.2),
            (5.6, 0.2), (5.6, 1.3), (2.0, 1.3), (2.0, 2.0), (0.0, 2.0),
        ],  # fmt: skip
        "obstacles": [],
        "target": (5.3, 0.45, -0.5 * math.pi),
    },
}


def make_navigator(name: str, horizon: int = 1) -> Any:
    """The navigator of map ``name``."""
    import tmpc

    m = MAPS[name]
    return tmpc.Navigator(
        tmpc.Robot(**ROBOT),
        tmpc.Map(m["room"], m["obstacles"]),
        m["target"],
        horizon=horizon,
        radius=RADIUS,
        **PARAMS,
    )


# --- independent geometry (numpy only) -------------------------------------------------------


def _segments(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return poly, np.roll(poly, -1, axis=0)


def _seg_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (M, 2) to the segments ``a``-``b`` (S, 2): shape (M,)."""
    ab = b - a  # (S, 2)
    ap = p[:, None, :] - a[None, :, :]  # (M, S, 2)
    t = np.clip(np.einsum("msk,sk->ms", ap, ab) / np.einsum("sk,sk->s", ab, ab), 0.0, 1.0)
    d = ap - t[:, :, None] * ab[None, :, :]
    return np.sqrt(np.einsum("msk,msk->ms", d, d)).min(axis=1)


def _inside(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test (boundary points count either way)."""
    a, b = _segments(poly)
    x, y = p[:, 0:1], p[:, 1:2]
    cond = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    return (np.sum(cond & (x < xc), axis=1) % 2) == 1


def clearance(points: np.ndarray, room: np.ndarray, obstacles: Sequence[np.ndarray]) -> np.ndarray:
    """Signed clearance of points: the distance to the nearest wall or obstacle edge, negative
    for points outside the room or inside an obstacle."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    d = _seg_distance(p, *_segments(room))
    free = _inside(p, room)
    for o in obstacles:
        d = np.minimum(d, _seg_distance(p, *_segments(o)))
        free &= ~_inside(p, o)
    return np.where(free, d, -d)


def _in_convex(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = _segments(poly)
    e = b - a
    cross = e[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (
        p[:, None, 0] - a[None, :, 0]
    )
    return np.all(cross >= 0.0, axis=1)


def sample_starts(nav: Any, n: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """``n`` starts uniform in the union of the shrunk cells (headings uniform in
    ``[-pi, pi)``), and the share of the footprint-free positions the shrunk cells cover."""
    m = nav.map
    room = np.asarray(m.room)
    obstacles = [np.asarray(o) for o in m.obstacles]
    shrunk = [np.asarray(c["shrunk"]) for c in nav.cells]
    lo, hi = room.min(axis=0), room.max(axis=0)
    starts: list[np.ndarray] = []
    clear_n = covered_n = 0
    while len(starts) < n:
        p = rng.uniform(lo, hi, size=(4 * n, 2))
        covered = np.zeros(len(p), dtype=bool)
        for s in shrunk:
            covered |= _in_convex(p, s)
        clear = clearance(p, room, obstacles) >= RADIUS
        clear_n += int(clear.sum())
        covered_n += int((clear & covered).sum())
        for q in p[covered]:
            if len(starts) < n:
                starts.append(np.array([q[0], q[1], rng.uniform(-math.pi, math.pi)]))
    return np.array(starts), covered_n / max(clear_n, 1)


# --- the runs --------------------------------------------------------------------------------


def _dense_min_clearance(x: np.ndarray, u: np.ndarray, dt: float, room: np.ndarray,
                         obstacles: Sequence[np.ndarray]) -> float:  # fmt: skip
    import tmpc

    pts = []
    ts = np.linspace(0.0, dt, DENSE + 1)
    for k in range(len(u)):
        if not np.any(u[k]):
            pts.append(x[k, :2])
            continue
        for t in ts:
            pts.append(tmpc.xi(float(t), x[k], u[k])[:2])
    return float(clearance(np.array(pts), room, obstacles).min())


def _parked_step(x: np.ndarray, target: np.ndarray) -> int | None:
    """First step from which the state stays within PARK_TOL of the target."""
    dp = np.linalg.norm(x[:, :2] - target[:2], axis=1)
    dh = np.abs((x[:, 2] - target[2] + math.pi) % (2.0 * math.pi) - math.pi)
    ok = (dp <= PARK_TOL) & (dh <= PARK_TOL)
    if not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return int(bad[-1] + 1) if len(bad) else 0


def run_map(name: str, starts: np.ndarray, horizon: int = 1, keep: int = 0) -> dict[str, Any]:
    """Run every start of one map; return per-run rows, step times and ``keep`` loops."""
    import tmpc

    nav = make_navigator(name, horizon)
    room = np.asarray(nav.map.room)
    obstacles = [np.asarray(o) for o in nav.map.obstacles]
    target = np.asarray(nav.target)
    rows: list[dict[str, Any]] = []
    step_times: list[np.ndarray] = []
    switch_times: list[np.ndarray] = []
    plan_times: list[float] = []
    loops: list[np.ndarray] = []
    for i, x0 in enumerate(starts):
        row: dict[str, Any] = {"map": name, "x0": [float(v) for v in x0]}
        try:
            nl = tmpc.simulate(nav, x0, MAX_STEPS)
        except (tmpc.TmpcError, tmpc.SolverError) as exc:
            row.update(error=f"{type(exc).__name__}: {exc}", reached=False, collision=False)
            rows.append(row)
            continue
        x, u = np.asarray(nl.x), np.asarray(nl.u)
        k = _parked_step(x, target)
        # the dense check up to the parking step (and a few beyond), or the whole loop
        upto = len(u) if k is None else min(len(u), k + 5)
        clear = _dense_min_clearance(x[: upto + 1], u[:upto], nav.dt, room, obstacles)
        st = np.asarray(nl.closed_loop.solve_time)
        sw = np.asarray(nl.switch_time)
        mask = np.ones(len(st), dtype=bool)
        mask[[s for s in nl.switch_steps if s < len(st)]] = False
        mask[0] = False
        step_times.append(st[mask])
        switch_times.append(sw)
        plan_times.append(float(nl.plan_time))
        row.update(
            reached=k is not None,
            park_step=k,
            park_time=None if k is None else k * nav.dt,
            min_clearance=clear,
            collision=bool(clear < RADIUS - COLLISION_TOL),
            phases=len(nl.route_cells),
            switches=len(nl.switch_steps),
            route_length=float(nl.route_length),
            first_step_time=float(st[0]),
            max_violation=float(nl.closed_loop.max_violation),
        )
        rows.append(row)
        if i < keep:
            loops.append({"x": x[: (len(x) if k is None else k + 1)], "goals": np.asarray(nl.goals)})
    return {
        "rows": rows,
        "step_times": np.concatenate(step_times) if step_times else np.zeros(0),
        "switch_times": np.concatenate(switch_times) if switch_times else np.zeros(0),
        "plan_times": np.array(plan_times),
        "loops": loops,
        "cells": [np.asarray(c["shrunk"]) for c in nav.cells],
        "cell_polygons": [np.asarray(c["polygon"]) for c in nav.cells],
        "waypoints": np.array([np.asarray(o["waypoint"]) for o in nav.overlaps]).reshape(-1, 2),
        "room": room,
        "obstacles": obstacles,
        "target": target,
    }


def _stats(v: np.ndarray) -> dict[str, float | None]:
    """Median, 99th percentile and maximum [ms] of times in seconds."""
    if len(v) == 0:
        return {"median_ms": None, "p99_ms": None, "max_ms": None, "count": 0}
    return {
        "median_ms": float(np.median(v) * 1e3),
        "p99_ms": float(np.percentile(v, 99) * 1e3),
        "max_ms": float(np.max(v) * 1e3),
        "count": len(v),
    }


def run(out: str | Path, *, starts: int = 340, horizon: int = 1, seed: int = 0,
        quick: bool = False, progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Run the study; write ``rooms.json`` and ``rooms.png`` into ``out``; return the summary.

    ``quick`` runs 8 starts per map."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = 8 if quick else starts
    rng = np.random.default_rng(seed)
    per_map: dict[str, Any] = {}
    results: dict[str, dict[str, Any]] = {}
    for name in MAPS:
        t0 = time.perf_counter()
        nav = make_navigator(name, horizon)
        x0s, coverage = sample_starts(nav, n, rng)
        res = run_map(name, x0s, horizon, keep=12)
        results[name] = res
        rows = res["rows"]
        parked = [r for r in rows if r.get("reached")]
        per_map[name] = {
            "runs": len(rows),
            "reached": len(parked),
            "collisions": sum(1 for r in rows if r.get("collision")),
            "errors": sum(1 for r in rows if "error" in r),
            "cells": len(nav.cells),
            "overlaps": len(nav.overlaps),
            "coverage": coverage,
            "min_clearance": min((r["min_clearance"] for r in rows if "min_clearance" in r),
                                 default=None),  # fmt: skip
            "park_steps_median": float(np.median([r["park_step"] for r in parked]))
            if parked else None,
            "park_steps_max": max((r["park_step"] for r in parked), default=None),
            "park_time_median_s": float(np.median([r["park_time"] for r in parked]))
            if parked else None,
            "switches_median": float(np.median([r["switches"] for r in parked]))
            if parked else None,
            "step_time": _stats(res["step_times"]),
            "switch_time": _stats(res["switch_times"]),
            "first_step_time": _stats(np.array([r["first_step_time"] for r in parked])),
            "plan_time": _stats(res["plan_times"]),
            "wall_s": time.perf_counter() - t0,
        }
        if progress:
            s = per_map[name]
            print(f"{name}: {s['reached']}/{s['runs']} parked, {s['collisions']} collisions "
                  f"({s['wall_s']:.0f} s)", file=sys.stderr, flush=True)  # fmt: skip
    all_rows = [r for res in results.values() for r in res["rows"]]
    summary = {
        "radius": RADIUS,
        "horizon": horizon,
        "seed": seed,
        "runs": len(all_rows),
        "reached": sum(1 for r in all_rows if r.get("reached")),
        "collisions": sum(1 for r in all_rows if r.get("collision")),
        "maps": per_map,
        "step_time": _stats(np.concatenate([r["step_times"] for r in results.values()])),
        "switch_time": _stats(np.concatenate([r["switch_times"] for r in results.values()])),
        "files": {"json": "rooms.json", "figure": "rooms.png"},
    }
    (out / "rooms.json").write_text(json.dumps({**summary, "rows": all_rows}, indent=1))
    plot_rooms(results, out / "rooms.png")
    return summary


def format_table(summary: dict[str, Any]) -> str:
    """The summary as a text table."""
    head = (f"{'map':28s} {'parked':>9s} {'coll.':>5s} {'cover':>6s} {'steps med/max':>13s} "
            f"{'step ms med/p99/max':>20s} {'switch ms med/p99/max':>22s}")  # fmt: skip
    lines = [head, "-" * len(head)]

    def mm(d: dict[str, float | None]) -> str:
        if d["median_ms"] is None:
            return "-"
        return f"{d['median_ms']:.3f}/{d['p99_ms']:.2f}/{d['max_ms']:.1f}"

    for name, s in summary["maps"].items():
        steps = "-" if s["park_steps_median"] is None else (
            f"{s['park_steps_median']:.0f}/{s['park_steps_max']}")  # fmt: skip
        lines.append(
            f"{name:28s} {s['reached']:>4d}/{s['runs']:<4d} {s['collisions']:>5d} "
            f"{100 * s['coverage']:>5.1f}% {steps:>13s} {mm(s['step_time']):>20s} "
            f"{mm(s['switch_time']):>22s}"
        )
    lines.append(
        f"total: {summary['reached']}/{summary['runs']} parked, {summary['collisions']} "
        f"collisions (radius {summary['radius']} m, N = {summary['horizon']})"
    )
    return "\n".join(lines)


def plot_rooms(results: dict[str, dict[str, Any]], path: Path) -> None:
    """One panel per map: room, obstacles, shrunk cells, waypoints, closed loops, target."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    fig = Figure(figsize=(5.0 * len(results), 4.6))
    axes = fig.subplots(1, len(results))
    for ax, (name, res) in zip(np.atleast_1d(axes), results.items()):
        ax.add_patch(Polygon(res["room"], closed=True, fill=False, lw=1.5, color="k"))
        for o in res["obstacles"]:
            ax.add_patch(Polygon(o, closed=True, color="0.55"))
        # the shrunk cells (thin outlines; many overlap)
        for c in res["cells"]:
            ax.add_patch(Polygon(c, closed=True, fill=False, lw=0.4, color="0.6", alpha=0.6))
        for j, loop in enumerate(res["loops"]):
            x, g = loop["x"], loop["goals"]
            color = f"C{j % 10}"
            ax.plot(x[:, 0], x[:, 1], "-", lw=1.0, color=color)
            ax.plot(x[0, 0], x[0, 1], "o", ms=4, mfc="none", color=color)
            # the route's waypoints (the last goal is x*)
            ax.plot(g[:-1, 0], g[:-1, 1], "D", ms=3, color=color,
                    label="waypoints" if j == 0 else None)  # fmt: skip
        t = res["target"]
        ax.plot(t[0], t[1], "r*", ms=10, label="x*")
        ax.arrow(t[0], t[1], 0.25 * math.cos(t[2]), 0.25 * math.sin(t[2]), color="r",
                 width=0.01)  # fmt: skip
        ax.set_title(name, fontsize=10)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x1 [m]")
    np.atleast_1d(axes)[0].set_ylabel("x2 [m]")
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"Parking among obstacles: shrunk cells (radius {RADIUS} m, grey), closed "
                 "loops from random starts (circles) with their waypoints", fontsize=11)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=150)


def main(argv: Sequence[str] | None = None, prog: str = "python -m tmpc_studies rooms") -> int:
    """``python -m tmpc_studies rooms [--quick] [--starts N] [--horizon N] [--seed S] --out
    DIR``: run the study and print its table; exit 0 when every run parked without a
    collision, 1 otherwise."""
    from . import cliutil

    p = cliutil.parser(
        prog,
        "Parking among static obstacles: random starts in three maps; writes "
        "DIR/rooms.json and DIR/rooms.png.",
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/rooms"), metavar="DIR", help="output directory"
    )
    p.add_argument("--quick", action="store_true", help="8 starts per map")
    p.add_argument(
        "--starts", type=cliutil.positive_int, default=340, help="starts per map"
    )
    p.add_argument(
        "--horizon", type=cliutil.positive_int, default=1, help="prediction horizon N"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the starts")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    try:
        ns = p.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else 2
    summary = run(ns.out, starts=ns.starts, horizon=ns.horizon, seed=ns.seed, quick=ns.quick,
                  progress=not ns.quiet)  # fmt: skip
    print(format_table(summary))
    ok = summary["reached"] == summary["runs"] and summary["collisions"] == 0
    print(f"{'PASS' if ok else 'FAIL'}; wrote {ns.out / 'rooms.json'}, {ns.out / 'rooms.png'}")
    return 0 if ok else 1
