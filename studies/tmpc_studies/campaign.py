"""Randomized closed-loop campaigns, faults and disturbances.

``python -m tmpc_studies campaign --out DIR [--starts 1000] [--seed 0] [--setups paper wide hexagon]
[--horizons 1 3 5] [--steps 80] [--workers N] [--scheduler ADDRESS] [--quick] [--faults]
[--edges [--polygons P] [--families F ...]] [--check] [--quiet]``

The terminal gets a summary of at most 100 columns (:func:`format_summary`); the full tables
are in ``DIR/campaign.md`` (and ``DIR/edges.md``), everything in the JSON files.

For every setup of :data:`SETUPS` and every horizon ``N``, the closed loop (20) is run from
``--starts`` random initial states in X∩E: positions uniform in the workspace C (rejection
sampling in its bounding box), headings uniform in ``[x3* - pi, x3* + pi]``. The starts depend
only on ``--seed`` and the setup's name (the same starts for every ``N``; the first ``k`` starts
of a larger campaign are the starts of a smaller one). Each run reports

* whether it converged (``||x_K - x*|| <= 1e-3``, the heading difference wrapped to
  ``(-pi, pi]``) and the step from which the error stays below ``1e-3``;
* the largest continuous-time constraint violation (C, E, U, D), checked at 65 points of every
  sampling period, independently of the core with numpy, exactly as ``ClosedLoop.max_violation``;
* the steps where the value decrease (25) failed (margin ``< -1e-9 max(1, V_N(x_k))``);
* the fallbacks, the step paths and SQP statuses (``Controller.last_step``) and step times.

The work is cut into items of a few starts of one (setup, N, case); an item is a pure function
of its fields, so results do not depend on where, in which order or in how many processes the
items run. Items run on a local :class:`concurrent.futures.ProcessPoolExecutor` (all cores by
default; every worker builds its own controllers) or, given ``--scheduler ADDRESS`` or a
``distributed.Client``, on a Dask cluster (``client.map`` / ``client.gather``). Records are
sorted by (setup, N, case, start) before aggregation. Everything but the wall times is identical
between a local and a Dask run (:func:`deterministic`).

**Faults and disturbances** (``--faults``, :data:`FAULT_CASES`) run on the first
``--fault-starts`` starts: the SQP capped at one iteration, a 1 µs time budget, forced QP
failures (every QP, or every third QP of a solve, reported as failed; all with the exact model,
so (25) is still checked; the first also with beta = 1.01 q/r, where Theorem 6 guarantees (25)), wheel-speed errors of ±5 % (the commanded ``u`` is
turned into wheel speeds by (2), each scaled by ``1 ± 0.05``, sign pattern by start index, and
back), a one-step actuation delay (plain, and compensated by giving the controller
``f(x_k, u_(k-1))``), and additive Gaussian measurement noise of several levels
(the same standard deviation in metres on x1, x2 and in radians on x3). For each case the
report gives the commanded inputs' largest load of U and D (never above 1), whether the
controller raised for a measured state in X∩E (never), and the neighbourhood of x* reached:
the largest error over the last 20 steps.

**A disturbance that pushes the state out of X.** The controller is defined on X∩E (headings
outside E are brought back by Remark 3): ``Controller.step`` raises ``TmpcError`` naming ``x``
for a position outside C by more than 1e-9 m, and that is by design, the controller never
extrapolates outside its domain. The campaign, acting as the robot's state estimator, projects
such a measurement onto C (the nearest point of the polygon; the heading is kept) before
calling the controller, and counts the event (``clipped_steps``, ``max_clip`` in metres). The
simulated robot itself is not clipped: how far its true continuous-time path leaves C is
reported as ``plant_max_outside``. Any exception the controller raises for a measured state in
X∩E is recorded in ``errors`` (the goal, and what the tests check, is none).

**Edges study** (``--edges [--starts K] [--polygons P] [--families F,...]``, run
instead of the random campaign, :func:`run_edges`): targets ON an edge or AT a vertex of C,
where the old campaign never put one (:func:`edge_targets`): the four edges and four corners
of the box C = [-2, 2]^2 with headings into the walls, along them, inward and oblique (the
issue's (0.5, 2, 1) and (2, 2, pi/4) among them), targets exactly at a vertex and exactly on
an edge (a convex combination of two vertices) of seeded random convex polygons with 3-8
vertices, and controls 1e-9 to 1e-5 m inside. Starts (:func:`edge_start`) on an edge, at a
vertex or inside. Every start runs the undisturbed loop with the paper's beta = 10 < q/r and
with beta = 1.01 q/r, and a loop per measurement disturbance of size 1e-10 ... 1e-5
(:data:`EDGE_LEVELS`; pushed outward through the nearest wall, or in a random direction).
Measurements outside C by at most the controller's state tolerance (1e-6) are given to the
controller as they are: accepting them is part of the test; only further out does the
campaign project them onto C. Per run: ``stuck`` (the controller raised; every exception
counted with its message), the path the robot drives outside C beyond its bound (dense numpy
check), the controller's own arc outside C, inadmissible inputs, (25) at undisturbed loops
split by beta < q/r and beta >= q/r, and convergence. Sizes: ``len(targets) * len(horizons) *
K * 8`` loops (default 90 targets, N = 1, 3, 5, K = 5: 10,800 loops, 10,080 with a boundary
target). Writes ``edges.json`` and ``edges.md``; ``--check`` exits 1 unless no run was stuck,
nothing left C beyond its bound, every input was admissible and (25) held wherever
beta >= q/r. Forward compatible: the controller gets ``state_tolerance=1e-6`` where the core
takes it, and ``StepInfo.projection`` is read with ``getattr``.

Python API: :func:`run_campaign`, :func:`run_faults`, :func:`write_report`,
:func:`plot_starts`, :func:`sample_starts`, :func:`closed_loop`, :func:`run_edges`,
:func:`edge_loop`, :func:`write_edges_report`, :func:`main`.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import multiprocessing
import os
import sys
import threading
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tmpc_studies import cliutil
from tmpc_studies import paper as _paper

__all__ = [
    "CONVERGENCE_TOL",
    "DECREASE_REL_TOL",
    "DENSE_SAMPLES",
    "EDGE_CASES",
    "EDGE_FAMILIES",
    "EDGE_LEVELS",
    "FAULT_CASES",
    "NOMINAL",
    "QUICK_EDGE_TARGETS",
    "SETUPS",
    "STATE_TOLERANCE",
    "SUMMARY_WIDTH",
    "TAIL_STEPS",
    "VIOLATION_TOL",
    "Case",
    "EdgeCase",
    "EdgeItem",
    "EdgeTarget",
    "Setup",
    "WorkItem",
    "closed_loop",
    "deterministic",
    "disturbance",
    "edge_items",
    "edge_loop",
    "edge_mode",
    "edge_start",
    "edge_targets",
    "edges_ok",
    "format_edges_markdown",
    "format_summary",
    "main",
    "plot_starts",
    "random_polygon",
    "run_campaign",
    "run_edge_item",
    "run_edges",
    "run_faults",
    "run_item",
    "sample_starts",
    "summarize",
    "summarize_edges",
    "work_items",
    "write_edges_report",
    "write_report",
]

#: ``||x - x*||`` (heading difference wrapped to (-pi, pi]) below which a run has converged
#: (the paper experiment's tolerance).
CONVERGENCE_TOL: float = _paper.CONVERGENCE_TOL
#: (25) fails at step k if its margin is ``< -DECREASE_REL_TOL * max(1, V_N(x_k))`` (as in the
#: paper experiment).
DECREASE_REL_TOL: float = _paper.DECREASE_REL_TOL
#: A continuous-time violation above this (the core's ``SET_TOL``) counts as a violation.
VIOLATION_TOL: float = 1e-9
#: Sub-intervals per sampling period of the dense continuous-time check (65 points).
DENSE_SAMPLES: int = 64
#: The neighbourhood of x* reached is the largest error over this many final steps.
TAIL_STEPS: int = 20
#: Starts per work item (``--quick``: 2).
CHUNK: int = 20


# --- setups ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Setup:
    """One campaign setup: robot, convex workspace (vertices), target and OCP parameters.

    Attributes
    ----------
    name : str
        Key in :data:`SETUPS`.
    description : str
        One line for the report.
    wheel_diameter, track_width, omega_max : float
        Robot parameters ``d`` [m], ``b`` [m], ``omega_max`` [rad/s].
    vertices : tuple of (x, y)
        Vertices of the workspace C, counter-clockwise.
    target : (x1, x2, x3)
        Target ``x*``.
    dt, eta, beta : float
        Sampling period, ``eta`` of D (11), terminal weight.
    Q, R : tuple of tuples
        Weights of the stage cost (8).
    seed_key : str, optional
        The name the random starts and noise are seeded with (default ``name``). The hexagon
        was called ``pentagon`` when the recorded results were run; its seed key keeps the
        same starts.
    """

    name: str
    description: str
    wheel_diameter: float
    track_width: float
    omega_max: float
    vertices: tuple[tuple[float, float], ...]
    target: tuple[float, float, float]
    dt: float
    eta: float
    Q: tuple[tuple[float, ...], ...]
    R: tuple[tuple[float, ...], ...]
    beta: float
    seed_key: str | None = None

    def robot(self) -> Any:
        """Build the :class:`tmpc.Robot`."""
        import tmpc

        return tmpc.Robot(
            wheel_diameter=self.wheel_diameter,
            track_width=self.track_width,
            omega_max=self.omega_max,
        )

    def workspace(self) -> Any:
        """Build the :class:`tmpc.Workspace`."""
        import tmpc

        return tmpc.Workspace.polygon(np.array(self.vertices))

    def controller(self, horizon: int, **settings: Any) -> Any:
        """Build a :class:`tmpc.Controller` with horizon ``N`` and optional settings keywords."""
        import tmpc

        return tmpc.Controller(
            self.robot(),
            self.workspace(),
            target=np.array(self.target),
            dt=self.dt,
            horizon=int(horizon),
            eta=self.eta,
            Q=np.array(self.Q),
            R=np.array(self.R),
            beta=self.beta,
            **settings,
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        d = asdict(self)
        d["vertices"] = [list(v) for v in self.vertices]
        d["target"] = list(self.target)
        d["Q"] = [list(r) for r in self.Q]
        d["R"] = [list(r) for r in self.R]
        return d


def _diag(*v: float) -> tuple[tuple[float, ...], ...]:
    return tuple(
        tuple(float(v[i]) if i == j else 0.0 for j in range(len(v)))
        for i in range(len(v))
    )


def _hexagon() -> tuple[tuple[float, float], ...]:
    ang = (0.0, 1.1, 2.3, 3.3, 4.4, 5.4)
    rad = (2.0, 1.8, 2.2, 1.9, 2.1, 1.7)
    return tuple((r * math.cos(a), r * math.sin(a)) for a, r in zip(ang, rad))


#: The campaign setups: Section VI; another robot and dt in a non-square rectangle with the
#: target 0.15 m from an edge; a general convex hexagon with the target 0.033 m from an edge and
#: an oblique target heading. (The hexagon is not the pentagon of ``tmpc.setup("pentagon")``,
#: the peers' second setup.)
SETUPS: dict[str, Setup] = {
    "paper": Setup(
        name="paper",
        description="Section VI: d = b = 0.1 m, omega_max = 5 rad/s, dt = 0.5 s, C = [-2, 2]^2, "
        "x* = (1.5, 1.5, 0), eta = 0.75, Q = diag(1, 1, 0.2), R = diag(1.5, 0.5), beta = 10",
        # the one definition (the Rust core's OcpSpec::paper, through tmpc_studies.paper)
        wheel_diameter=_paper.WHEEL_DIAMETER,
        track_width=_paper.TRACK_WIDTH,
        omega_max=_paper.OMEGA_MAX,
        vertices=tuple((float(x), float(y)) for x, y in _paper._VERTICES),
        target=(float(_paper.TARGET[0]), float(_paper.TARGET[1]), float(_paper.TARGET[2])),
        dt=_paper.DT,
        eta=_paper.ETA,
        Q=tuple(tuple(float(v) for v in row) for row in _paper.Q),
        R=tuple(tuple(float(v) for v in row) for row in _paper.R),
        beta=_paper.BETA,
    ),
    "wide": Setup(
        name="wide",
        description="d = 0.15 m, b = 0.25 m, omega_max = 6 rad/s, dt = 0.4 s, "
        "C = [-2.5, 2.5] x [-1, 1], x* = (2.35, -0.2, pi/2) (0.15 m from the right edge), "
        "eta = 0.6, Q = diag(2, 1, 0.5), R = diag(1, 0.2), beta = 20",
        wheel_diameter=0.15,
        track_width=0.25,
        omega_max=6.0,
        vertices=((-2.5, -1.0), (2.5, -1.0), (2.5, 1.0), (-2.5, 1.0)),
        target=(2.35, -0.2, math.pi / 2),
        dt=0.4,
        eta=0.6,
        Q=_diag(2.0, 1.0, 0.5),
        R=_diag(1.0, 0.2),
        beta=20.0,
    ),
    "hexagon": Setup(
        name="hexagon",
        description="Section VI robot, dt and weights in an irregular convex hexagon "
        "(radii 1.7-2.2 m), x* = (1.0, 1.3, 2.0) (0.033 m from an edge, oblique heading)",
        wheel_diameter=0.1,
        track_width=0.1,
        omega_max=5.0,
        vertices=_hexagon(),
        target=(1.0, 1.3, 2.0),
        dt=0.5,
        eta=0.75,
        Q=_diag(1.0, 1.0, 0.2),
        R=_diag(1.5, 0.5),
        beta=10.0,
        seed_key="pentagon",  # its name in the recorded runs: the same starts
    ),
}


# --- cases (nominal, faults, disturbances) ------------------------------------------------


@dataclass(frozen=True)
class Case:
    """A fault or disturbance applied to a closed loop (all defaults: the nominal loop).

    Attributes
    ----------
    name : str
        Key in the report.
    description : str
        One line for the report.
    max_iterations : int or None
        SQP iteration cap (``Controller(max_iterations=...)``); None: the default.
    time_budget : float or None
        SQP wall-time budget [s] (``Controller(time_budget=...)``); None: none.
    qp_failure_period : int
        Forced QP failures: every ``k``-th QP of a solve is reported as failed
        (``Controller(qp_failure_period=k)``); 0: none.
    wheel_error : float
        Relative wheel-speed error: the robot turns its wheels at ``(1 + s_i e) omega_i`` of the
        commanded ``omega_i`` (2), signs ``s_i`` from the start index (``++, +-, -+, --``).
    noise : float
        Standard deviation of the additive Gaussian measurement noise (m on x1, x2; rad on x3).
    delay : int
        Actuation delay in steps (0 or 1): the robot applies the previous command (0 first).
    compensate : bool
        With ``delay``: the controller is given ``f(x_k, u_{k-1})``, the state at which its
        command will take effect (standard delay compensation), instead of ``x_k``.
    theorem_beta : bool
        Replace the setup's ``beta`` by ``1.01 beta_min`` (``beta_min = q / r`` of (21)), so
        that the condition of Theorem 6 holds.
    """

    name: str
    description: str
    max_iterations: int | None = None
    time_budget: float | None = None
    qp_failure_period: int = 0
    wheel_error: float = 0.0
    noise: float = 0.0
    delay: int = 0
    compensate: bool = False
    theorem_beta: bool = False

    @property
    def exact_model(self) -> bool:
        """Whether the robot follows the model exactly (then (25) is checked)."""
        return self.wheel_error == 0.0 and self.noise == 0.0 and self.delay == 0

    def settings(self) -> dict[str, Any]:
        """Controller keywords of the case."""
        s: dict[str, Any] = {}
        if self.max_iterations is not None:
            s["max_iterations"] = self.max_iterations
        if self.time_budget is not None:
            s["time_budget"] = self.time_budget
        if self.qp_failure_period:
            s["qp_failure_period"] = self.qp_failure_period
        return s


#: The nominal closed loop (20).
NOMINAL = Case("nominal", "exact model, default controller settings")

#: Noise levels (standard deviations) of the noise cases.
NOISE_LEVELS: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 3e-2)

#: Faults and disturbances of the ``--faults`` section.
FAULT_CASES: tuple[Case, ...] = (
    Case(
        "sqp_1_iteration", "SQP capped at 1 iteration (cold and warm)", max_iterations=1
    ),
    Case("time_budget_1us", "SQP wall-time budget of 1 µs per solve", time_budget=1e-6),
    Case("qp_fail_all", "every QP reported as failed (forced)", qp_failure_period=1),
    Case(
        "qp_fail_every_3",
        "every third QP of a solve reported as failed (forced)",
        qp_failure_period=3,
    ),
    Case(
        "sqp_1_iteration_theorem_beta",
        "SQP capped at 1 iteration, beta = 1.01 q/r (Theorem 6 holds)",
        max_iterations=1,
        theorem_beta=True,
    ),
    Case(
        "wheel_5pct",
        "wheel speeds off by ±5 % (sign pattern ++, +-, -+, -- by start)",
        wheel_error=0.05,
    ),
    Case("delay_1", "one-step actuation delay", delay=1),
    Case(
        "delay_1_compensated",
        "one-step actuation delay, the controller given f(x_k, u_(k-1))",
        delay=1,
        compensate=True,
    ),
    *(
        Case(
            f"noise_{s:g}",
            f"additive Gaussian state noise, sigma = {s:g} (m, m, rad)",
            noise=s,
        )
        for s in NOISE_LEVELS
    ),
)

_WHEEL_SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))


def _stable_id(name: str) -> int:
    """A process-independent integer for a name (Python's ``hash`` is salted)."""
    return zlib.crc32(name.encode())


# --- geometry (numpy, independent of the core) --------------------------------------------


class _Geometry:
    """Half-space data of a setup for the numpy checks."""

    def __init__(self, setup: Setup) -> None:
        v = np.array(setup.vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        n = np.column_stack([e[:, 1], -e[:, 0]])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        if np.any(np.einsum("ij,ij->i", n, v.mean(axis=0) - v) > 0):
            raise ValueError(f"setup {setup.name}: vertices must be counter-clockwise")
        self.vertices = v
        self.normals = n
        self.offsets = np.einsum("ij,ij->i", n, v)
        self.target = np.array(setup.target, dtype=float)
        self.dt = setup.dt
        self.u_limit = setup.wheel_diameter * setup.omega_max
        self.b = setup.track_width
        self.turn_limit = setup.eta * math.pi / setup.dt

    def outside(self, p: np.ndarray) -> np.ndarray:
        """Largest constraint value ``max_i a_i . p - b_i`` of points ``p`` (..., 2)."""
        return np.max(p @ self.normals.T - self.offsets, axis=-1)

    def project(self, p: np.ndarray) -> np.ndarray:
        """Nearest point of C to ``p`` (shape (2,))."""
        if self.outside(p) <= 0.0:
            return p
        a = self.vertices
        e = np.roll(a, -1, axis=0) - a
        t = np.clip(
            np.einsum("ij,ij->i", p - a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0
        )
        q = a + t[:, None] * e
        return q[np.argmin(np.linalg.norm(q - p, axis=1))]

    def error(self, x: np.ndarray) -> np.ndarray:
        """``||x - x*||_2`` with the heading difference wrapped to (-pi, pi]; x (..., 3)."""
        d = np.asarray(x, dtype=float) - self.target
        h = np.remainder(d[..., 2] + math.pi, 2.0 * math.pi) - math.pi
        return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2 + h**2)

    def arcs(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Points ``xi(t, x_k, u_k)`` of (6) at ``DENSE_SAMPLES + 1`` times; shape (K, S, 3)."""
        t = np.linspace(0.0, self.dt, DENSE_SAMPLES + 1)[None, :]
        half = 0.5 * t * us[:, 1:2]
        rho = t * us[:, 0:1] * np.sinc(half / math.pi)  # np.sinc(a/pi) = sin(a)/a
        ang = xs[:, 2:3] + half
        return np.stack(
            [
                xs[:, 0:1] + rho * np.cos(ang),
                xs[:, 1:2] + rho * np.sin(ang),
                xs[:, 2:3] + t * us[:, 1:2],
            ],
            axis=-1,
        )

    def dense_violation(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Per step, the largest violation of C, E (along the arc), U and D; shape (K,)."""
        if len(us) == 0:
            return np.zeros(0)
        p = self.arcs(xs, us)
        c = self.outside(p[..., :2]).max(axis=1)
        e = (np.abs(p[..., 2] - self.target[2]) - math.pi).max(axis=1)
        uu = 2.0 * np.abs(us[:, 0]) + self.b * np.abs(us[:, 1]) - self.u_limit
        dd = np.abs(us[:, 1]) - self.turn_limit
        return np.maximum.reduce([np.zeros(len(us)), c, e, uu, dd])

    def loads(self, us: np.ndarray) -> tuple[float, float]:
        """Largest load of U (``(2|u1| + b|u2|) / (d omega_max)``) and of D (``|u2| dt/(eta pi)``)."""
        if len(us) == 0:
            return 0.0, 0.0
        u_load = (2.0 * np.abs(us[:, 0]) + self.b * np.abs(us[:, 1])) / self.u_limit
        d_load = np.abs(us[:, 1]) / self.turn_limit
        return float(np.max(u_load)), float(np.max(d_load))


def sample_starts(setup: Setup, count: int, seed: int = 0) -> np.ndarray:
    """Random starts in X∩E: positions uniform in C, headings uniform in [x3* - pi, x3* + pi].

    Rejection sampling in the bounding box of C, in fixed batches, so the first ``k`` of
    ``count`` starts do not depend on ``count``.

    Parameters
    ----------
    setup : Setup
        The setup.
    count : int
        Number of starts.
    seed : int
        Campaign seed (combined with the setup's name).

    Returns
    -------
    ndarray of shape (count, 3)
    """
    geom = _Geometry(setup)
    rng = np.random.default_rng(
        np.random.SeedSequence([int(seed), _stable_id(setup.seed_key or setup.name)])
    )
    lo, hi = geom.vertices.min(axis=0), geom.vertices.max(axis=0)
    out: list[np.ndarray] = []
    have = 0
    while have < count:
        p = rng.uniform(lo, hi, size=(256, 2))
        h = geom.target[2] + rng.uniform(-math.pi, math.pi, size=256)
        keep = geom.outside(p) < 0.0
        out.append(np.column_stack([p[keep], h[keep]]))
        have += int(keep.sum())
    return np.concatenate(out)[:count] if out else np.zeros((0, 3))


# --- one closed loop ----------------------------------------------------------------------


def _count(d: dict[str, int], key: str) -> None:
    d[key] = d.get(key, 0) + 1


def closed_loop(
    ctrl: Any,
    setup: Setup,
    x0: Sequence[float],
    steps: int,
    case: Case = NOMINAL,
    rng: np.random.Generator | None = None,
    index: int = 0,
) -> dict[str, Any]:
    """Run one closed loop with ``ctrl.step`` and measure it.

    With the nominal case this is ``tmpc.simulate(ctrl, x0, steps)`` (the same states, inputs
    and values), with SQP statuses, (25) and the dense check added.

    Parameters
    ----------
    ctrl : tmpc.Controller
        A controller of ``setup`` (reset first).
    setup : Setup
        Its setup (for the numpy checks).
    x0 : sequence of 3 floats
        Initial state in X∩E.
    steps : int
        Closed-loop steps K.
    case : Case
        Fault or disturbance (the controller settings of ``case`` must already be in ``ctrl``).
    rng : numpy.random.Generator, optional
        Noise source (needed if ``case.noise > 0``).
    index : int
        Start index (selects the wheel-error sign pattern).

    Returns
    -------
    dict
        The run's record (see :func:`summarize` for the keys); ``times`` holds the step times
        [s] and is dropped from the written per-run records.
    """
    import tmpc

    geom = _Geometry(setup)
    robot = ctrl.robot
    dt = ctrl.dt
    ctrl.reset()
    x = np.array(x0, dtype=float)
    states = [x.copy()]
    xs_ctrl: list[np.ndarray] = []  # measured states in the controller's heading frame
    cmds: list[np.ndarray] = []
    values: list[float] = []
    stage: list[float] = []
    paths: dict[str, int] = {}
    statuses: dict[str, int] = {}
    times: list[float] = []
    errors: list[str] = []
    nonfinite = 0
    clipped = 0
    max_clip = 0.0
    plant_out = -math.inf
    u_prev = np.zeros(2)
    scale = None
    if case.wheel_error:
        s = _WHEEL_SIGNS[index % 4]
        scale = np.array([1.0 + s[0] * case.wheel_error, 1.0 + s[1] * case.wheel_error])
    for k in range(steps + 1):
        meas = x.copy()
        if case.noise:
            assert rng is not None, "a noise case needs rng"
            meas = meas + rng.normal(0.0, case.noise, size=3)
        if case.delay and case.compensate:
            # delay compensation: solve from the state the robot will be in when u acts
            meas = np.asarray(tmpc.discretize(meas, u_prev, dt), dtype=float)
        out = float(geom.outside(meas[:2]))
        if out > 0.0:
            # outside X: the estimator clips the measurement onto C (see the module docstring)
            q = geom.project(meas[:2])
            max_clip = max(max_clip, float(np.linalg.norm(q - meas[:2])))
            meas = np.array([q[0], q[1], meas[2]])
            clipped += 1
        try:
            u = np.asarray(ctrl.step(meas), dtype=float)
        except (tmpc.TmpcError, tmpc.SolverError) as exc:
            errors.append(f"k={k}, x={meas.tolist()}: {type(exc).__name__}: {exc}")
            break
        info = ctrl.last_step
        values.append(float(info.value))
        if not np.all(np.isfinite(u)):
            nonfinite += 1
            break
        if k == steps:
            break  # only V_N(x_K) is needed from the last call (as in tmpc.simulate)
        times.append(float(info.solve_time))
        _count(paths, info.path)
        _count(statuses, f"{info.path}:{info.status}")
        xc = np.array([meas[0], meas[1], meas[2] - info.heading_shift])
        xs_ctrl.append(xc)
        cmds.append(u)
        stage.append(float(ctrl.stage_cost(xc, u)))
        applied = u_prev if case.delay else u
        u_prev = u
        if scale is not None:
            applied = robot.input_from_wheel_speeds(robot.wheel_speeds(applied) * scale)
        xn = tmpc.discretize(x, applied, dt)
        if not case.exact_model:
            arc = geom.arcs(x[None, :], np.asarray(applied)[None, :])[0]
            plant_out = max(plant_out, float(geom.outside(arc[:, :2]).max()))
        x = np.asarray(xn, dtype=float)
        states.append(x.copy())
    xs_arr = np.array(xs_ctrl).reshape(-1, 3)
    us = np.array(cmds).reshape(-1, 2)
    viol = geom.dense_violation(xs_arr, us)
    err = geom.error(np.array(states))
    from tmpc_studies.paper import settle_step

    complete = not errors and nonfinite == 0 and len(values) == steps + 1
    settle = settle_step(err, CONVERGENCE_TOL) if complete else None
    u_load, d_load = geom.loads(us)
    rec: dict[str, Any] = {
        "setup": setup.name,
        "horizon": int(ctrl.horizon),
        "case": case.name,
        "index": int(index),
        "x0": [float(v) for v in x0],
        "completed": complete,
        "converged": bool(complete and err[-1] <= CONVERGENCE_TOL),
        "steps": settle,
        "final_error": float(err[-1]),
        "neighbourhood": float(err[-min(TAIL_STEPS, len(err)) :].max()),
        "max_violation": float(viol.max()) if len(viol) else 0.0,
        "violating_steps": int(np.sum(viol > VIOLATION_TOL)),
        "max_input_load": u_load,
        "max_turn_load": d_load,
        "nonfinite_inputs": nonfinite,
        "fallbacks": paths.get("fallback", 0),
        "paths": paths,
        "statuses": statuses,
        "errors": errors,
        "clipped_steps": clipped,
        "max_clip": max_clip,
        "plant_max_outside": None if case.exact_model else max(0.0, plant_out),
        "times": times,
    }
    if case.exact_model and complete:
        v = np.array(values)
        margin = v[:-1] - np.array(stage) - v[1:]
        rel = margin / np.maximum(1.0, v[:-1])
        rec["decrease_failures"] = int(
            np.sum(~(margin >= -DECREASE_REL_TOL * np.maximum(1.0, v[:-1])))
        )
        rec["min_rel_margin"] = float(rel.min()) if len(rel) else 0.0
        rec["value0"] = float(v[0])
    else:
        rec["decrease_failures"] = None
        rec["min_rel_margin"] = None
        rec["value0"] = float(values[0]) if values else None
    return rec


# --- work items ----------------------------------------------------------------------------


@dataclass(frozen=True)
class WorkItem:
    """A few closed loops of one (setup, horizon, case): a pure function of its fields."""

    setup: str
    horizon: int
    case: Case
    indices: tuple[int, ...]
    starts: tuple[tuple[float, float, float], ...]
    steps: int
    seed: int

    @property
    def runs(self) -> int:
        """Number of closed loops."""
        return len(self.indices)


#: Controllers of this thread (Dask threads share the process).
_local = threading.local()


def _controller(setup: Setup, horizon: int, case: Case) -> Any:
    cache: dict[tuple[Any, ...], Any] = getattr(_local, "ctrls", None) or {}
    _local.ctrls = cache
    key = (
        setup,
        horizon,
        case.max_iterations,
        case.time_budget,
        case.qp_failure_period,
        case.theorem_beta,
    )
    if key not in cache:
        s = setup
        if case.theorem_beta:
            s = replace(
                setup, beta=1.01 * setup.controller(horizon).constants()["beta_min"]
            )
        cache[key] = s.controller(horizon, **case.settings())
    return cache[key]


def run_item(item: WorkItem) -> list[dict[str, Any]]:
    """Run the closed loops of a work item (in any process or thread).

    Noise is drawn from a generator seeded by (seed, setup, N, case, start index), so a run's
    result does not depend on the item it is in.
    """
    setup = SETUPS[item.setup]
    ctrl = _controller(setup, item.horizon, item.case)
    out = []
    for i, x0 in zip(item.indices, item.starts):
        rng = np.random.default_rng(
            np.random.SeedSequence(
                [
                    item.seed,
                    _stable_id(setup.seed_key or setup.name),
                    item.horizon,
                    _stable_id(item.case.name),
                    i,
                ]
            )
        )
        out.append(closed_loop(ctrl, setup, x0, item.steps, item.case, rng, i))
    return out


def _triple(v: Sequence[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def work_items(
    setups: Sequence[str],
    horizons: Sequence[int],
    starts: int,
    seed: int,
    steps: int,
    cases: Sequence[Case] = (NOMINAL,),
    chunk: int = CHUNK,
) -> list[WorkItem]:
    """All work items of a campaign (deterministic order)."""
    items = []
    for name in setups:
        x0s = sample_starts(SETUPS[name], starts, seed)
        for n in horizons:
            for case in cases:
                for a in range(0, starts, chunk):
                    idx = tuple(range(a, min(a + chunk, starts)))
                    items.append(
                        WorkItem(
                            name,
                            int(n),
                            case,
                            idx,
                            tuple(_triple(x0s[i]) for i in idx),
                            int(steps),
                            int(seed),
                        )
                    )
    return items


def _progress(label: str, enabled: bool) -> Callable[[int, int, int, int], None]:
    t0 = time.perf_counter()
    last = [-math.inf]

    def report(done: int, total: int, runs: int, total_runs: int) -> None:
        now = time.perf_counter()
        if not enabled or (now - last[0] < 2.0 and done < total):
            return
        last[0] = now
        el = now - t0
        eta = el / runs * (total_runs - runs) if runs else math.nan
        print(
            f"{label}: {done}/{total} items, {runs}/{total_runs} runs, "
            f"{el:6.0f} s elapsed, ~{eta:.0f} s left",
            file=sys.stderr,
            flush=True,
        )

    return report


def _execute(
    items: Sequence[Any],
    workers: int | None,
    client: Any,
    progress: bool,
    label: str,
    fn: Callable[[Any], list[dict[str, Any]]] = run_item,
) -> list[dict[str, Any]]:
    """Run ``fn`` on the items locally or with Dask; return all records (in item order).

    ``fn`` is :func:`run_item` for :class:`WorkItem` s and :func:`run_edge_item` for
    :class:`EdgeItem` s; every item has a ``runs`` attribute (closed loops, for progress).
    """
    total_runs = sum(it.runs for it in items)
    report = _progress(label, progress)
    results: list[list[dict[str, Any]]]
    done = runs = 0
    if client is not None:
        from distributed import as_completed

        futures = client.map(fn, list(items), pure=False)
        for fut in as_completed(futures):
            done += 1
            runs += len(fut.result())
            report(done, len(items), runs, total_runs)
        results = client.gather(futures)
    elif workers == 1:
        results = []
        for it in items:
            results.append(fn(it))
            done += 1
            runs += it.runs
            report(done, len(items), runs, total_runs)
    else:
        n = workers or os.cpu_count() or 1
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
            futs = {pool.submit(fn, it): k for k, it in enumerate(items)}
            slots: list[list[dict[str, Any]] | None] = [None] * len(items)
            for f in cf.as_completed(futs):
                slots[futs[f]] = f.result()
                done += 1
                runs += items[futs[f]].runs
                report(done, len(items), runs, total_runs)
        results = [s for s in slots if s is not None]
    return [r for rs in results for r in rs]


def _sort_key(
    names: Sequence[str], cases: Sequence[str]
) -> Callable[[dict[str, Any]], tuple]:
    return lambda r: (
        names.index(r["setup"]),
        r["horizon"],
        cases.index(r["case"]),
        r["index"],
    )


# --- aggregation ---------------------------------------------------------------------------


def _pct(t: np.ndarray, q: float) -> float | None:
    return float(np.percentile(t, q) * 1e6) if t.size else None


def summarize(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate run records per (setup, horizon, case); order-independent.

    Keys of each row: ``setup``, ``horizon``, ``case``, ``runs``, ``converged``,
    ``converged_fraction``, ``steps_median``, ``steps_max`` (over converged runs),
    ``final_error_max``, ``max_violation``, ``violating_runs``, ``decrease_failures`` (steps),
    ``decrease_failure_runs``, ``min_rel_margin``, ``fallbacks``, ``steps_total``, ``paths``,
    ``statuses`` (``"path:status"`` counts), ``max_input_load``, ``max_turn_load``,
    ``nonfinite_inputs``, ``errors``, ``clipped_steps``, ``max_clip``, ``plant_max_outside``,
    ``neighbourhood`` (median, p90, max), ``step_time_us`` (``cold`` p50/max, ``warm``
    p50/p90/p99/max), ``unconverged`` (start indices).
    """
    groups: dict[tuple[str, int, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["setup"], r["horizon"], r["case"]), []).append(r)
    rows = []
    for (setup, n, case), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["index"])
        conv = [r for r in rs if r["converged"]]
        steps = np.array([r["steps"] for r in conv], dtype=float)
        cold = np.array([r["times"][0] for r in rs if r.get("times")], dtype=float)
        warm = np.concatenate(
            [np.asarray(r["times"][1:], dtype=float) for r in rs if r.get("times")]
            or [np.zeros(0)]
        )
        paths: dict[str, int] = {}
        statuses: dict[str, int] = {}
        for r in rs:
            for k, v in r["paths"].items():
                paths[k] = paths.get(k, 0) + v
            for k, v in r["statuses"].items():
                statuses[k] = statuses.get(k, 0) + v
        dec = [r["decrease_failures"] for r in rs if r["decrease_failures"] is not None]
        margins = [r["min_rel_margin"] for r in rs if r["min_rel_margin"] is not None]
        nb = np.array([r["neighbourhood"] for r in rs], dtype=float)
        plant = [
            r["plant_max_outside"] for r in rs if r["plant_max_outside"] is not None
        ]
        rows.append(
            {
                "setup": setup,
                "horizon": n,
                "case": case,
                "runs": len(rs),
                "converged": len(conv),
                "converged_fraction": len(conv) / len(rs),
                "steps_median": float(np.median(steps)) if steps.size else None,
                "steps_max": int(steps.max()) if steps.size else None,
                "final_error_max": max(r["final_error"] for r in rs),
                "max_violation": max(r["max_violation"] for r in rs),
                "violating_runs": sum(1 for r in rs if r["violating_steps"] > 0),
                "decrease_failures": sum(dec) if dec else None,
                "decrease_failure_runs": sum(1 for d in dec if d > 0) if dec else None,
                "min_rel_margin": min(margins) if margins else None,
                "fallbacks": sum(r["fallbacks"] for r in rs),
                "steps_total": sum(sum(r["paths"].values()) for r in rs),
                "paths": dict(sorted(paths.items())),
                "statuses": dict(sorted(statuses.items())),
                "max_input_load": max(r["max_input_load"] for r in rs),
                "max_turn_load": max(r["max_turn_load"] for r in rs),
                "nonfinite_inputs": sum(r["nonfinite_inputs"] for r in rs),
                "errors": sum(len(r["errors"]) for r in rs),
                "error_messages": [e for r in rs for e in r["errors"]][:10],
                "clipped_steps": sum(r["clipped_steps"] for r in rs),
                "max_clip": max(r["max_clip"] for r in rs),
                "plant_max_outside": max(plant) if plant else None,
                "neighbourhood": {
                    "median": float(np.median(nb)),
                    "p90": float(np.percentile(nb, 90)),
                    "max": float(nb.max()),
                },
                "step_time_us": {
                    "cold": {"p50": _pct(cold, 50), "max": _pct(cold, 100)},
                    "warm": {
                        "p50": _pct(warm, 50),
                        "p90": _pct(warm, 90),
                        "p99": _pct(warm, 99),
                        "max": _pct(warm, 100),
                    },
                },
                "unconverged": [r["index"] for r in rs if not r["converged"]],
            }
        )
    return rows


def deterministic(obj: Any) -> Any:
    """``obj`` (a report, rows or records) without its wall-time fields.

    Everything else is a pure function of the work items, identical between local and Dask runs
    (except the ``time_budget`` fault case, whose path depends on the clock).
    """
    drop = {"times", "step_time_us", "elapsed_s", "engine", "workers"}
    if isinstance(obj, Mapping):
        return {k: deterministic(v) for k, v in obj.items() if k not in drop}
    if isinstance(obj, (list, tuple)):
        return [deterministic(v) for v in obj]
    return obj


def _setup_info(name: str) -> dict[str, Any]:
    import tmpc

    s = SETUPS[name]
    d = s.as_dict()
    k = tmpc.constants(
        s.robot(), s.workspace(), np.array(s.target), np.array(s.Q), np.array(s.R)
    )
    d["constants"] = {key: float(v) for key, v in k.items()}  # type: ignore[arg-type]
    d["beta_satisfies_theorem"] = bool(s.beta >= k["beta_min"])
    return d


def _client(client: Any, scheduler: str | None) -> tuple[Any, bool]:
    if client is not None or scheduler is None:
        return client, False
    from distributed import Client

    return Client(scheduler), True


def _check_args(
    setups: Sequence[str], horizons: Sequence[int], starts: int, steps: int
) -> None:
    unknown = [s for s in setups if s not in SETUPS]
    if unknown:
        raise ValueError(f"unknown setup(s) {unknown}; known: {sorted(SETUPS)}")
    if not setups:
        raise ValueError("need at least one setup")
    if not horizons or any(int(n) < 1 for n in horizons):
        raise ValueError(f"horizons must be >= 1, got {list(horizons)}")
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")


def run_campaign(
    setups: Sequence[str] = tuple(SETUPS),
    horizons: Sequence[int] = (1, 3, 5),
    starts: int = 1000,
    seed: int = 0,
    steps: int = 80,
    workers: int | None = None,
    client: Any = None,
    scheduler: str | None = None,
    progress: bool = True,
    chunk: int = CHUNK,
    cases: Sequence[Case] = (NOMINAL,),
) -> dict[str, Any]:
    """Run a randomized closed-loop campaign.

    Parameters
    ----------
    setups : sequence of str
        Keys of :data:`SETUPS`.
    horizons : sequence of int
        Prediction horizons ``N``.
    starts : int
        Random starts per setup (the same for every ``N``).
    seed : int
        Seed of the starts (and of the noise).
    steps : int
        Closed-loop steps per run.
    workers : int, optional
        Local processes (default: all cores; 1 runs in this process).
    client : distributed.Client, optional
        Run the work items on this Dask client instead.
    scheduler : str, optional
        Address of a Dask scheduler (a client is opened and closed here).
    progress : bool
        Progress lines on stderr.
    chunk : int
        Starts per work item.
    cases : sequence of Case
        Cases to run (default: the nominal loop).

    Returns
    -------
    dict
        ``config``, ``setups`` (parameters and constants (21)), ``results`` (rows of
        :func:`summarize`), ``runs`` (per-run records without step times), ``elapsed_s``,
        ``engine``.
    """
    setups, horizons = list(setups), [int(n) for n in horizons]
    _check_args(setups, horizons, starts, steps)
    t0 = time.perf_counter()
    items = work_items(setups, horizons, starts, seed, steps, cases, chunk)
    cl, owned = _client(client, scheduler)
    try:
        records = _execute(
            items,
            workers,
            cl,
            progress,
            "campaign" if cases == (NOMINAL,) else "faults",
        )
        records.sort(key=_sort_key(setups, [c.name for c in cases]))
        recheck = _recheck_decrease(records, cases, steps, seed, workers, cl, progress)
    finally:
        if owned:
            cl.close()
    rows = summarize(records)
    rows.sort(
        key=lambda r: (
            setups.index(r["setup"]),
            r["horizon"],
            [c.name for c in cases].index(r["case"]),
        )
    )
    return {
        "config": {
            "setups": setups,
            "horizons": horizons,
            "starts": int(starts),
            "seed": int(seed),
            "steps": int(steps),
            "chunk": int(chunk),
            "cases": [asdict(c) for c in cases],
            "convergence_tol": CONVERGENCE_TOL,
            "decrease_rel_tol": DECREASE_REL_TOL,
            "violation_tol": VIOLATION_TOL,
            "dense_samples_per_step": DENSE_SAMPLES + 1,
            "tail_steps": TAIL_STEPS,
        },
        "engine": "dask" if cl is not None else "local",
        "workers": None if cl is not None else (workers or os.cpu_count()),
        "setups": {name: _setup_info(name) for name in setups},
        "results": rows,
        "runs": [{k: v for k, v in r.items() if k != "times"} for r in records],
        "decrease_recheck": recheck,
        "elapsed_s": time.perf_counter() - t0,
    }


def _recheck_decrease(
    records: Sequence[Mapping[str, Any]],
    cases: Sequence[Case],
    steps: int,
    seed: int,
    workers: int | None,
    client: Any,
    progress: bool,
) -> list[dict[str, Any]]:
    """Re-run every exact-model run where (25) failed with ``beta = 1.01 q/r`` (Theorem 6).

    The certified fallback guarantees (25) only when ``beta >= beta_min = q/r`` (or when the
    shifted sequence needs no split of ``u_N``); the setups use the paper's smaller betas.
    """
    by_name = {c.name: c for c in cases}
    failing = [
        r
        for r in records
        if r["decrease_failures"] and not by_name[r["case"]].theorem_beta
    ]
    if not failing:
        return []
    items = []
    for r in failing:
        c = by_name[r["case"]]
        case = replace(c, name=f"{c.name}+theorem_beta", theorem_beta=True)
        items.append(
            WorkItem(
                r["setup"], r["horizon"], case, (r["index"],), (_triple(r["x0"]),),
                steps, seed,
            )
        )  # fmt: skip
    again = _execute(items, workers, client, progress, "recheck (25)")
    out = []
    for r, a in zip(failing, again):
        out.append(
            {
                "setup": r["setup"],
                "horizon": r["horizon"],
                "case": r["case"],
                "index": r["index"],
                "x0": r["x0"],
                "failures": r["decrease_failures"],
                "min_rel_margin": r["min_rel_margin"],
                "theorem_beta_failures": a["decrease_failures"],
                "theorem_beta_min_rel_margin": a["min_rel_margin"],
                "theorem_beta_converged": a["converged"],
            }
        )
    return out


def run_faults(
    setups: Sequence[str] = tuple(SETUPS),
    horizons: Sequence[int] = (1, 3, 5),
    starts: int = 20,
    seed: int = 0,
    steps: int = 80,
    workers: int | None = None,
    client: Any = None,
    scheduler: str | None = None,
    progress: bool = True,
    cases: Sequence[Case] = FAULT_CASES,
    chunk: int = 5,
) -> dict[str, Any]:
    """Run the fault and disturbance cases (:data:`FAULT_CASES`) on the first ``starts`` starts.

    Same parameters and result as :func:`run_campaign`; the result also has
    ``noise_neighbourhood``: per noise level (and per setup and N) the neighbourhood of x*
    reached (median, p90, max of the largest error over the last :data:`TAIL_STEPS` steps).
    """
    rep = run_campaign(
        setups,
        horizons,
        starts,
        seed,
        steps,
        workers,
        client,
        scheduler,
        progress,
        chunk,
        tuple(cases),
    )
    noise = {c.name: c.noise for c in cases if c.noise}
    table = []
    for row in rep["results"]:
        if row["case"] in noise:
            table.append(
                {
                    "noise": noise[row["case"]],
                    "setup": row["setup"],
                    "horizon": row["horizon"],
                    **row["neighbourhood"],
                }
            )
    table.sort(key=lambda r: (r["noise"], list(setups).index(r["setup"]), r["horizon"]))
    rep["noise_neighbourhood"] = table
    return rep


# --- edges study --------------------------------------------------------------------------

#: Sizes of the measurement disturbances of the edges study: the Euclidean norm of the additive
#: offset of (x1 [m], x2 [m], x3 [rad]), around each tolerance of the core.
EDGE_LEVELS: tuple[float, ...] = (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5)
#: A measured state outside C by at most this much is passed to the controller as it is: the
#: controller accepts it and projects it onto X∩E (``Controller(state_tolerance=...)``). Further
#: out, the campaign (acting as the state estimator) projects it onto C first.
STATE_TOLERANCE: float = 1e-6
#: Measurements outside C by up to ``STATE_TOLERANCE + RAW_MARGIN`` are given to the controller
#: as they are, and an exception for one within ``RAW_MARGIN`` of ``STATE_TOLERANCE`` counts
#: as ``borderline``, not as stuck: an outward push of exactly 1e-6 from a point on an edge
#: lands on the tolerance up to rounding (2 + 1e-6 is 1.0000000001e-6 above 2 in floating
#: point), where the core and numpy may also round the constraint value apart.
RAW_MARGIN: float = 1e-12
#: Seeded random convex polygons of the edges study (``--quick``: 1).
EDGE_POLYGONS: int = 10
#: Starts per target and horizon of the edges study (``--quick``: 1).
EDGE_STARTS: int = 5
#: Starts per edges work item (each start runs every case of :data:`EDGE_CASES`).
EDGE_CHUNK: int = 2
#: Controllers kept per worker thread by the edges study (least recently used are dropped).
EDGE_CACHE: int = 6
#: Families of edge targets: on an edge or at a vertex of the box C = [-2, 2]^2 or of a random
#: convex polygon, and controls just inside an edge or a corner of the box.
EDGE_FAMILIES: tuple[str, ...] = (
    "box_edge",
    "box_corner",
    "polygon_vertex",
    "polygon_edge",
    "near_edge",
    "near_corner",
)
#: Targets of ``--edges --quick``: the issue's edge and corner targets, and the first vertex
#: and edge target of the first random polygon.
QUICK_EDGE_TARGETS: tuple[str, ...] = (
    "box_edge:top:oblique",
    "box_corner:ne:diagonal_out",
    "polygon_vertex:p0:t0",
    "polygon_edge:p0:t2",
)
#: Kinds of start: on an edge, at a vertex, uniform in the interior of C.
START_KINDS: tuple[str, ...] = ("edge", "vertex", "interior")

_BOX_VERTICES: tuple[tuple[float, float], ...] = (
    (-2.0, -2.0),
    (2.0, -2.0),
    (2.0, 2.0),
    (-2.0, 2.0),
)


@dataclass(frozen=True)
class EdgeTarget:
    """A target on the boundary of C (or, for the controls, just inside it).

    Attributes
    ----------
    name : str
        Unique name, ``family:where:heading`` (e.g. ``box_edge:top:oblique``).
    family : str
        One of :data:`EDGE_FAMILIES`.
    setup : Setup
        Robot, workspace, target and weights; ``setup.beta`` is the paper's 10 (below q/r).
    heading : str
        Kind of target heading (``into`` the wall, ``along+``/``along-`` it, ``inward``,
        ``oblique``, ``diagonal_out``, ``random``, ...).
    on_boundary : bool
        The target lies exactly on an edge or at a vertex (False for the ``near_*`` controls).
    """

    name: str
    family: str
    setup: Setup
    heading: str
    on_boundary: bool

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready description (without the setup's weights)."""
        return {
            "name": self.name,
            "family": self.family,
            "heading_kind": self.heading,
            "on_boundary": self.on_boundary,
            "target": list(self.setup.target),
            "vertices": [list(v) for v in self.setup.vertices],
        }


@dataclass(frozen=True)
class EdgeCase:
    """One closed loop per start of the edges study.

    Attributes
    ----------
    name : str
        Key in the report.
    theorem_beta : bool
        ``beta = 1.01 q/r`` (Theorem 6 holds) instead of the setup's ``beta = 10`` (below q/r).
    level : float
        Size of the measurement disturbance (0: the undisturbed closed loop (20), where (25) is
        checked). A disturbed loop adds an offset of this Euclidean norm to every measured state:
        along the outward normal of the edge of C nearest to the true position (``outward``), or
        in a uniformly random direction of R^3 (``random``); the mode alternates with the start
        index and the level, see :func:`edge_mode`.
    """

    name: str
    theorem_beta: bool = False
    level: float = 0.0


#: Cases of every start: the undisturbed loop with beta below q/r and with beta = 1.01 q/r,
#: and one disturbed loop (beta below q/r) per level of :data:`EDGE_LEVELS`.
EDGE_CASES: tuple[EdgeCase, ...] = (
    EdgeCase("nominal"),
    EdgeCase("nominal_theorem_beta", theorem_beta=True),
    *(EdgeCase(f"disturbed_{s:g}", level=s) for s in EDGE_LEVELS),
)


def _wrap(a: float) -> float:
    """``a`` reduced to [-pi, pi]."""
    return math.remainder(float(a), 2.0 * math.pi)


def _angle(v: np.ndarray) -> float:
    return math.atan2(float(v[1]), float(v[0]))


def _edge_setup(
    name: str,
    vertices: Sequence[Sequence[float]],
    target: Sequence[float],
) -> Setup:
    base = SETUPS["paper"]
    verts = tuple((float(a), float(b)) for a, b in vertices)
    return replace(
        base,
        name=name,
        description=f"Section VI robot and weights, {len(verts)} vertices, x* = "
        f"({target[0]:.6g}, {target[1]:.6g}, {target[2]:.6g})",
        vertices=verts,
        target=_triple(target),
    )


def random_polygon(seed: int, index: int) -> tuple[tuple[float, float], ...]:
    """A seeded random convex polygon (counter-clockwise), with ``3 + index % 6`` vertices.

    Vertices on a circle of radius 1.6-2.4 m (angular gaps 0.5-1.5 relative, none above
    pi - 0.25), stretched by 0.6-1 along one axis, rotated and shifted by up to 0.3 m; interior
    angles of at least 0.3 rad, edges of at least 0.3 m.
    """
    nv = 3 + index % 6
    rng = np.random.default_rng(
        np.random.SeedSequence([int(seed), _stable_id("edges-polygon"), int(index)])
    )
    while True:
        gaps = rng.uniform(0.5, 1.5, nv)
        gaps *= 2.0 * math.pi / gaps.sum()
        th = rng.uniform(0.0, 2.0 * math.pi) + np.concatenate(
            [[0.0], np.cumsum(gaps[:-1])]
        )
        rad = rng.uniform(1.6, 2.4)
        aspect = rng.uniform(0.6, 1.0)
        phi = rng.uniform(0.0, 2.0 * math.pi)
        shift = rng.uniform(-0.3, 0.3, 2)
        if gaps.max() > math.pi - 0.25:
            continue
        p = rad * np.column_stack([np.cos(th), aspect * np.sin(th)])
        rot = np.array(
            [[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]]
        )
        v = shift + p @ rot.T
        e = np.roll(v, -1, axis=0) - v
        f = np.roll(e, 1, axis=0)  # edge into each vertex
        cross = f[:, 0] * e[:, 1] - f[:, 1] * e[:, 0]
        cosang = -np.einsum("ij,ij->i", f, e) / (
            np.linalg.norm(f, axis=1) * np.linalg.norm(e, axis=1)
        )
        interior = np.arccos(np.clip(cosang, -1.0, 1.0))
        if (
            np.all(cross > 0.0)
            and interior.min() >= 0.3
            and np.linalg.norm(e, axis=1).min() >= 0.3
        ):
            return tuple((float(a), float(b)) for a, b in v)


_EDGE_HEADINGS: tuple[str, ...] = (
    "into",
    "along+",
    "along-",
    "inward",
    "oblique",
    "random",
)
_VERTEX_HEADINGS: tuple[str, ...] = (
    "bisector_out",
    "into_next",
    "along_next",
    "along_prev",
    "inward",
    "random",
)


def _normals(v: np.ndarray) -> np.ndarray:
    e = np.roll(v, -1, axis=0) - v
    n = np.column_stack([e[:, 1], -e[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _edge_heading(kind: str, normal: np.ndarray, rng: np.random.Generator) -> float:
    a = _angle(normal)
    offsets = {"into": 0.0, "along+": 0.5 * math.pi, "along-": -0.5 * math.pi}
    if kind in offsets:
        return _wrap(a + offsets[kind])
    if kind == "inward":
        return _wrap(a + math.pi)
    if kind == "oblique":  # the issue's 1.0 at the top edge, rotated with the edge
        return _wrap(1.0 + (a - 0.5 * math.pi))
    return float(rng.uniform(-math.pi, math.pi))


def _vertex_heading(
    kind: str, v: np.ndarray, j: int, rng: np.random.Generator
) -> float:
    n = _normals(v)
    nv = len(v)
    n_prev, n_next = n[(j - 1) % nv], n[j]
    if kind == "bisector_out":
        return _angle(n_prev + n_next)
    if kind == "into_next":
        return _angle(n_next)
    if kind == "along_next":
        return _angle(v[(j + 1) % nv] - v[j])
    if kind == "along_prev":
        return _angle(v[(j - 1) % nv] - v[j])
    if kind == "inward":
        return _wrap(_angle(n_prev + n_next) + math.pi)
    return float(rng.uniform(-math.pi, math.pi))


def _box_targets() -> list[EdgeTarget]:
    out = []
    verts = _BOX_VERTICES
    edges = (  # (name, point on the edge, outward normal)
        ("top", (0.5, 2.0), (0.0, 1.0)),
        ("right", (2.0, -0.7), (1.0, 0.0)),
        ("bottom", (-1.3, -2.0), (0.0, -1.0)),
        ("left", (-2.0, 0.9), (-1.0, 0.0)),
    )
    rng = np.random.default_rng(0)  # not drawn from: the box has no random headings
    for where, p, nrm in edges:
        for kind in _EDGE_HEADINGS[:-1]:
            h = _edge_heading(kind, np.array(nrm), rng)
            name = f"box_edge:{where}:{kind}"
            out.append(
                EdgeTarget(
                    name, "box_edge", _edge_setup(name, verts, (*p, h)), kind, True
                )
            )
    corners = (  # (name, corner, outward diagonal)
        ("ne", (2.0, 2.0), 0.25 * math.pi),
        ("nw", (-2.0, 2.0), 0.75 * math.pi),
        ("sw", (-2.0, -2.0), -0.75 * math.pi),
        ("se", (2.0, -2.0), -0.25 * math.pi),
    )
    kinds = (  # heading relative to the outward diagonal
        ("diagonal_out", 0.0),
        ("into_wall_a", -0.25 * math.pi),
        ("into_wall_b", 0.25 * math.pi),
        ("along_wall_a", 0.75 * math.pi),
        ("along_wall_b", -0.75 * math.pi),
        ("diagonal_in", math.pi),
    )
    for where, p, d in corners:
        for kind, off in kinds:
            h = _wrap(d + off)
            name = f"box_corner:{where}:{kind}"
            out.append(
                EdgeTarget(
                    name, "box_corner", _edge_setup(name, verts, (*p, h)), kind, True
                )
            )
    return out


def _near_targets() -> list[EdgeTarget]:
    out = []
    for delta in (1e-9, 1e-7, 1e-5):
        name = f"near_edge:top:{delta:g}"
        s = _edge_setup(name, _BOX_VERTICES, (0.5, 2.0 - delta, 1.0))
        out.append(EdgeTarget(name, "near_edge", s, "oblique", False))
        name = f"near_corner:ne:{delta:g}"
        s = _edge_setup(name, _BOX_VERTICES, (2.0 - delta, 2.0 - delta, 0.25 * math.pi))
        out.append(EdgeTarget(name, "near_corner", s, "diagonal_out", False))
    return out


def _polygon_targets(seed: int, count: int) -> list[EdgeTarget]:
    out = []
    for p in range(count):
        verts = random_polygon(seed, p)
        v = np.array(verts)
        nv = len(v)
        n = _normals(v)
        rng = np.random.default_rng(
            np.random.SeedSequence([int(seed), _stable_id("edges-targets"), p])
        )
        for t, j in enumerate(rng.choice(nv, size=2, replace=False)):
            kind = _VERTEX_HEADINGS[(2 * p + t) % len(_VERTEX_HEADINGS)]
            h = _vertex_heading(kind, v, int(j), rng)
            name = f"polygon_vertex:p{p}:t{t}"
            s = _edge_setup(name, verts, (verts[j][0], verts[j][1], h))
            out.append(EdgeTarget(name, "polygon_vertex", s, kind, True))
        for t, i in enumerate(rng.choice(nv, size=2, replace=False), start=2):
            lam = float(rng.uniform(0.1, 0.9))
            a, b = v[i], v[(i + 1) % nv]
            pos = (1.0 - lam) * a + lam * b  # a convex combination of two vertices
            kind = _EDGE_HEADINGS[(2 * p + t) % len(_EDGE_HEADINGS)]
            if kind in ("along+", "along-"):
                h = _wrap(_angle(b - a) + (0.0 if kind == "along+" else math.pi))
            else:
                h = _edge_heading(kind, n[i], rng)
            name = f"polygon_edge:p{p}:t{t}"
            s = _edge_setup(name, verts, (pos[0], pos[1], h))
            out.append(EdgeTarget(name, "polygon_edge", s, kind, True))
    return out


def edge_targets(
    seed: int = 0,
    polygons: int = EDGE_POLYGONS,
    families: Sequence[str] | None = None,
    names: Sequence[str] | None = None,
) -> list[EdgeTarget]:
    """The targets of the edges study (deterministic order).

    * ``box_edge``: C = [-2, 2]^2, a point on each of the four edges (the top one is the issue's
      (0.5, 2)), headings into the wall, along it both ways, inward and oblique (the issue's
      heading 1.0 at the top edge): 20 targets;
    * ``box_corner``: each corner, headings along the outward diagonal (the issue's (2, 2, pi/4)),
      into each wall, along each wall, and along the inward diagonal: 24 targets;
    * ``polygon_vertex`` / ``polygon_edge``: for each of ``polygons`` seeded random convex
      polygons (:func:`random_polygon`, 3-8 vertices), two targets exactly at a vertex and two
      exactly on an edge (a convex combination of two vertices), headings cycling through
      outward / into a wall / along a wall / inward / random;
    * ``near_edge`` / ``near_corner``: controls 1e-9, 1e-7 and 1e-5 m inside the top edge and the
      north-east corner of the box.

    ``families`` and ``names`` select a subset.
    """
    out = _box_targets() + _polygon_targets(seed, polygons) + _near_targets()
    if families is not None:
        unknown = [f for f in families if f not in EDGE_FAMILIES]
        if unknown:
            raise ValueError(f"unknown edge family {unknown}; known: {EDGE_FAMILIES}")
        out = [t for t in out if t.family in families]
    if names is not None:
        out = [t for t in out if t.name in names]
    return out


def edge_start(
    target: EdgeTarget, index: int, seed: int = 0
) -> tuple[tuple[float, float, float], str]:
    """Start ``index`` of a target: ``(x0, kind)``, kind one of :data:`START_KINDS`.

    Kinds cycle (edge, vertex, interior) with an offset by the target's name. Edge starts lie on
    a random edge (a convex combination of its two vertices), vertex starts cycle through the
    vertices (the target's own included), interior starts are uniform in the interior of C.
    Boundary starts face into the wall, along it or a random direction; interior starts a random
    direction. Headings lie in [x3* - pi, x3* + pi]. Start ``i`` depends only on ``(seed,
    target.name, i)``.
    """
    s = target.setup
    v = np.array(s.vertices)
    nv = len(v)
    off = _stable_id(target.name)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), off, int(index)]))
    kind = START_KINDS[(index + off) % len(START_KINDS)]
    n = _normals(v)
    if kind == "edge":
        i = int(rng.integers(nv))
        lam = float(rng.uniform(0.02, 0.98))
        p = (1.0 - lam) * v[i] + lam * v[(i + 1) % nv]
        hk = ("random", "into", "along+", "along-")[int(rng.integers(4))]
        h = _edge_heading(hk, n[i], rng)
    elif kind == "vertex":
        j = (index // len(START_KINDS) + off) % nv
        p = v[j]
        hk = ("random", "bisector_out", "along_next", "along_prev")[
            int(rng.integers(4))
        ]
        h = _vertex_heading(hk, v, j, rng)
    else:
        geom = _Geometry(s)
        lo, hi = v.min(axis=0), v.max(axis=0)
        while True:
            p = rng.uniform(lo, hi)
            if geom.outside(p) < 0.0:
                break
        h = float(rng.uniform(-math.pi, math.pi))
    c = s.target[2]
    return (float(p[0]), float(p[1]), c + _wrap(h - c)), kind


def edge_mode(case: EdgeCase, index: int) -> str:
    """Disturbance mode of a case at start ``index``: ``none``, ``outward`` or ``random``.

    Outward and random alternate with the start index and the level, so every start sees both
    and every level gets both over two starts.
    """
    if not case.level:
        return "none"
    k = EDGE_LEVELS.index(case.level) if case.level in EDGE_LEVELS else 0
    return ("outward", "random")[(index + k) % 2]


def disturbance(
    geom: _Geometry,
    x: np.ndarray,
    level: float,
    mode: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """The additive offset of a measured state (Euclidean norm ``level``), shape (3,).

    ``outward``: along the outward normal of the edge of C with the largest constraint value at
    the true position (through the wall near a boundary target); ``random``: uniform direction
    in R^3 (metres and radians); ``none``: zero.
    """
    if mode == "none" or not level:
        return np.zeros(3)
    if mode == "outward":
        i = int(np.argmax(geom.normals @ x[:2] - geom.offsets))
        return np.array([level * geom.normals[i, 0], level * geom.normals[i, 1], 0.0])
    d = rng.normal(size=3)
    return level * d / np.linalg.norm(d)


@dataclass(frozen=True)
class EdgeItem:
    """A few starts of one (target, horizon), each run with every case: a pure function."""

    target: EdgeTarget
    horizon: int
    indices: tuple[int, ...]
    starts: tuple[tuple[float, float, float], ...]
    start_kinds: tuple[str, ...]
    cases: tuple[EdgeCase, ...]
    steps: int
    seed: int

    @property
    def runs(self) -> int:
        """Number of closed loops."""
        return len(self.indices) * len(self.cases)


_STATE_TOLERANCE_SUPPORTED: list[bool] = []


def _new_controller(setup: Setup, horizon: int) -> Any:
    """``setup.controller(horizon, state_tolerance=STATE_TOLERANCE)`` if the core has it."""
    if not _STATE_TOLERANCE_SUPPORTED or _STATE_TOLERANCE_SUPPORTED[0]:
        try:
            c = setup.controller(horizon, state_tolerance=STATE_TOLERANCE)
        except TypeError as exc:
            if "state_tolerance" not in str(exc):
                raise
            _STATE_TOLERANCE_SUPPORTED[:] = [False]
        else:
            _STATE_TOLERANCE_SUPPORTED[:] = [True]
            return c
    return setup.controller(horizon)


def _beta_min(setup: Setup) -> float:
    import tmpc

    k = tmpc.constants(
        setup.robot(),
        setup.workspace(),
        np.array(setup.target),
        np.array(setup.Q),
        np.array(setup.R),
    )
    return float(k["beta_min"])


def _edge_controller(setup: Setup, horizon: int, theorem_beta: bool) -> Any:
    from collections import OrderedDict

    cache = getattr(_local, "edge_ctrls", None)
    if cache is None:
        cache = OrderedDict()
        _local.edge_ctrls = cache
    key = (setup, horizon, theorem_beta)
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    s = replace(setup, beta=1.01 * _beta_min(setup)) if theorem_beta else setup
    ctrl = _new_controller(s, horizon)
    cache[key] = ctrl
    while len(cache) > EDGE_CACHE:
        cache.popitem(last=False)
    return ctrl


def _distance(geom: _Geometry, p: np.ndarray) -> np.ndarray:
    """Euclidean distance of points ``p`` (K, 2) to C (0 inside)."""
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    a = geom.vertices
    e = np.roll(a, -1, axis=0) - a
    t = np.einsum("kij,ij->ki", p[:, None, :] - a[None], e) / np.einsum(
        "ij,ij->i", e, e
    )
    q = a[None] + np.clip(t, 0.0, 1.0)[..., None] * e[None]
    d = np.linalg.norm(p[:, None, :] - q, axis=-1).min(axis=1)
    return np.where(geom.outside(p) > 0.0, d, 0.0)


def edge_loop(
    ctrl: Any,
    target: EdgeTarget,
    x0: Sequence[float],
    steps: int,
    case: EdgeCase = EDGE_CASES[0],
    rng: np.random.Generator | None = None,
    index: int = 0,
    start_kind: str = "",
) -> dict[str, Any]:
    """Run one closed loop of the edges study with ``ctrl.step`` and measure it.

    The robot follows the exact model from the true state; the controller is given the true
    state plus :func:`disturbance` (none for undisturbed cases). A measurement outside C by at
    most :data:`STATE_TOLERANCE` (plus :data:`RAW_MARGIN`) is passed as it is; further out it
    is projected onto C first (the estimator, as in :func:`closed_loop`). Every exception of
    ``step`` is counted and its message recorded; the run is ``stuck`` unless every exception
    was ``borderline`` (raised for a measurement outside C by the tolerance, to within
    :data:`RAW_MARGIN`). The loop then
    goes on from the measurement projected onto C if that is a different point (a second
    exception ends the loop).

    Checks, all with numpy (independent of the core), at 65 points of every sampling period:

    * ``outside``: the path the robot actually drives, ``xi(t, x_k, u_k)``, may leave C by at
      most 1e-9 m (undisturbed), or by at most ``1e-9 + dist(x_k, C) + |p_k - m_k| +
      sqrt(2) proj_k + |u1| dt |h_k - m3_k|`` (disturbed: the controller's plan starts in C
      from a point that far from the true state; ``p, h`` true position and heading, ``m``
      the raw measurement, ``proj_k`` the core's ``StepInfo.projection`` if it has one);
      ``outside_excess`` is the largest excess over that bound;
    * ``plan``: the first arc of the applied plan from the state the controller was given may
      leave C by at most ``1e-9 + dist(state, C)``;
    * inputs in U and D (to 1e-9 in m/s for U, in rad/s for D, as the core's ``SET_TOL``);
      (25) at undisturbed loops.
    """
    import tmpc
    from tmpc_studies.paper import settle_step

    setup = target.setup
    geom = _Geometry(setup)
    dt = float(ctrl.dt)
    ctrl.reset()
    mode = edge_mode(case, index)
    if mode == "random" and rng is None:
        raise ValueError("a random disturbance needs rng")
    rng = rng if rng is not None else np.random.default_rng(0)
    x = np.array(x0, dtype=float)
    states = [x.copy()]
    true_x: list[np.ndarray] = []
    raw: list[np.ndarray] = []
    given: list[np.ndarray] = []
    cmds: list[np.ndarray] = []
    projs: list[float] = []
    values: list[float] = []
    stage: list[float] = []
    paths: dict[str, int] = {}
    times: list[float] = []
    errors: list[str] = []
    exceptions = 0
    borderline = 0
    nonfinite = 0
    clipped = 0
    max_clip = 0.0
    raw_out = 0.0
    broke = False
    for k in range(steps + 1):
        m = x + disturbance(geom, x, case.level, mode, rng)
        out = float(geom.outside(m[:2]))
        if out > STATE_TOLERANCE + RAW_MARGIN:  # the estimator projects (docstring)
            q = geom.project(m[:2])
            max_clip = max(max_clip, float(np.linalg.norm(q - m[:2])))
            meas = np.array([q[0], q[1], m[2]])
            clipped += 1
        else:
            meas = m.copy()
            raw_out = max(raw_out, out)
        u = None
        for attempt in range(2):
            try:
                u = np.asarray(ctrl.step(meas), dtype=float)
                break
            except Exception as exc:  # noqa: BLE001 - every exception is a finding
                exceptions += 1
                if attempt == 0 and abs(out - STATE_TOLERANCE) <= RAW_MARGIN:
                    borderline += 1
                if len(errors) < 5:
                    errors.append(
                        f"k={k}, x={meas.tolist()}: {type(exc).__name__}: {exc}"
                    )
                q = geom.project(meas[:2])
                if attempt or np.array_equal(q, meas[:2]):
                    break
                meas = np.array([q[0], q[1], meas[2]])
        if u is None:
            broke = True
            break
        info = ctrl.last_step
        values.append(float(info.value))
        if not np.all(np.isfinite(u)):
            nonfinite += 1
            broke = True
            break
        if k == steps:
            break
        times.append(float(info.solve_time))
        _count(paths, info.path)
        xc = np.array([meas[0], meas[1], meas[2] - info.heading_shift])
        stage.append(float(ctrl.stage_cost(xc, u)))
        true_x.append(x.copy())
        raw.append(m)
        given.append(meas)
        cmds.append(u)
        projs.append(float(getattr(info, "projection", 0.0) or 0.0))
        x = np.asarray(tmpc.discretize(x, u, dt), dtype=float)
        states.append(x.copy())
    xs = np.array(true_x).reshape(-1, 3)
    us = np.array(cmds).reshape(-1, 2)
    ms = np.array(raw).reshape(-1, 3)
    gs = np.array(given).reshape(-1, 3)
    pj = np.array(projs, dtype=float)
    if len(us):
        drive = geom.outside(geom.arcs(xs, us)[..., :2]).max(axis=1)
        if case.level:
            allowed = (
                VIOLATION_TOL
                + _distance(geom, xs[:, :2])
                + np.linalg.norm(xs[:, :2] - ms[:, :2], axis=1)
                + math.sqrt(2.0) * pj
                + np.abs(us[:, 0]) * dt * np.abs(xs[:, 2] - ms[:, 2])
            )
        else:
            allowed = np.full(len(us), VIOLATION_TOL)
        excess = drive - allowed
        plan = (
            geom.outside(geom.arcs(gs, us)[..., :2]).max(axis=1)
            - _distance(geom, gs[:, :2])
            - VIOLATION_TOL
        )
    else:
        drive = excess = plan = np.zeros(0)
    err = geom.error(np.array(states))
    complete = not broke and len(values) == steps + 1
    u_load, d_load = geom.loads(us)
    inadmissible = 0
    if len(us):  # SET_TOL in the constraints' units: m/s for U (4), rad/s for D (11)
        uv = 2.0 * np.abs(us[:, 0]) + geom.b * np.abs(us[:, 1]) - geom.u_limit
        dv = np.abs(us[:, 1]) - geom.turn_limit
        inadmissible = int(np.sum((uv > VIOLATION_TOL) | (dv > VIOLATION_TOL)))
    k_ = ctrl.constants()
    rec: dict[str, Any] = {
        "family": target.family,
        "target": target.name,
        "on_boundary": target.on_boundary,
        "horizon": int(ctrl.horizon),
        "case": case.name,
        "level": float(case.level),
        "mode": mode,
        "beta": float(ctrl.beta),
        "beta_min": float(k_["beta_min"]),
        "beta_ok": bool(ctrl.beta >= k_["beta_min"]),
        "index": int(index),
        "start_kind": start_kind,
        "x0": [float(v) for v in x0],
        "exceptions": exceptions,
        "borderline_exceptions": borderline,
        "stuck": exceptions > borderline,
        "errors": errors,
        "completed": complete,
        "converged": bool(complete and err[-1] <= CONVERGENCE_TOL),
        "steps": settle_step(err, CONVERGENCE_TOL) if complete else None,
        "final_error": float(err[-1]),
        "neighbourhood": float(err[-min(TAIL_STEPS, len(err)) :].max()),
        "max_outside": float(max(0.0, drive.max())) if len(drive) else 0.0,
        "outside_excess": float(excess.max()) if len(excess) else None,
        "outside_steps": int(np.sum(excess > 0.0)),
        "plan_excess": float(plan.max()) if len(plan) else None,
        "plan_outside_steps": int(np.sum(plan > 0.0)),
        "max_input_load": u_load,
        "max_turn_load": d_load,
        "inadmissible_steps": inadmissible,
        "nonfinite_inputs": nonfinite,
        "fallbacks": paths.get("fallback", 0),
        "paths": paths,
        "clipped_steps": clipped,
        "max_clip": max_clip,
        "raw_outside_max": raw_out,
        "core_projections": int(np.sum(pj > 0.0)),
        "max_core_projection": float(pj.max()) if len(pj) else 0.0,
        "times": times,
    }
    if not case.level and len(values) >= 2:
        v = np.array(values)
        n = min(len(stage), len(v) - 1)
        margin = v[:n] - np.array(stage[:n]) - v[1 : n + 1]
        scale = np.maximum(1.0, v[:n])
        rec["decrease_failures"] = int(np.sum(~(margin >= -DECREASE_REL_TOL * scale)))
        rec["min_rel_margin"] = float((margin / scale).min()) if n else None
    else:
        rec["decrease_failures"] = None
        rec["min_rel_margin"] = None
    rec["value0"] = float(values[0]) if values else None
    return rec


def run_edge_item(item: EdgeItem) -> list[dict[str, Any]]:
    """Run the closed loops of an edges work item (in any process or thread).

    The disturbances are drawn from a generator seeded by (seed, target, N, case, start), so a
    run does not depend on the item it is in.
    """
    out = []
    t = item.target
    for i, x0, kind in zip(item.indices, item.starts, item.start_kinds):
        for case in item.cases:
            ctrl = _edge_controller(t.setup, item.horizon, case.theorem_beta)
            rng = np.random.default_rng(
                np.random.SeedSequence(
                    [
                        item.seed,
                        _stable_id(t.name),
                        item.horizon,
                        _stable_id(case.name),
                        i,
                    ]
                )
            )
            out.append(edge_loop(ctrl, t, x0, item.steps, case, rng, i, kind))
    return out


def edge_items(
    targets: Sequence[EdgeTarget],
    horizons: Sequence[int],
    starts: int,
    seed: int,
    steps: int,
    cases: Sequence[EdgeCase] = EDGE_CASES,
    chunk: int = EDGE_CHUNK,
) -> list[EdgeItem]:
    """All work items of an edges study (deterministic order)."""
    items = []
    for t in targets:
        x0s = [edge_start(t, i, seed) for i in range(starts)]
        for n in horizons:
            for a in range(0, starts, chunk):
                idx = tuple(range(a, min(a + chunk, starts)))
                items.append(
                    EdgeItem(
                        t,
                        int(n),
                        idx,
                        tuple(x0s[i][0] for i in idx),
                        tuple(x0s[i][1] for i in idx),
                        tuple(cases),
                        int(steps),
                        int(seed),
                    )
                )
    return items


def _max_or_none(vals: Sequence[Any]) -> float | None:
    v = [x for x in vals if x is not None]
    return max(v) if v else None


def _edge_counts(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts of a group of edges records (see :func:`summarize_edges`)."""
    und = [r for r in rs if not r["level"]]
    dec: dict[str, Any] = {}
    for key, sel in (("beta_below", False), ("beta_at_or_above", True)):
        g = [
            r for r in und if r["beta_ok"] == sel and r["decrease_failures"] is not None
        ]
        m = [r["min_rel_margin"] for r in g if r["min_rel_margin"] is not None]
        dec[key] = {
            "runs": len(g),
            "failure_runs": sum(1 for r in g if r["decrease_failures"]),
            "failures": sum(r["decrease_failures"] for r in g),
            "min_rel_margin": min(m) if m else None,
        }
    return {
        "runs": len(rs),
        "boundary_runs": sum(1 for r in rs if r["on_boundary"]),
        "stuck_runs": sum(1 for r in rs if r["stuck"]),
        "exceptions": sum(r["exceptions"] for r in rs),
        "borderline_exceptions": sum(r["borderline_exceptions"] for r in rs),
        "incomplete_runs": sum(1 for r in rs if not r["completed"]),
        "outside_runs": sum(1 for r in rs if r["outside_steps"] > 0),
        "outside_steps": sum(r["outside_steps"] for r in rs),
        "max_outside_excess": _max_or_none([r["outside_excess"] for r in rs]),
        "max_outside": max((r["max_outside"] for r in rs), default=0.0),
        "plan_outside_runs": sum(1 for r in rs if r["plan_outside_steps"] > 0),
        "max_plan_excess": _max_or_none([r["plan_excess"] for r in rs]),
        "inadmissible_runs": sum(
            1 for r in rs if r["inadmissible_steps"] or r["nonfinite_inputs"]
        ),
        "max_input_load": max((r["max_input_load"] for r in rs), default=0.0),
        "max_turn_load": max((r["max_turn_load"] for r in rs), default=0.0),
        "decrease": dec,
        "undisturbed_runs": len(und),
        "converged": sum(1 for r in und if r["converged"]),
        "converged_fraction": (
            sum(1 for r in und if r["converged"]) / len(und) if und else None
        ),
        "disturbed_converged": sum(1 for r in rs if r["level"] and r["converged"]),
        "neighbourhood_max": _max_or_none(
            [r["neighbourhood"] for r in rs if r["level"]]
        ),
        "fallbacks": sum(r["fallbacks"] for r in rs),
        "clipped_steps": sum(r["clipped_steps"] for r in rs),
        "core_projections": sum(r["core_projections"] for r in rs),
        "raw_outside_max": max((r["raw_outside_max"] for r in rs), default=0.0),
    }


def _message_kind(msg: str) -> str:
    import re

    m = msg.split(": ", 1)[-1] if msg.startswith("k=") else msg
    m = m.split("x=", 1)[-1] if m.startswith("[") else m
    return re.sub(r"-?\d+(\.\d+)?(e[-+]?\d+)?", "#", m)


def summarize_edges(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate edges records; order-independent.

    Returns ``totals`` (:func:`_edge_counts` of everything), ``by_family`` (per family),
    ``by_case`` (per family and case, over N), ``by_horizon`` (per family and N), ``by_level``
    (per disturbance level), ``messages`` (exception messages with numbers replaced by ``#``,
    with counts, most frequent first) and ``failing`` (up to 50 failing runs, sorted).
    Each count dict has ``runs``, ``boundary_runs``, ``stuck_runs`` (runs where ``step`` raised),
    ``exceptions``, ``incomplete_runs``, ``outside_runs`` / ``outside_steps`` /
    ``max_outside_excess`` (the path driven left C beyond its bound), ``plan_outside_runs``,
    ``inadmissible_runs`` (an input outside U∩D or not finite), ``decrease`` ((25) at
    undisturbed loops, ``beta_below`` and ``beta_at_or_above`` q/r: runs, failure runs, failing
    steps, smallest relative margin), ``converged`` and ``converged_fraction``, ...
    """
    rs = sorted(
        records,
        key=lambda r: (r["target"], r["horizon"], r["case"], r["index"]),
    )

    def group(key: Callable[[Mapping[str, Any]], tuple]) -> list[dict[str, Any]]:
        g: dict[tuple, list[Mapping[str, Any]]] = {}
        for r in rs:
            g.setdefault(key(r), []).append(r)
        return [{"key": list(k), **_edge_counts(v)} for k, v in g.items()]

    fam = {f: i for i, f in enumerate(EDGE_FAMILIES)}
    cases = {c.name: i for i, c in enumerate(EDGE_CASES)}
    by_case = group(lambda r: (r["family"], r["case"]))
    by_case.sort(key=lambda r: (fam.get(r["key"][0], 99), cases.get(r["key"][1], 99)))
    by_n = group(lambda r: (r["family"], r["horizon"]))
    by_n.sort(key=lambda r: (fam.get(r["key"][0], 99), r["key"][1]))
    by_family = group(lambda r: (r["family"],))
    by_family.sort(key=lambda r: fam.get(r["key"][0], 99))
    by_level = group(lambda r: (r["level"], r["mode"]))
    by_level.sort(key=lambda r: (r["key"][0], r["key"][1]))
    kinds: dict[str, int] = {}
    for r in rs:
        for e in r["errors"]:
            _count(kinds, _message_kind(e))
    failing = []
    for r in rs:
        what = []
        if r["stuck"]:
            what.append(f"raised {r['exceptions']}x")
        if r["outside_steps"]:
            what.append(f"outside by {r['outside_excess']:.2e} over bound")
        if r["plan_outside_steps"]:
            what.append(f"plan outside by {r['plan_excess']:.2e}")
        if r["inadmissible_steps"] or r["nonfinite_inputs"]:
            what.append("inadmissible input")
        if r["decrease_failures"] and r["beta_ok"]:
            what.append(f"(25) failed {r['decrease_failures']}x with beta >= q/r")
        if what:
            failing.append(
                {
                    "target": r["target"],
                    "horizon": r["horizon"],
                    "case": r["case"],
                    "mode": r["mode"],
                    "index": r["index"],
                    "start_kind": r["start_kind"],
                    "x0": r["x0"],
                    "what": "; ".join(what),
                    "message": r["errors"][0] if r["errors"] else "",
                }
            )
    return {
        "totals": _edge_counts(rs),
        "by_family": by_family,
        "by_case": by_case,
        "by_horizon": by_n,
        "by_level": by_level,
        "messages": sorted(kinds.items(), key=lambda kv: (-kv[1], kv[0])),
        "failing_runs": len(failing),
        "failing": failing[:50],
    }


def edges_ok(report: Mapping[str, Any]) -> bool:
    """No run stuck, none outside C beyond its bound (path driven and plan), no inadmissible
    input, and no (25) failure with beta >= q/r."""
    t = report["summary"]["totals"]
    return (
        t["stuck_runs"] == 0
        and t["outside_runs"] == 0
        and t["plan_outside_runs"] == 0
        and t["inadmissible_runs"] == 0
        and t["decrease"]["beta_at_or_above"]["failure_runs"] == 0
    )


def run_edges(
    horizons: Sequence[int] = (1, 3, 5),
    starts: int = EDGE_STARTS,
    seed: int = 0,
    steps: int = 80,
    workers: int | None = None,
    client: Any = None,
    scheduler: str | None = None,
    progress: bool = True,
    polygons: int = EDGE_POLYGONS,
    families: Sequence[str] | None = None,
    targets: Sequence[str] | None = None,
    cases: Sequence[EdgeCase] = EDGE_CASES,
    chunk: int = EDGE_CHUNK,
) -> dict[str, Any]:
    """Run the edges study: targets on the boundary of C, closed loops from starts on
    the boundary and inside, with and without measurement disturbances.

    Closed loops: ``len(targets) * len(horizons) * starts * len(cases)`` (default: 90 targets,
    3 horizons, 5 starts, 8 cases: 10,800 loops, 10,080 of them with the target on an edge or
    at a vertex). Parameters as :func:`run_campaign`, plus ``polygons`` (random polygons),
    ``families`` and ``targets`` (names) to select targets (:func:`edge_targets`) and ``cases``.

    Returns
    -------
    dict
        ``config``, ``engine``, ``workers``, ``targets`` (descriptions and beta_min), ``summary``
        (:func:`summarize_edges`), ``step_time_us``, ``runs`` (records without step times),
        ``elapsed_s``, ``state_tolerance_supported`` (whether the core took
        ``state_tolerance``).
    """
    horizons = [int(n) for n in horizons]
    if not horizons or any(n < 1 for n in horizons):
        raise ValueError(f"horizons must be >= 1, got {horizons}")
    if starts < 1 or steps < 1 or polygons < 0:
        raise ValueError(
            f"need starts >= 1, steps >= 1, polygons >= 0; got {starts}, {steps}, {polygons}"
        )
    tl = edge_targets(seed, polygons, families, targets)
    if not tl:
        raise ValueError("no edge target selected")
    t0 = time.perf_counter()
    items = edge_items(tl, horizons, starts, seed, steps, cases, chunk)
    cl, owned = _client(client, scheduler)
    try:
        records = _execute(items, workers, cl, progress, "edges", run_edge_item)
    finally:
        if owned:
            cl.close()
    order = {t.name: i for i, t in enumerate(tl)}
    cnames = [c.name for c in cases]
    records.sort(
        key=lambda r: (
            order[r["target"]],
            r["horizon"],
            r["index"],
            cnames.index(r["case"]),
        )
    )
    cold = np.array([r["times"][0] for r in records if r["times"]], dtype=float)
    warm = np.concatenate(
        [np.asarray(r["times"][1:], dtype=float) for r in records if r["times"]]
        or [np.zeros(0)]
    )
    _new_controller(tl[0].setup, 1)  # probes whether the core takes state_tolerance
    supported = bool(_STATE_TOLERANCE_SUPPORTED and _STATE_TOLERANCE_SUPPORTED[0])
    infos = []
    for t in tl:
        d = t.as_dict()
        d["beta_min"] = _beta_min(t.setup)
        d["beta"] = t.setup.beta
        infos.append(d)
    return {
        "config": {
            "horizons": horizons,
            "starts": int(starts),
            "seed": int(seed),
            "steps": int(steps),
            "polygons": int(polygons),
            "families": sorted({t.family for t in tl}, key=EDGE_FAMILIES.index),
            "targets": len(tl),
            "cases": [asdict(c) for c in cases],
            "levels": list(EDGE_LEVELS),
            "state_tolerance": STATE_TOLERANCE,
            "violation_tol": VIOLATION_TOL,
            "convergence_tol": CONVERGENCE_TOL,
            "decrease_rel_tol": DECREASE_REL_TOL,
            "dense_samples_per_step": DENSE_SAMPLES + 1,
            "chunk": int(chunk),
        },
        "engine": "dask" if cl is not None else "local",
        "workers": None if cl is not None else (workers or os.cpu_count()),
        "state_tolerance_supported": supported,
        "targets": infos,
        "summary": summarize_edges(records),
        "step_time_us": {
            "cold": {"p50": _pct(cold, 50), "max": _pct(cold, 100)},
            "warm": {
                "p50": _pct(warm, 50),
                "p99": _pct(warm, 99),
                "max": _pct(warm, 100),
            },
        },
        "runs": [{k: v for k, v in r.items() if k != "times"} for r in records],
        "elapsed_s": time.perf_counter() - t0,
    }


# --- report --------------------------------------------------------------------------------


def _fmt(v: Any, spec: str = ".2e") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def _status_str(statuses: Mapping[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in statuses.items())


POLICY = (
    "**Outside X.** `Controller.step` raises `TmpcError` naming `x` for a position outside C "
    "(by more than 1e-9 m); headings outside E are shifted by 2 pi j (Remark 3). In the "
    "disturbance runs the campaign acts as the state estimator: a measurement outside C is "
    "projected onto C (nearest point, heading kept) before the controller sees it, and counted "
    "(`clipped` steps, largest projection distance `max clip`). The simulated robot is not "
    "clipped; `plant out` is how far its true continuous-time path left C. `errors` counts "
    "exceptions raised for measured states in X∩E (expected: none)."
)


def format_markdown(
    report: Mapping[str, Any], faults: Mapping[str, Any] | None = None
) -> str:
    """The campaign report as Markdown (tables of :func:`summarize` rows)."""
    c = report["config"]
    lines = [
        "# tmpc closed-loop campaign",
        "",
        (
            f"{c['starts']} random starts in X∩E per setup (seed {c['seed']}), horizons "
            f"{', '.join(map(str, c['horizons']))}, {c['steps']} steps per run; engine "
            f"{report['engine']}, {report['elapsed_s']:.0f} s. Converged: ||x_K - x*|| <= "
            f"{c['convergence_tol']:g}. Violation: dense continuous-time check of C, E, U, D at "
            f"{c['dense_samples_per_step']} points per step, counted above {c['violation_tol']:g}. "
            f"(25) fails where the margin is < -{c['decrease_rel_tol']:g} max(1, V_N). Step times "
            "in µs (cold = first step, multistart)."
        ),
        "",
        "## Setups",
        "",
    ]
    for name, s in report["setups"].items():
        k = s["constants"]
        lines.append(
            f"- **{name}**: {s['description']}. beta_min = q/r = {k['beta_min']:.1f} "
            f"(theorem's condition {'holds' if s['beta_satisfies_theorem'] else 'does not hold'})."
        )
    lines += ["", "## Results", ""]
    lines += _table(report["results"], nominal=True)
    lines += _recheck_lines(report.get("decrease_recheck", []))
    if faults is not None:
        fc = faults["config"]
        lines += [
            "",
            "## Faults and disturbances",
            "",
            (
                f"First {fc['starts']} starts of each setup, horizons "
                f"{', '.join(map(str, fc['horizons']))}, {fc['steps']} steps. Neighbourhood: the "
                f"largest ||x_k - x*|| over the last {fc['tail_steps']} steps (median / max over "
                "the starts). Loads: largest (2|u1| + b|u2|)/(d omega_max) and |u2|/(eta pi/dt) "
                "of the commanded inputs (<= 1 means in U and D)."
            ),
            "",
        ]
        for case in fc["cases"]:
            lines.append(f"- `{case['name']}`: {case['description']}")
        lines += [""]
        lines += _table(faults["results"], nominal=False)
        lines += _recheck_lines(faults.get("decrease_recheck", []))
        lines += ["", "### Neighbourhood of x* reached vs noise level", ""]
        lines += _noise_table(faults["noise_neighbourhood"])
        lines += ["", POLICY]
    return "\n".join(lines) + "\n"


def _table(rows: Sequence[Mapping[str, Any]], nominal: bool) -> list[str]:
    if nominal:
        head = [
            "setup",
            "N",
            "runs",
            "converged",
            "steps med",
            "steps max",
            "max viol",
            "viol runs",
            "(25) fails",
            "min rel margin",
            "fallbacks",
            "statuses",
            "cold p50",
            "cold max",
            "warm p50",
            "warm p90",
            "warm p99",
            "warm max",
        ]
    else:
        head = [
            "case",
            "setup",
            "N",
            "runs",
            "converged",
            "steps med",
            "steps max",
            "neighbourhood med",
            "neighbourhood max",
            "U load",
            "D load",
            "errors",
            "(25) fails",
            "fallbacks",
            "clipped",
            "max clip",
            "plant out",
            "statuses",
            "warm p50",
            "warm max",
        ]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        t = r["step_time_us"]
        conv = f"{100 * r['converged_fraction']:.1f}%"
        if nominal:
            cells = [
                r["setup"],
                r["horizon"],
                r["runs"],
                conv,
                _fmt(r["steps_median"], "g"),
                _fmt(r["steps_max"]),
                _fmt(r["max_violation"]),
                r["violating_runs"],
                _fmt(r["decrease_failures"]),
                _fmt(r["min_rel_margin"]),
                r["fallbacks"],
                _status_str(r["statuses"]),
                _fmt(t["cold"]["p50"], ".0f"),
                _fmt(t["cold"]["max"], ".0f"),
                _fmt(t["warm"]["p50"], ".0f"),
                _fmt(t["warm"]["p90"], ".0f"),
                _fmt(t["warm"]["p99"], ".0f"),
                _fmt(t["warm"]["max"], ".0f"),
            ]
        else:
            nb = r["neighbourhood"]
            cells = [
                r["case"],
                r["setup"],
                r["horizon"],
                r["runs"],
                conv,
                _fmt(r["steps_median"], "g"),
                _fmt(r["steps_max"]),
                _fmt(nb["median"]),
                _fmt(nb["max"]),
                _fmt(r["max_input_load"], ".6f"),
                _fmt(r["max_turn_load"], ".6f"),
                r["errors"],
                _fmt(r["decrease_failures"]),
                r["fallbacks"],
                r["clipped_steps"],
                _fmt(r["max_clip"]),
                _fmt(r["plant_max_outside"]),
                _status_str(r["statuses"]),
                _fmt(t["warm"]["p50"], ".0f"),
                _fmt(t["warm"]["max"], ".0f"),
            ]
        out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return out


def _recheck_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    if not rows:
        return []
    held = sum(1 for r in rows if r["theorem_beta_failures"] == 0)
    out = [
        "",
        (
            f"(25) failed in {len(rows)} run(s). The setups use beta below beta_min = q/r, "
            "where Theorem 6 does not cover the shifted sequence with the split of u_N. "
            f"Re-run with beta = 1.01 q/r, (25) held at every step in {held} of them:"
        ),
        "",
        (
            "| case | setup | N | start | x0 | (25) fails | min rel margin "
            "| fails, beta = 1.01 q/r | min rel margin | converged |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        x0 = ", ".join(f"{v:.3f}" for v in r["x0"])
        out.append(
            f"| {r['case']} | {r['setup']} | {r['horizon']} | {r['index']} | ({x0}) | "
            f"{r['failures']} | {r['min_rel_margin']:.2e} | {r['theorem_beta_failures']} | "
            f"{_fmt(r['theorem_beta_min_rel_margin'])} | {r['theorem_beta_converged']} |"
        )
    return out


def _noise_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    out = [
        "| noise sigma | setup | N | median | p90 | max |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['noise']:g} | {r['setup']} | {r['horizon']} | {r['median']:.2e} | "
            f"{r['p90']:.2e} | {r['max']:.2e} |"
        )
    return out


def plot_starts(report: Mapping[str, Any], path: str | Path) -> Path:
    """Draw the starts coloured by steps-to-converge, one panel per (setup, N).

    Each panel shows the workspace C, the target (star and heading), the starts (colour: the
    step from which ``||x - x*|| <= 1e-3``; red crosses: not converged) and a tick in the
    direction of each start's heading. Axes in metres; each row is as high as its
    workspace's aspect ratio needs (no gaps between a wide and a square row).
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    c = report["config"]
    setups, horizons = c["setups"], c["horizons"]
    runs = report["runs"]
    steps_all = [r["steps"] for r in runs if r["steps"] is not None]
    vmax = max(steps_all) if steps_all else 1
    # height of each row from its workspace's aspect ratio (width of a panel: 3.6 inch)
    aspect = []
    for name in setups:
        v = np.array(report["setups"][name]["vertices"], dtype=float)
        ext = np.ptp(v, axis=0) * 1.1
        aspect.append(float(ext[1] / ext[0]))
    panel_w = 3.6  # inch; about 3.0 of it is the axes' data area
    heights = [3.0 * a + 0.8 for a in aspect]  # + title, tick labels and axis label
    fig = Figure(
        figsize=(panel_w * len(horizons) + 1.2, sum(heights) + 0.2), layout="compressed"
    )
    axes = fig.subplots(
        len(setups), len(horizons), squeeze=False, gridspec_kw={"height_ratios": heights}
    )
    sc = None
    ticks = False
    for i, name in enumerate(setups):
        s = report["setups"][name]
        v = np.array(s["vertices"])
        tgt = s["target"]
        span = float(np.ptp(v, axis=0).max())
        for j, n in enumerate(horizons):
            ax = axes[i][j]
            ax.add_patch(Polygon(v, closed=True, fill=False, lw=1.2, color="k"))
            rs = [r for r in runs if r["setup"] == name and r["horizon"] == n]
            x0 = np.array([r["x0"] for r in rs]).reshape(-1, 3)
            ok = np.array([r["converged"] for r in rs], dtype=bool)
            k = np.array(
                [r["steps"] if r["steps"] is not None else -1 for r in rs], dtype=float
            )
            if ok.any():
                sc = ax.scatter(
                    x0[ok, 0],
                    x0[ok, 1],
                    c=k[ok],
                    s=6,
                    cmap="viridis",
                    vmin=0,
                    vmax=vmax,
                    zorder=2,
                )
                if ok.sum() <= 300:
                    ticks = True
                    L = 0.025 * span
                    ax.quiver(
                        x0[ok, 0],
                        x0[ok, 1],
                        L * np.cos(x0[ok, 2]),
                        L * np.sin(x0[ok, 2]),
                        angles="xy",
                        scale_units="xy",
                        scale=1,
                        width=0.002,
                        color="0.5",
                    )
            if (~ok).any():
                ax.scatter(
                    x0[~ok, 0],
                    x0[~ok, 1],
                    marker="x",
                    color="red",
                    s=20,
                    zorder=3,
                    label="not converged",
                )
                ax.legend(loc="lower left", fontsize=7)
            ax.plot(
                tgt[0], tgt[1], marker="*", ms=12, color="orange", mec="k", zorder=4
            )
            ax.arrow(
                tgt[0],
                tgt[1],
                0.08 * span * math.cos(tgt[2]),
                0.08 * span * math.sin(tgt[2]),
                width=0.004 * span,
                color="orange",
                zorder=4,
            )
            ax.set_aspect("equal")
            pad = 0.05 * span
            ax.set_xlim(v[:, 0].min() - pad, v[:, 0].max() + pad)
            ax.set_ylim(v[:, 1].min() - pad, v[:, 1].max() + pad)
            conv = f"{100 * ok.mean():.1f}%" if len(ok) else "-"
            ax.set_title(
                f"{name}, N = {n}: {len(rs)} starts, {conv} converged", fontsize=9
            )
            ax.set_xlabel(r"$x_1$ [m]", fontsize=8, labelpad=1)
            if j == 0:
                ax.set_ylabel(r"$x_2$ [m]", fontsize=8, labelpad=1)
            ax.tick_params(labelsize=7)
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes, shrink=0.6)
        cb.set_label(
            f"steps k until ||x_k - x*|| <= {c['convergence_tol']:g} from then on"
            + ("; grey ticks: start headings" if ticks else "")
        )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def write_report(
    report: Mapping[str, Any], out: str | Path, faults: Mapping[str, Any] | None = None
) -> dict[str, Path]:
    """Write ``campaign.json``, ``campaign.md`` and ``starts.png`` into ``out``.

    ``campaign.json`` holds the campaign report (:func:`run_campaign`) and, under ``faults``,
    the fault report (:func:`run_faults`) without its per-run records' step times.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = dict(report)
    if faults is not None:
        data["faults"] = dict(faults)
    paths = {
        "json": out / "campaign.json",
        "markdown": out / "campaign.md",
        "plot": out / "starts.png",
    }
    paths["json"].write_text(json.dumps(data, indent=1, allow_nan=True) + "\n")
    paths["markdown"].write_text(format_markdown(report, faults))
    plot_starts(report, paths["plot"])
    return paths


EDGES_POLICY = (
    "**Definitions.** *stuck*: `Controller.step` raised for a measured state the controller "
    "must accept (every exception counts; the loop then goes on from the measurement projected "
    "onto C). *outside*: the path the robot drives (65 points per step, numpy) leaves C by more "
    "than 1e-9 m (undisturbed), or by more than 1e-9 + dist(x_k, C) + |p_k - m_k| + "
    "sqrt(2) proj_k + |u1| dt |h_k - m3_k| (disturbed: the plan starts in C at a point no "
    "farther from the true state than the measurement m_k, moved by the controller's "
    "projection proj_k). *plan outside*: the applied first arc from the state given to the "
    "controller leaves C by more than 1e-9 + its distance to C. *inadmissible*: an input "
    "outside U or D by more than 1e-9 (m/s for U, rad/s for D) or not finite. (25) is "
    "checked at undisturbed loops "
    "(margin < -1e-9 max(1, V_N)). Measurements outside C by at most the state tolerance "
    "(1e-6, + 1e-12 for rounding) are given to the controller as they are; further out the "
    "campaign projects them onto C first (`clipped`). An exception for a measurement at the "
    "tolerance (to 1e-12) is *borderline*: counted, but not as stuck."
)


def _edge_row(label: Sequence[Any], c: Mapping[str, Any]) -> list[Any]:
    d = c["decrease"]
    lo, hi = d["beta_below"], d["beta_at_or_above"]
    conv = c["converged_fraction"]
    return [
        *label,
        c["runs"],
        c["stuck_runs"],
        c["exceptions"],
        c["outside_runs"],
        _fmt(c["max_outside_excess"]),
        c["plan_outside_runs"],
        c["inadmissible_runs"],
        f"{lo['failure_runs']}/{lo['runs']}" if lo["runs"] else "-",
        f"{hi['failure_runs']}/{hi['runs']}" if hi["runs"] else "-",
        "-" if conv is None else f"{100 * conv:.1f}%",
        _fmt(c["neighbourhood_max"]),
        c["clipped_steps"],
        c["core_projections"],
    ]


_EDGE_HEAD = [
    "runs",
    "stuck runs",
    "exceptions",
    "outside runs",
    "max excess",
    "plan outside",
    "inadmissible",
    "(25) fail runs beta<q/r",
    "(25) fail runs beta>=q/r",
    "converged (undisturbed)",
    "nbhd max (disturbed)",
    "clipped",
    "core proj.",
]


def _md_table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def edges_headline(report: Mapping[str, Any]) -> list[str]:
    """The short summary of an edges study (also printed on the terminal)."""
    t = report["summary"]["totals"]
    d = t["decrease"]
    lo, hi = d["beta_below"], d["beta_at_or_above"]
    conv = t["converged_fraction"] or 0.0
    return [
        (
            f"- closed loops: {t['runs']} ({t['boundary_runs']} with the target on an edge or at "
            f"a vertex), {report['config']['targets']} targets, horizons "
            f"{', '.join(map(str, report['config']['horizons']))}, "
            f"{report['elapsed_s']:.0f} s on {report['workers'] or report['engine']} workers"
        ),
        (
            f"- stuck (step raised): {t['stuck_runs']} runs, {t['exceptions']} exceptions "
            f"({t['borderline_exceptions']} borderline, at the state tolerance)"
        ),
        (
            f"- outside C beyond the bound (path driven): {t['outside_runs']} runs, "
            f"{t['outside_steps']} steps, largest excess {_fmt(t['max_outside_excess'])} m; "
            f"plan outside: {t['plan_outside_runs']} runs"
        ),
        (
            f"- inadmissible inputs: {t['inadmissible_runs']} runs (largest U load "
            f"{t['max_input_load']:.9f}, D load {t['max_turn_load']:.9f})"
        ),
        (
            f"- (25) at undisturbed loops: beta < q/r {lo['failure_runs']} of {lo['runs']} runs "
            f"({lo['failures']} steps, min rel margin {_fmt(lo['min_rel_margin'])}); "
            f"beta >= q/r {hi['failure_runs']} of {hi['runs']} runs ({hi['failures']} steps, "
            f"min rel margin {_fmt(hi['min_rel_margin'])})"
        ),
        (
            f"- undisturbed loops converged (||x_K - x*|| <= "
            f"{report['config']['convergence_tol']:g}): {t['converged']} of "
            f"{t['undisturbed_runs']} ({100 * conv:.1f}%); disturbed loops: largest ||x - x*|| "
            f"over the last {TAIL_STEPS} steps {_fmt(t['neighbourhood_max'])}; incomplete loops "
            f"{t['incomplete_runs']}"
        ),
        (
            f"- verdict: {'PASS' if edges_ok(report) else 'FAIL'} (no stuck run, nothing "
            "outside C beyond its bound, no inadmissible input, no (25) failure with beta >= q/r)"
        ),
    ]


def format_edges_markdown(report: Mapping[str, Any]) -> str:
    """The edges study report as Markdown."""
    c = report["config"]
    s = report["summary"]
    lines = [
        "# tmpc edges study",
        "",
        (
            f"{c['targets']} targets on the boundary of C ({', '.join(c['families'])}; "
            f"{c['polygons']} random polygons, seed {c['seed']}), {c['starts']} starts per "
            f"target and horizon (on an edge, at a vertex, inside), horizons "
            f"{', '.join(map(str, c['horizons']))}, {c['steps']} steps; per start: the "
            "undisturbed loop with beta = 10 (< q/r) and with beta = 1.01 q/r, and one loop "
            "per disturbance level "
            f"{', '.join(f'{v:g}' for v in c['levels'])} (outward through the nearest wall or "
            "random, alternating). Core accepts `state_tolerance`: "
            f"{report.get('state_tolerance_supported')}."
        ),
        "",
        "## Summary",
        "",
        *edges_headline(report),
        "",
        EDGES_POLICY,
        "",
        "## By family",
        "",
        *_md_table(
            ["family", *_EDGE_HEAD], [_edge_row(r["key"], r) for r in s["by_family"]]
        ),
        "",
        "## By family and case (all horizons)",
        "",
        *_md_table(
            ["family", "case", *_EDGE_HEAD],
            [_edge_row(r["key"], r) for r in s["by_case"]],
        ),
        "",
        "## By family and horizon",
        "",
        *_md_table(
            ["family", "N", *_EDGE_HEAD],
            [_edge_row(r["key"], r) for r in s["by_horizon"]],
        ),
        "",
        "## By disturbance level",
        "",
        *_md_table(
            ["level", "mode", *_EDGE_HEAD, "largest raw outside"],
            [
                [*_edge_row(r["key"], r), _fmt(r["raw_outside_max"])]
                for r in s["by_level"]
            ],
        ),
        "",
        "## Exception messages (the first 5 of each run; numbers replaced by #)",
        "",
    ]
    if s["messages"]:
        lines += _md_table(
            ["count", "message"],
            [[n, m.replace("|", "\\|")] for m, n in s["messages"][:20]],
        )
    else:
        lines.append("None.")
    lines += ["", f"## Failing runs ({s['failing_runs']}; the first 50)", ""]
    if s["failing"]:
        lines += _md_table(
            [
                "target",
                "N",
                "case",
                "mode",
                "start",
                "kind",
                "x0",
                "what",
                "first message",
            ],
            [
                [
                    f["target"],
                    f["horizon"],
                    f["case"],
                    f["mode"],
                    f["index"],
                    f["start_kind"],
                    "(" + ", ".join(f"{v:.6g}" for v in f["x0"]) + ")",
                    f["what"],
                    f["message"][:160].replace("|", "\\|"),
                ]
                for f in s["failing"]
            ],
        )
    else:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def write_edges_report(report: Mapping[str, Any], out: str | Path) -> dict[str, Path]:
    """Write ``edges.json`` (the whole report, per-run records included) and ``edges.md``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "edges.json", "markdown": out / "edges.md"}
    paths["json"].write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    paths["markdown"].write_text(format_edges_markdown(report))
    return paths


# --- terminal summary ----------------------------------------------------------------------

#: Width of the terminal summary (:func:`format_summary`).
SUMMARY_WIDTH: int = 100


def _aligned(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A plain-text table: the first column left-aligned, the others right-aligned."""
    cells = [list(head)] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(head))]

    def line(r: Sequence[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))
        ).rstrip()

    return [line(cells[0]), "  ".join("-" * w for w in widths)] + [line(r) for r in cells[1:]]


def format_summary(
    report: Mapping[str, Any],
    faults: Mapping[str, Any] | None = None,
    files: Mapping[str, Any] | None = None,
) -> str:
    """The campaign's terminal summary: one line per (setup, N), one per fault case.

    The full tables (18 columns for the nominal runs, 20 for the faults) are in
    ``campaign.md`` (:func:`format_markdown`); this summary fits :data:`SUMMARY_WIDTH`
    columns.

    Parameters
    ----------
    report : mapping
        :func:`run_campaign`'s report.
    faults : mapping, optional
        :func:`run_faults`' report.
    files : mapping, optional
        The files written (``{kind: path}``), named at the end.

    Returns
    -------
    str
        Lines of at most 100 characters (no trailing newline).
    """
    c = report["config"]
    head = ["setup", "N", "runs", "converged", "steps med/max", "max viol", "(25) fails",
            "fallbacks", "warm p50/p99 us"]
    rows = []
    for r in report["results"]:
        w = r["step_time_us"]["warm"]
        rows.append([
            r["setup"], r["horizon"], r["runs"], f"{100 * r['converged_fraction']:.1f}%",
            f"{_fmt(r['steps_median'], 'g')}/{_fmt(r['steps_max'])}",
            _fmt(r["max_violation"], ".1e"), _fmt(r["decrease_failures"]), r["fallbacks"],
            f"{_fmt(w['p50'], '.0f')}/{_fmt(w['p99'], '.0f')}",
        ])
    out = [
        f"campaign: {c['starts']} starts per setup, horizons "
        f"{' '.join(map(str, c['horizons']))}, {c['steps']} steps, {report['elapsed_s']:.0f} s "
        f"({report['engine']})",
        *_aligned(head, rows),
    ]
    if faults is not None:
        by: dict[str, list[Mapping[str, Any]]] = {}
        for r in faults["results"]:
            by.setdefault(r["case"], []).append(r)
        frows = []
        for case, rs in by.items():
            runs = sum(r["runs"] for r in rs)
            conv = sum(r["converged_fraction"] * r["runs"] for r in rs) / max(runs, 1)
            dec = [r["decrease_failures"] for r in rs if r["decrease_failures"] is not None]
            nb = [r["neighbourhood"]["max"] for r in rs if r["neighbourhood"]["max"] is not None]
            frows.append([
                case, runs, f"{100 * conv:.1f}%", _fmt(max(nb), ".1e") if nb else "-",
                sum(dec) if dec else "-", sum(r["errors"] for r in rs),
                f"{max(r['max_input_load'] for r in rs):.4f}",
                f"{max(r['max_turn_load'] for r in rs):.4f}",
            ])
        out += [
            "",
            "faults and disturbances (all setups and horizons):",
            *_aligned(["case", "runs", "converged", "nbhd max", "(25) fails", "errors",
                       "U load", "D load"], frows),
        ]
    if files:
        out += ["", "full tables: " + str(files.get("markdown", "campaign.md"))]
        out += [f"wrote {p}" for p in files.values()]
    return "\n".join(out)


# --- command line --------------------------------------------------------------------------


_positive = cliutil.positive_int


def build_parser(prog: str = "python -m tmpc_studies campaign") -> argparse.ArgumentParser:
    """Parser of ``python -m tmpc_studies campaign``."""
    p = cliutil.parser(
        prog,
        "Randomized closed-loop campaign: random starts in X∩E for "
        "several setups and horizons; writes DIR/campaign.json, DIR/campaign.md (the full "
        "tables), DIR/starts.png and prints a summary. The full campaign (1000 starts, 9000 "
        "loops) takes about 12 minutes on 2 cores.",
    )
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="output directory"
    )
    p.add_argument(
        "--starts",
        type=_positive,
        default=None,
        help="random starts per setup (default 1000; --quick: 6)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    cliutil.add_list_argument(
        p, "--setups", allowed=tuple(SETUPS), default=list(SETUPS), metavar="SETUP",
        help="setups",
    )
    cliutil.add_list_argument(
        p, "--horizons", item=_positive, default=[1, 3, 5], metavar="N",
        help="prediction horizons",
    )
    p.add_argument(
        "--steps", type=_positive, default=80, help="closed-loop steps"
    )
    p.add_argument(
        "--workers",
        type=_positive,
        default=None,
        help="local worker processes (default: all cores)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS, e.g. tcp://127.0.0.1:8786 (default: none, "
        "local processes)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small campaign (6 starts per setup; faults on 2 starts)",
    )
    p.add_argument(
        "--faults",
        action="store_true",
        help="also run the fault and disturbance cases (report section 'faults')",
    )
    p.add_argument(
        "--fault-starts",
        type=_positive,
        default=None,
        help="starts per setup of the fault cases (default 20; --quick: 2)",
    )
    p.add_argument(
        "--edges",
        action="store_true",
        help="run the edges study instead of the random campaign: targets on an "
        "edge or at a vertex of C, starts on the boundary and inside, disturbances around "
        "each tolerance, beta below and above q/r; writes DIR/edges.json and DIR/edges.md. "
        f"--starts is then the starts per target and horizon (default {EDGE_STARTS}; "
        "--quick: 1 start of 4 targets)",
    )
    p.add_argument(
        "--polygons",
        type=int,
        default=None,
        metavar="P",
        help=f"with --edges: random convex polygons (default {EDGE_POLYGONS}; --quick: 1)",
    )
    cliutil.add_list_argument(
        p, "--families", allowed=tuple(EDGE_FAMILIES), metavar="F",
        help=f"with --edges: target families (default all: {' '.join(EDGE_FAMILIES)})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 unless every run converged with no violation and no (25) failure "
        "(--edges: unless no run was stuck, nothing left C beyond its bound, every input was "
        "admissible and (25) held wherever beta >= q/r)",
    )
    return p


def main(
    argv: Sequence[str] | None = None, prog: str = "python -m tmpc_studies campaign"
) -> int:
    """Run ``python -m tmpc_studies campaign``; return the exit code.

    0: the report was written (with ``--check``: and every run converged with no violation and
    no (25) failure, else 1); 2: usage error.
    """
    parser = build_parser(prog)
    try:
        ns = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:
        return (
            int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
        )
    setups = list(dict.fromkeys(ns.setups))
    if ns.edges:
        return _main_edges(ns)
    starts = ns.starts or (6 if ns.quick else 1000)
    fstarts = min(ns.fault_starts or (2 if ns.quick else 20), starts)
    common = {
        "setups": setups,
        "horizons": ns.horizons,
        "seed": ns.seed,
        "steps": ns.steps,
        "workers": ns.workers,
        "progress": not ns.quiet,
    }
    client, owned = _client(None, ns.scheduler)
    try:
        report = run_campaign(
            starts=starts, client=client, chunk=2 if ns.quick else CHUNK, **common
        )
        faults = (
            run_faults(starts=fstarts, client=client, **common) if ns.faults else None
        )
    finally:
        if owned:
            client.close()
    paths = write_report(report, ns.out, faults)
    print(format_summary(report, faults, paths))
    ok = all(
        r["converged_fraction"] == 1.0
        and r["violating_runs"] == 0
        and not r["decrease_failures"]
        for r in report["results"]
    )
    return 0 if ok or not ns.check else 1


def _fill_line(line: str) -> str:
    """Wrap a summary line at :data:`SUMMARY_WIDTH` columns, continuation lines indented."""
    import textwrap

    return textwrap.fill(
        line, width=SUMMARY_WIDTH, subsequent_indent="  ", break_on_hyphens=False
    )


def _main_edges(ns: argparse.Namespace) -> int:
    """``python -m tmpc_studies campaign --edges ...``."""
    if ns.faults:
        print("campaign: --faults cannot be combined with --edges", file=sys.stderr)
        return 2
    families = list(dict.fromkeys(ns.families)) if ns.families else None
    polygons = (
        ns.polygons if ns.polygons is not None else (1 if ns.quick else EDGE_POLYGONS)
    )
    if polygons < 0:
        print(f"campaign: --polygons must be >= 0, got {polygons}", file=sys.stderr)
        return 2
    try:
        report = run_edges(
            horizons=ns.horizons,
            starts=ns.starts or (1 if ns.quick else EDGE_STARTS),
            seed=ns.seed,
            steps=ns.steps,
            workers=ns.workers,
            scheduler=ns.scheduler,
            progress=not ns.quiet,
            polygons=polygons,
            families=families,
            targets=QUICK_EDGE_TARGETS if ns.quick else None,
        )
    except ValueError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    paths = write_edges_report(report, ns.out)
    print("edges study:")
    print("\n".join(_fill_line(line) for line in edges_headline(report)))
    for m, n in report["summary"]["messages"][:5]:
        print(_fill_line(f"  {n} x {m[:200]}"))
    print(f"full tables: {paths['markdown']}")
    print("\n".join(f"wrote {p}" for p in paths.values()))
    return 0 if edges_ok(report) or not ns.check else 1
