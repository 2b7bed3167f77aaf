"""Figures 3 and 4 of the paper, from plain arrays.

The functions here take numpy arrays and dicts, never :mod:`tmpc` objects, so
they work (and are tested) without the compiled extension. They draw on a
:class:`matplotlib.figure.Figure` rendered by the Agg canvas and never touch
:mod:`matplotlib.pyplot`, so they change no global backend state and need no
display.

A *trace* is a mapping describing one closed loop (one initial state, one
horizon) with the keys

``case`` : int
    1-based index of the initial state; selects the colour.
``N`` : int
    Prediction horizon; selects the line style (the smallest horizon solid, the
    next dashed, then dotted and dash-dotted).
``predicted_x`` : array of shape (N + 5, 3)
    Optimal prediction at ``k = 0`` (figure 3 (a)).
``x`` : array of shape (K + 1, 3)
    Closed-loop states (figure 3 (b)).
``value`` : array of shape (K + 1,)
    ``V_N(x_k)`` along the loop (figure 4 (a)).
``wheel_speeds`` : array of shape (K, 2)
    ``omega_1, omega_2`` of (2) for the applied inputs (figure 4 (b)).

Each function only reads the keys it needs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon

__all__ = [
    "LINESTYLES",
    "LOG_FLOOR",
    "MIN_GAP",
    "figure3",
    "figure4",
    "horizon_styles",
    "plot_fig3",
    "plot_fig4",
    "robot_triangle",
    "thin_poses",
]

#: Line styles given to the horizons in increasing order (paper: N=1 solid, N=5 dashed).
LINESTYLES: tuple[str, ...] = ("-", "--", ":", "-.")
#: Resolution of the written PNG files.
DPI: int = 150
#: Figure 4 (a2): values of ``V_N`` below this floor are drawn at it (they are the accuracy
#: floor of the converged loops, state errors of 1e-6 and less, not information).
LOG_FLOOR: float = 1e-12
#: Figure 3: a robot within this distance [m] of the previous one drawn is left out.
MIN_GAP: float = 0.12


def _color(case: int) -> str:
    """Colour of a case (matplotlib's default cycle ``C0``, ``C1``, ...)."""
    return f"C{(int(case) - 1) % 10}"


def horizon_styles(horizons: Sequence[int]) -> dict[int, str]:
    """Map horizons to line styles, the smallest first.

    Parameters
    ----------
    horizons : sequence of int
        Horizons present in the traces (duplicates allowed).

    Returns
    -------
    dict
        ``{N: linestyle}``; with ``(1, 5)``: ``{1: "-", 5: "--"}``.
    """
    hs = sorted({int(n) for n in horizons})
    return {n: LINESTYLES[i % len(LINESTYLES)] for i, n in enumerate(hs)}


def robot_triangle(pose: Sequence[float], size: float) -> np.ndarray:
    """Vertices of an isosceles triangle depicting the robot at ``pose``.

    Parameters
    ----------
    pose : sequence of 3 floats
        ``(x1, x2, x3)``: position [m] and heading [rad].
    size : float
        Length of the triangle from the rear edge to the tip [m].

    Returns
    -------
    ndarray of shape (3, 2)
        Tip (pointing along the heading), rear left, rear right. The position is
        at 40 % of the length from the rear edge.
    """
    p = np.asarray(pose, dtype=float)
    fwd = np.array([np.cos(p[2]), np.sin(p[2])])
    left = np.array([-fwd[1], fwd[0]])
    c = p[:2]
    return np.array(
        [
            c + 0.6 * size * fwd,
            c - 0.4 * size * fwd + 0.35 * size * left,
            c - 0.4 * size * fwd - 0.35 * size * left,
        ]
    )


def thin_poses(poses: np.ndarray, min_gap: float) -> np.ndarray:
    """Indices of the poses to draw: the first, then each one at least ``min_gap`` away.

    A pose is kept when its position is at least ``min_gap`` [m] from the last pose kept
    (Euclidean distance of ``(x1, x2)``), so a robot turning on the spot, or standing at the
    target, is drawn once instead of piled up.

    Parameters
    ----------
    poses : ndarray of shape (n, 3)
        Poses in drawing order.
    min_gap : float
        Smallest distance between drawn robots [m]; 0 keeps every pose.

    Returns
    -------
    ndarray of int
        Increasing indices into ``poses``, starting with 0 (empty for no poses).

    Raises
    ------
    ValueError
        If ``min_gap`` is negative or not finite.
    """
    if not (np.isfinite(min_gap) and min_gap >= 0):
        raise ValueError(f"min_gap must be finite and >= 0, got {min_gap}")
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    keep: list[int] = []
    for i in range(p.shape[0]):
        if not keep or np.hypot(*(p[i, :2] - p[keep[-1], :2])) >= min_gap:
            keep.append(i)
    return np.array(keep, dtype=int)


def _array(trace: Mapping[str, Any], key: str, ncols: int | None) -> np.ndarray:
    """Read ``trace[key]`` as a float array with ``ncols`` columns (1-D if None)."""
    if key not in trace:
        raise ValueError(
            f"trace of case {trace.get('case')} N={trace.get('N')} lacks {key!r}"
        )
    a = np.asarray(trace[key], dtype=float)
    ok = a.ndim == 1 if ncols is None else (a.ndim == 2 and a.shape[1] == ncols)
    if not ok or a.shape[0] == 0:
        want = "(n,)" if ncols is None else f"(n, {ncols})"
        raise ValueError(
            f"trace[{key!r}] must have shape {want} with n >= 1, got {a.shape}"
        )
    return a


def _check_traces(traces: Sequence[Mapping[str, Any]]) -> None:
    """Reject an empty list and traces without ``case``/``N``."""
    if len(traces) == 0:
        raise ValueError("no traces to plot")
    for t in traces:
        if "case" not in t or "N" not in t:
            raise ValueError("every trace needs the keys 'case' and 'N'")


def _label(case: int, case_labels: Mapping[int, str] | None) -> str:
    """Legend label of a case."""
    if case_labels and case in case_labels:
        return case_labels[case]
    return f"case {case}"


def _draw_robot(
    ax: Axes,
    pose: np.ndarray,
    size: float,
    color: str,
    filled: bool,
    zorder: float = 3,
    radius: float = 0.0,
) -> None:
    """Draw the robot triangle at ``pose``: filled, or hollow with a coloured edge; with
    ``radius > 0`` also its footprint disk (translucent)."""
    if radius > 0:
        ax.add_patch(
            Circle(
                (float(pose[0]), float(pose[1])),
                radius,
                facecolor=color,
                edgecolor=color,
                alpha=0.15,
                linewidth=0.6,
                zorder=zorder - 0.5,
            )
        )
    ax.add_patch(
        Polygon(
            robot_triangle(pose, size),
            closed=True,
            facecolor=color if filled else "white",
            edgecolor=color,
            linewidth=0.8,
            alpha=0.85,
            zorder=zorder,
        )
    )


def _draw_scene(
    ax: Axes, workspace: np.ndarray, target: np.ndarray, size: float
) -> None:
    """Draw the workspace polygon and the target pose, fix limits and aspect."""
    closed = np.vstack([workspace, workspace[:1]])
    ax.plot(closed[:, 0], closed[:, 1], color="black", linewidth=1.2, zorder=1)
    ax.add_patch(
        Polygon(
            robot_triangle(target, 1.6 * size),
            closed=True,
            facecolor="none",
            edgecolor="black",
            linewidth=1.2,
            zorder=4,
        )
    )
    ax.plot(target[0], target[1], marker="*", color="black", markersize=11, zorder=5)
    lo, hi = workspace.min(axis=0), workspace.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x_1$ [m]")
    ax.set_ylabel(r"$x_2$ [m]")
    ax.grid(True, linewidth=0.3, alpha=0.5)


def _legend_handles(
    cases: Sequence[int],
    styles: Mapping[int, str],
    case_labels: Mapping[int, str] | None,
    robots: bool = False,
) -> list[Line2D]:
    """Legend entries: one colour per case, one line style per horizon; with ``robots``, the
    horizon entries show the robot (filled for the smallest horizon, hollow otherwise) and
    the target pose gets its black outline."""
    handles = [
        Line2D([], [], color=_color(c), linewidth=2.0, label=_label(c, case_labels))
        for c in cases
    ]
    first = min(styles) if styles else None
    for n, ls in styles.items():
        if robots:
            filled = n == first
            handles.append(
                Line2D(
                    [],
                    [],
                    color="black",
                    linestyle=ls,
                    linewidth=1.4,
                    marker=">",
                    markersize=8,
                    markerfacecolor="0.35" if filled else "white",
                    markeredgecolor="0.35",
                    label=f"N = {n}: {'solid' if ls == '-' else 'dashed' if ls == '--' else 'dotted'}"
                    f" line, robot {'filled' if filled else 'hollow'}",
                )
            )
        else:
            handles.append(
                Line2D([], [], color="black", linestyle=ls, linewidth=1.4, label=f"N = {n}")
            )
    handles.append(
        Line2D(
            [],
            [],
            color="black",
            marker=">" if robots else "*",
            markerfacecolor="none",
            linestyle="none",
            markersize=10,
            label="target pose x* (black outline, star)" if robots else "target x*",
        )
    )
    return handles


def plot_fig3(
    path: str | Path, traces: Sequence[Mapping[str, Any]], **kwargs: Any
) -> Path:
    """Write figure 3 (:func:`figure3`) to the PNG file ``path``; return ``path``."""
    out = Path(path)
    figure3(traces, **kwargs).savefig(out, dpi=DPI)
    return out


def plot_fig4(
    path: str | Path, traces: Sequence[Mapping[str, Any]], **kwargs: Any
) -> Path:
    """Write figure 4 (:func:`figure4`) to the PNG file ``path``; return ``path``."""
    out = Path(path)
    figure4(traces, **kwargs).savefig(out, dpi=DPI)
    return out


def figure3(
    traces: Sequence[Mapping[str, Any]],
    *,
    workspace: np.ndarray,
    target: Sequence[float],
    robot_every: int = 10,
    robot_size: float = 0.16,
    case_labels: Mapping[int, str] | None = None,
    min_gap: float = MIN_GAP,
    footprint_radius: float = 0.0,
) -> Figure:
    """Figure 3: (a) predicted trajectories at ``k = 0``, (b) closed loops.

    In (a) the robot is drawn at every state of the prediction (``N + 4`` steps
    after the initial state); in (b) every ``robot_every`` steps. In both, a robot
    within ``min_gap`` of the previous one drawn of its trace is left out
    (:func:`thin_poses`: where the robot turns on the spot or stands at the target).
    Colours tell the cases apart, line styles the horizons (the smallest solid, the
    next dashed); the robot is drawn filled for the smallest horizon and hollow
    otherwise, the target pose as a black outline with a star. The legend says so.

    Parameters
    ----------
    traces : sequence of mapping
        Traces with the keys ``case``, ``N``, ``predicted_x`` and ``x`` (see the
        module docstring).
    workspace : ndarray of shape (n, 2)
        Vertices of the workspace polygon ``C`` in order.
    target : sequence of 3 floats
        Target pose ``x*``.
    robot_every : int, default 10
        Robot drawing interval in (b), in steps.
    robot_size : float, default 0.16
        Drawn robot length [m].
    case_labels : mapping, optional
        ``{case: label}`` for the legend.
    min_gap : float, default 0.12
        Smallest distance [m] between drawn robots of one trace; 0 draws them all.
    footprint_radius : float, default 0
        With ``> 0``, each drawn robot also gets its footprint disk of this radius [m]
        (``tmpc.Robot(..., radius=...)``).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas; :func:`plot_fig3` writes it).

    Raises
    ------
    ValueError
        On missing keys, wrongly shaped arrays, or a negative ``min_gap`` or
        ``footprint_radius``.
    """
    _check_traces(traces)
    if not (np.isfinite(footprint_radius) and footprint_radius >= 0):
        raise ValueError(f"footprint_radius must be finite and >= 0, got {footprint_radius}")
    ws = np.asarray(workspace, dtype=float)
    if ws.ndim != 2 or ws.shape[1] != 2 or ws.shape[0] < 3:
        raise ValueError(
            f"workspace must have shape (n, 2) with n >= 3, got {ws.shape}"
        )
    tgt = np.asarray(target, dtype=float)
    if tgt.shape != (3,):
        raise ValueError(f"target must have shape (3,), got {tgt.shape}")
    if robot_every < 1:
        raise ValueError(f"robot_every must be >= 1, got {robot_every}")
    styles = horizon_styles([t["N"] for t in traces])
    first = min(styles)

    fig = Figure(figsize=(12.0, 7.4), layout="constrained")
    ax_a, ax_b = fig.subplots(1, 2)
    for ax in (ax_a, ax_b):
        _draw_scene(ax, ws, tgt, robot_size)
    for t in traces:
        case, n = int(t["case"]), int(t["N"])
        color, ls, filled = _color(case), styles[n], n == first
        pred = _array(t, "predicted_x", 3)
        ax_a.plot(
            pred[:, 0], pred[:, 1], color=color, linestyle=ls, linewidth=1.5, zorder=2
        )
        for pose in pred[thin_poses(pred, min_gap)]:
            _draw_robot(ax_a, pose, robot_size, color, filled, radius=footprint_radius)
        x = _array(t, "x", 3)
        ax_b.plot(x[:, 0], x[:, 1], color=color, linestyle=ls, linewidth=1.5, zorder=2)
        sampled = x[::robot_every]
        for pose in sampled[thin_poses(sampled, min_gap)]:
            _draw_robot(ax_b, pose, robot_size, color, filled, radius=footprint_radius)
    gap = f", none within {min_gap:g} m of the previous" if min_gap > 0 else ""
    ax_a.set_title(f"(a) predicted trajectories at k = 0\n(robot at every step{gap})")
    ax_b.set_title(
        f"(b) closed-loop trajectories\n(robot every {robot_every} steps{gap})"
    )
    cases = sorted({int(t["case"]) for t in traces})
    handles = _legend_handles(cases, styles, case_labels, robots=True)
    if footprint_radius > 0:
        handles.append(
            Line2D(
                [],
                [],
                color="0.35",
                marker="o",
                markersize=11,
                alpha=0.3,
                linestyle="none",
                label=f"footprint disk, radius {footprint_radius:g} m",
            )
        )
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=3,
        frameon=False,
    )
    return fig


def figure4(
    traces: Sequence[Mapping[str, Any]],
    *,
    omega_max: float,
    case_labels: Mapping[int, str] | None = None,
    log_floor: float = LOG_FLOOR,
) -> Figure:
    """Figure 4: (a) ``V_N`` along the closed loops, (b) wheel speeds.

    (a) has two panels, (a1) linear and (a2) logarithmic ``V_N(x_k)``; in (a2)
    values below ``log_floor`` (zero included) are drawn at the floor, which the
    panel's title and a grey line state. Colours tell the cases apart, line styles
    the horizons. (b) has one panel per case (rows) and horizon (columns) with
    ``omega_1`` solid and ``omega_2`` dotted in rad/s, drawn as the
    piecewise-constant signals they are, and the limits ``+-omega_max``.

    Parameters
    ----------
    traces : sequence of mapping
        Traces with the keys ``case``, ``N``, ``value`` and ``wheel_speeds``
        (see the module docstring).
    omega_max : float
        Wheel speed bound [rad/s], drawn as limit lines.
    case_labels : mapping, optional
        ``{case: label}`` for legends and panel titles.
    log_floor : float, default 1e-12
        Floor of the log panel (> 0).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas; :func:`plot_fig4` writes it).

    Raises
    ------
    ValueError
        On missing keys, wrongly shaped arrays, or two traces with the same case
        and horizon.
    """
    _check_traces(traces)
    if not omega_max > 0:
        raise ValueError(f"omega_max must be positive, got {omega_max}")
    if not (np.isfinite(log_floor) and log_floor > 0):
        raise ValueError(f"log_floor must be finite and positive, got {log_floor}")
    styles = horizon_styles([t["N"] for t in traces])
    cases = sorted({int(t["case"]) for t in traces})
    hs = sorted(styles)
    grid: dict[tuple[int, int], Mapping[str, Any]] = {}
    for t in traces:
        key = (int(t["case"]), int(t["N"]))
        if key in grid:
            raise ValueError(f"two traces for case {key[0]} and N = {key[1]}")
        grid[key] = t

    fig = Figure(figsize=(12.0, 3.4 + 2.0 * len(cases)), layout="constrained")
    outer = fig.add_gridspec(2, 1, height_ratios=[1.5, 1.0 * len(cases)])
    top = outer[0].subgridspec(1, 2)
    ax_lin = fig.add_subplot(top[0, 0])
    ax_log = fig.add_subplot(top[0, 1])
    for t in traces:
        case, n = int(t["case"]), int(t["N"])
        v = _array(t, "value", None)
        k = np.arange(v.size)
        kw: dict[str, Any] = {
            "color": _color(case),
            "linestyle": styles[n],
            "linewidth": 1.5,
        }
        ax_lin.plot(k, v, **kw)
        ax_log.plot(k, np.where(np.isfinite(v), np.maximum(v, log_floor), np.nan), **kw)
    ax_log.set_yscale("log")
    ax_log.axhline(log_floor, color="0.5", linewidth=0.8, linestyle=":")
    ax_log.set_ylim(bottom=0.3 * log_floor)
    ax_lin.set_title(r"(a1) optimal value $V_N(x_k)$")
    ax_log.set_title(
        rf"(a2) $V_N(x_k)$, log scale; values below {log_floor:.0e} drawn at {log_floor:.0e}"
    )
    for ax in (ax_lin, ax_log):
        ax.set_xlabel("k")
        ax.set_ylabel(r"$V_N(x_k)$")
        ax.grid(True, linewidth=0.3, alpha=0.5)
    ax_lin.legend(handles=_legend_handles(cases, styles, case_labels)[:-1], fontsize=8)

    bottom = outer[1].subgridspec(len(cases), len(hs))
    first_ax: Axes | None = None
    w_peak = 0.0  # widen the shared y-range if a run exceeds the limit lines
    for i, case in enumerate(cases):
        for j, n in enumerate(hs):
            ax = fig.add_subplot(bottom[i, j], sharex=first_ax, sharey=first_ax)
            first_ax = first_ax or ax
            ax.axhline(omega_max, color="0.4", linewidth=0.9, linestyle="--")
            ax.axhline(-omega_max, color="0.4", linewidth=0.9, linestyle="--")
            ax.set_title(f"(b) {_label(case, case_labels)}, N = {n}", fontsize=9)
            ax.grid(True, linewidth=0.3, alpha=0.5)
            if j == 0:
                ax.set_ylabel(r"$\omega_{1,2}$ [rad/s]")
            if i == len(cases) - 1:
                ax.set_xlabel("k")
            t = grid.get((case, n))
            if t is None:
                ax.text(
                    0.5, 0.5, "no run", ha="center", va="center", transform=ax.transAxes
                )
                continue
            w = _array(t, "wheel_speeds", 2)
            w_peak = max(w_peak, float(np.nanmax(np.abs(w), initial=0.0)))
            edges = np.arange(w.shape[0] + 1)
            color = _color(case)
            ax.stairs(
                w[:, 0], edges, color=color, linestyle="-", linewidth=1.4, baseline=None
            )
            ax.stairs(
                w[:, 1], edges, color=color, linestyle=":", linewidth=1.8, baseline=None
            )
    if first_ax is not None:
        lim = max(1.2 * omega_max, 1.05 * w_peak)
        first_ax.set_ylim(-lim, lim)
        fig.legend(
            handles=[
                Line2D([], [], color="black", linestyle="-", label=r"$\omega_1$"),
                Line2D(
                    [],
                    [],
                    color="black",
                    linestyle=":",
                    linewidth=1.8,
                    label=r"$\omega_2$",
                ),
                Line2D(
                    [], [], color="0.4", linestyle="--", label=r"$\pm\omega_{\max}$"
                ),
            ],
            ncol=3,
            loc="outside lower center",
            frameon=False,
        )
    return fig
