"""Animated closed loops: the workspace, the robot, its plan at every step, the target.

``python -m tmpc_studies animate --out FILE.gif [--setup paper|pentagon] [--x0 X1 X2 X3 ...]
[--horizons 1 5] [--steps K] [--radius R] [--every S] [--fps F] [--dpi D] [--no-plans] [--quick]
[--quiet]`` runs closed
loops (:func:`tmpc.simulate`) and writes them with :func:`animate`, one panel per horizon, one
colour per start; ``python -m tmpc_studies paper --animate`` writes the same for the six loops
of Section VI.

**What a frame shows** (step ``k``): the workspace C, the target pose x* (black outline and
star), for every loop the path driven so far (solid), the robot at ``x_k`` (a triangle pointing
along the heading; a circle of the footprint radius when the robot has one, ``radius > 0``), and
the plan at step ``k`` (dashed, a dot per predicted state ``x_{k|k} ... x_{k+N+4|k}``).

**The plan at step k.** :func:`plans_along` replays the loop on a copy of the controller and
reads :attr:`tmpc.Controller.plan` after every step: the plan the controller applied at ``x_k``
(an SQP result or its certified candidate), whose first input is the applied ``u_k`` (the
largest difference is returned and reported by ``paper --animate``: 0 for loops of
:func:`tmpc.simulate`). A loop given without ``plans`` shows its ``predicted_x`` at ``k = 0``
only.

Writers: GIF by matplotlib's :class:`~matplotlib.animation.PillowWriter` (Pillow is a dependency
of matplotlib), MP4 by :class:`~matplotlib.animation.FFMpegWriter` only if ``ffmpeg`` is
installed. Size: a GIF frame of the default 2-panel figure (800 x 440 pixels at 100 dpi) takes
about 10 kB, so the 61 frames of ``paper --animate`` stay below 1 MB.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tmpc_studies import cliutil
from tmpc_studies.cliutil import Progress

__all__ = ["Progress", "animate", "build_parser", "footprint_radius", "main", "plans_along"]

#: Default frames per second, dots per inch and panel size [inch] of :func:`animate`.
FPS: int = 6
DPI: int = 100
PANEL_INCHES: tuple[float, float] = (4.0, 4.4)


def footprint_radius(robot: Any) -> float:
    """The robot's footprint radius [m], 0 for a point robot or a core without footprints.

    Reads ``robot.radius`` if the attribute exists (``tmpc.Robot(..., radius=...)``), else 0.

    Parameters
    ----------
    robot : tmpc.Robot or None
        The robot.

    Returns
    -------
    float
        ``>= 0``; non-finite or negative values count as 0.
    """
    r = float(getattr(robot, "radius", 0.0) or 0.0) if robot is not None else 0.0
    return r if math.isfinite(r) and r > 0.0 else 0.0


def plans_along(ctrl: Any, x: Any, u: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """The controller's own plan at every closed-loop state.

    The loop is replayed on a copy of ``ctrl`` (``copy.copy``: the same arguments and settings,
    a cold warm start; ``ctrl`` itself is left alone): :meth:`step` at ``x_0, x_1, ...`` and
    :attr:`Controller.plan` after each step, the plan the controller applied there (an SQP
    result or its certified candidate). For a loop of :func:`tmpc.simulate` the replay is the
    same computation, so the first input of every plan is the applied ``u_k``.

    Parameters
    ----------
    ctrl : tmpc.Controller
        The controller of the loop.
    x : array of shape (K + 1, 3)
        Closed-loop states ``x_0 ... x_K``.
    u : array of shape (K, 2), optional
        Applied inputs, to compare with the plans' first inputs.

    Returns
    -------
    plans : ndarray of shape (K + 1, N + 5, 3)
        ``plans[k]`` = the states predicted at step ``k``; NaN from a step that raised on.
    mismatch : ndarray of shape (K,)
        ``max |u_{0|k} - u_k|`` (empty if ``u`` is None; NaN where no plan).
    """
    import copy

    xs = np.asarray(x, dtype=float).reshape(-1, 3)
    m = int(ctrl.horizon) + 5
    plans = np.full((xs.shape[0], m, 3), np.nan)
    us = None if u is None else np.asarray(u, dtype=float).reshape(-1, 2)
    mismatch = np.full(0 if us is None else us.shape[0], np.nan)
    replay = copy.copy(ctrl)
    replay.reset()
    for k, xk in enumerate(xs):
        try:
            uk = np.asarray(replay.step(xk), dtype=float)
        except (ValueError, RuntimeError):  # tmpc.TmpcError / tmpc.SolverError
            break
        plan = replay.plan
        if plan is None:
            break
        plans[k] = np.asarray(plan[1], dtype=float)
        if us is not None and k < us.shape[0]:
            mismatch[k] = float(np.max(np.abs(uk - us[k])))
    return plans, mismatch


def _body(pose: np.ndarray, size: float) -> np.ndarray:
    """Triangle of the robot body at ``pose`` (tip along the heading)."""
    from tmpc_studies.plots import robot_triangle

    return robot_triangle(pose, size)


def _loop_dict(loop: Any, i: int) -> dict[str, Any]:
    """Normalize one closed loop: a mapping or an object with ``x`` (and ``predicted_x``)."""
    get = loop.get if isinstance(loop, Mapping) else (lambda k, d=None: getattr(loop, k, d))
    if get("x") is None:
        raise ValueError(f"closed_loops[{i}] has no states 'x'")
    x = np.asarray(get("x"), dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 1 or not np.all(np.isfinite(x)):
        raise ValueError(
            f"closed_loops[{i}]: x must be a finite array of shape (K + 1, 3), got {x.shape}"
        )
    plans = get("plans")
    if plans is not None:
        plans = np.asarray(plans, dtype=float)
        if plans.ndim != 3 or plans.shape[0] != x.shape[0] or plans.shape[2] != 3:
            raise ValueError(
                f"closed_loops[{i}]: plans must have shape (K + 1, M, 3) with K + 1 = "
                f"{x.shape[0]}, got {plans.shape}"
            )
    pred = get("predicted_x")
    if plans is None and pred is not None:
        pred = np.asarray(pred, dtype=float).reshape(-1, 3)
        plans = np.full((x.shape[0], pred.shape[0], 3), np.nan)
        plans[0] = pred
    return {
        "x": x,
        "plans": plans,
        "panel": str(get("panel", "") or ""),
        "color": get("color") or f"C{i % 10}",
        "label": get("label"),
    }


def animate(
    closed_loops: Sequence[Any],
    workspace: Any,
    path: str | Path,
    *,
    target: Sequence[float] | None = None,
    robot: Any = None,
    dt: float | None = None,
    steps: int | None = None,
    every: int = 1,
    fps: int = FPS,
    dpi: int = DPI,
    panel_inches: tuple[float, float] = PANEL_INCHES,
    robot_size: float | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Write an animated GIF (or MP4) of closed loops.

    Parameters
    ----------
    closed_loops : sequence
        One entry per loop: a :class:`tmpc.ClosedLoop` or a mapping with ``x`` (shape
        ``(K + 1, 3)``) and optionally ``plans`` (shape ``(K + 1, M, 3)``, the plan at every
        step, e.g. from :func:`plans_along`), ``predicted_x`` (the plan at ``k = 0`` only),
        ``panel`` (loops with the same panel name share a panel; default one panel),
        ``color`` and ``label``.
    workspace : tmpc.Workspace or array of shape (n, 2)
        The workspace C (its ``vertices``).
    path : str or Path
        Output file, ``.gif`` or ``.mp4`` (MP4 needs ``ffmpeg``).
    target : sequence of 3 floats, optional
        x*, drawn as a black outline.
    robot : tmpc.Robot, optional
        For the footprint: a circle of ``robot.radius`` when that is > 0
        (:func:`footprint_radius`), and the default drawn size.
    dt : float, optional
        Sampling period [s], for the time in the frame title.
    steps : int, optional
        Last step shown; default the longest loop's ``K``.
    every : int, default 1
        Show every ``every``-th step: the frames are the steps ``0, every, 2 every, ...,
        <= steps``, so there are ``steps // every + 1`` of them.
    fps : int, default 6
        Frames per second.
    dpi : int, default 100
        Dots per inch; the image is ``(panels * panel_inches[0] * dpi, panel_inches[1] * dpi)``
        pixels (rounded down).
    panel_inches : (float, float), default (4.0, 4.4)
        Size of one panel [inch].
    robot_size : float, optional
        Length of the drawn robot body [m]; default 4 % of the workspace's extent, at least
        1.6 track widths.
    progress : bool, default False
        A counter line on stderr.

    Returns
    -------
    dict
        ``path`` (str), ``frames``, ``width``, ``height`` (pixels), ``fps``, ``bytes``,
        ``footprint_radius``.

    Raises
    ------
    ValueError
        On an empty list, wrongly shaped arrays, ``every``, ``fps`` or ``dpi`` below 1, a
        ``steps`` below 0, or an unknown suffix of ``path`` (or ``.mp4`` without ffmpeg).
    """
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon

    loops = [_loop_dict(lp, i) for i, lp in enumerate(closed_loops)]
    if not loops:
        raise ValueError("closed_loops is empty: nothing to animate")
    for name, v in (("every", every), ("fps", fps), ("dpi", dpi)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix == ".gif":
        writer: Any = animation.PillowWriter(fps=int(fps))
    elif suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(f"path {str(out)!r}: MP4 needs ffmpeg, which is not installed; write a .gif")
        writer = animation.FFMpegWriter(fps=int(fps))
    else:
        raise ValueError(f"path {str(out)!r}: expected a .gif or .mp4 file name")
    verts = np.asarray(getattr(workspace, "vertices", workspace), dtype=float)
    if verts.ndim != 2 or verts.shape[1] != 2 or verts.shape[0] < 3:
        raise ValueError(f"workspace must have vertices of shape (n, 2), n >= 3, got {verts.shape}")
    tgt = None if target is None else np.asarray(target, dtype=float).reshape(3)
    k_max = max(lp["x"].shape[0] - 1 for lp in loops)
    last = k_max if steps is None else int(steps)
    if last < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    ks = list(range(0, last + 1, int(every)))

    radius = footprint_radius(robot)
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    span = float(np.max(hi - lo))
    if robot_size is None:
        b = float(getattr(robot, "track_width", 0.0) or 0.0)
        robot_size = max(0.04 * span, 1.6 * b)

    panels: list[str] = []
    for lp in loops:
        if lp["panel"] not in panels:
            panels.append(lp["panel"])
    w_in, h_in = panel_inches
    fig = Figure(figsize=(w_in * len(panels), h_in), dpi=int(dpi))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    fig.subplots_adjust(left=0.09 / len(panels) + 0.03, right=0.98, bottom=0.2, top=0.86, wspace=0.18)
    pad = 0.06 * span
    closed = np.vstack([verts, verts[:1]])
    for ax, name in zip(axes, panels):
        ax.plot(closed[:, 0], closed[:, 1], color="black", linewidth=1.0)
        if tgt is not None:
            ax.add_patch(
                Polygon(_body(tgt, 1.3 * robot_size), closed=True, facecolor="none",
                        edgecolor="black", linewidth=1.0, zorder=4)
            )
            ax.plot(tgt[0], tgt[1], marker="*", color="black", markersize=7, zorder=5)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(r"$x_1$ [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.3, alpha=0.5)
    axes[0].set_ylabel(r"$x_2$ [m]", fontsize=8)

    artists = []
    for lp in loops:
        ax = axes[panels.index(lp["panel"])]
        c = lp["color"]
        trail, = ax.plot([], [], color=c, linewidth=1.3, zorder=2)
        plan, = ax.plot([], [], color=c, linestyle="--", linewidth=1.0, marker="o",
                        markersize=2.2, alpha=0.85, zorder=2)
        body = Polygon(_body(lp["x"][0], robot_size), closed=True, facecolor=c,
                       edgecolor="black", linewidth=0.5, zorder=3)
        ax.add_patch(body)
        disk = None
        if radius > 0:
            disk = Circle(tuple(lp["x"][0, :2]), radius, facecolor=c, edgecolor=c,
                          alpha=0.25, linewidth=0.8, zorder=2.5)
            ax.add_patch(disk)
        artists.append((lp, trail, plan, body, disk))

    handles = [
        Line2D([], [], color=lp["color"], linewidth=2.0, label=lp["label"])
        for lp in loops
        if lp["label"] and lp["panel"] == panels[0]
    ]
    handles += [
        Line2D([], [], color="0.3", linewidth=1.3, label="path so far"),
        Line2D([], [], color="0.3", linestyle="--", marker="o", markersize=2.2,
               label="plan at step k (OCP (18) from x_k)"),
        Line2D([], [], color="black", marker="*", linestyle="none", label="target x*"),
    ]
    if radius > 0:
        handles.append(Line2D([], [], color="0.3", marker="o", linestyle="none", alpha=0.4,
                              markersize=8, label=f"footprint, radius {radius:g} m"))
    ncol = min(len(handles), 3 if len(panels) > 1 else 2)
    rows = -(-len(handles) // ncol)
    # room under the axes: tick labels and x-label (0.5 inch), then the legend's rows
    fig.subplots_adjust(bottom=min(0.45, (0.55 + 0.15 * rows) / h_in))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    title = fig.suptitle("", fontsize=10)

    out.parent.mkdir(parents=True, exist_ok=True)
    bar = Progress("animate: frames", len(ks), enabled=progress)
    with writer.saving(fig, str(out), dpi=int(dpi)):
        for k in ks:
            for lp, trail, plan, body, disk in artists:
                x = lp["x"]
                j = min(k, x.shape[0] - 1)
                trail.set_data(x[: j + 1, 0], x[: j + 1, 1])
                body.set_xy(_body(x[j], robot_size))
                if disk is not None:
                    disk.set_center((float(x[j, 0]), float(x[j, 1])))
                p = lp["plans"]
                if p is not None and j == k and np.all(np.isfinite(p[j])):
                    plan.set_data(p[j][:, 0], p[j][:, 1])
                else:
                    plan.set_data([], [])
            t = f", t = {k * dt:.1f} s" if dt else ""
            title.set_text(f"closed loop, step k = {k}{t}")
            writer.grab_frame()
            bar.update()
    width, height = (int(v) for v in fig.canvas.get_width_height())
    return {
        "path": str(out),
        "frames": len(ks),
        "width": width,
        "height": height,
        "fps": int(fps),
        "bytes": out.stat().st_size,
        "footprint_radius": radius,
    }


# --- command line ---------------------------------------------------------------------------

#: Default starts of the ``pentagon`` setup (inside its C, headings into three directions).
PENTAGON_STARTS: tuple[tuple[float, float, float], ...] = (
    (-2.5, 0.0, 0.0),
    (0.5, -0.7, math.pi),
    (-1.0, 1.5, -0.5 * math.pi),
)


def build_parser(prog: str = "python -m tmpc_studies animate") -> Any:
    """Parser of ``animate``."""
    p = cliutil.parser(
        prog,
        "Run closed loops and write them as an animated GIF (or MP4, if ffmpeg is installed): "
        "the workspace, the robot (and its footprint if it has one), the plan at every step "
        "(a cold solve of OCP (18) from every closed-loop state), the target. One panel per "
        "horizon, one colour per start. Takes about 1 s per 20 cold solves plus 0.1 s per frame.",
    )
    p.add_argument("--out", type=Path, default=Path("out/animation.gif"), metavar="FILE",
                   help="output file, .gif or .mp4")
    p.add_argument("--setup", choices=("paper", "pentagon"), default="paper",
                   help="tmpc.setup: Section VI, or the pentagon of the peers bench")
    p.add_argument("--x0", nargs=3, type=float, action="append", metavar=("X1", "X2", "X3"),
                   help="a start [m, m, rad], repeatable (default: the setup's three starts: "
                   "(26) for paper)")
    cliutil.add_list_argument(p, "--horizons", item=cliutil.positive_int, metavar="N",
                              help="prediction horizons (default 1 5; --quick: 1)")
    p.add_argument("--steps", type=cliutil.positive_int, default=None, metavar="K",
                   help="closed-loop steps (default 60; --quick: 12)")
    p.add_argument("--every", type=cliutil.positive_int, default=1, metavar="S",
                   help="one frame every S steps")
    p.add_argument("--fps", type=cliutil.positive_int, default=FPS, help="frames per second")
    p.add_argument("--dpi", type=cliutil.positive_int, default=DPI,
                   help="dots per inch (a panel is 4.0 x 4.4 inches)")
    p.add_argument("--radius", type=float, default=0.0, metavar="R",
                   help="footprint radius [m] of the robot (tmpc.Robot(..., radius=R)); the "
                   "controller keeps the disk inside C, the frames draw it")
    p.add_argument("--no-plans", action="store_true",
                   help="draw the plan at k = 0 only (no cold solve per step)")
    p.add_argument("--quick", action="store_true",
                   help="N = 1 and 12 steps (unless --horizons/--steps are given), 40 dpi")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def _robot(wheel_diameter: float, track_width: float, omega_max: float, radius: float) -> Any:
    """``tmpc.Robot``, with the footprint ``radius`` when it is not 0."""
    import tmpc

    if radius == 0.0:
        return tmpc.Robot(wheel_diameter, track_width, omega_max)
    return tmpc.Robot(wheel_diameter, track_width, omega_max, radius=radius)


def _controller(setup: str, horizon: int, radius: float = 0.0) -> Any:
    """The controller of ``setup`` (``tmpc.setup``) at ``horizon``, for a robot of footprint
    ``radius``."""
    import tmpc
    from tmpc_studies import paper

    if setup == "paper":
        return paper.controller(horizon, robot=_robot(**paper.ROBOT, radius=radius))
    s = tmpc.setup(setup)
    return tmpc.Controller(
        _robot(s["wheel_diameter"], s["track_width"], s["omega_max"], radius),
        tmpc.Workspace.polygon(np.asarray(s["vertices"], dtype=float)),
        target=np.asarray(s["target"], dtype=float), dt=s["dt"], horizon=horizon,
        eta=s["eta"], Q=np.asarray(s["Q"]), R=np.asarray(s["R"]), beta=s["beta"],
    )


def main(argv: Sequence[str] | None = None, prog: str = "python -m tmpc_studies animate") -> int:
    """Run ``animate``; return the exit code (0 written, 1 failed, 2 usage error)."""
    import tmpc
    from tmpc_studies import paper

    p = build_parser(prog)
    try:
        ns = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    horizons = ns.horizons or ([1] if ns.quick else [1, 5])
    steps = ns.steps if ns.steps is not None else (12 if ns.quick else 60)
    dpi = 40 if ns.quick and ns.dpi == DPI else ns.dpi
    if ns.x0:
        starts = [tuple(v) for v in ns.x0]
    else:
        starts = [tuple(v) for v in paper.INITIAL_STATES] if ns.setup == "paper" else list(PENTAGON_STARTS)
    progress = not ns.quiet
    try:
        loops = []
        bar = Progress("animate: loops", len(starts) * len(horizons), enabled=progress)
        for n in horizons:
            ctrl = _controller(ns.setup, n, ns.radius)
            for i, x0 in enumerate(starts):
                cl = tmpc.simulate(ctrl, np.asarray(x0, dtype=float), steps=steps)
                item: dict[str, Any] = {
                    "x": np.asarray(cl.x), "panel": f"N = {n}", "color": f"C{i % 10}",
                    "label": f"x0 = ({x0[0]:g}, {x0[1]:g}, {x0[2]:.3g})",
                    "predicted_x": np.asarray(cl.predicted_x),
                }
                if not ns.no_plans:
                    item["plans"], mm = plans_along(ctrl, cl.x, cl.u)
                    item["mismatch"] = float(np.nanmax(mm, initial=0.0))
                loops.append(item)
                bar.update(note=f"N = {n}, start {i + 1}")
        ctrl = _controller(ns.setup, horizons[0], ns.radius)
        rep = animate(
            loops, ctrl.workspace, ns.out, target=ctrl.target, robot=ctrl.robot, dt=ctrl.dt,
            every=ns.every, fps=ns.fps, dpi=dpi, progress=progress,
        )
    except (ValueError, RuntimeError, TypeError) as exc:  # TypeError: a core without radius
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    mism = [lp["mismatch"] for lp in loops if "mismatch" in lp]
    note = f"; plans' first inputs within {max(mism):.1e} of the applied ones" if mism else ""
    disk = f", footprint radius {rep['footprint_radius']:g} m" if rep["footprint_radius"] else ""
    print(
        f"wrote {rep['path']}: {rep['frames']} frames, {rep['width']} x {rep['height']} px, "
        f"{rep['bytes'] / 1e6:.2f} MB{disk}{note}"
    )
    return 0
