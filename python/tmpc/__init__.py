"""tmpc: tailored MPC for differential-drive mobile robots.

An implementation of M. Schulze Darup and K. Worthmann, *Tailored MPC for
mobile robots with very short prediction horizons*: the exact zero-order-hold
model (6)/(7) of the unicycle, the exactly integrated stage cost (8), the
terminal maneuver of Lemma 2, the optimal control problem (18) over ``N + 4``
steps with terminal equality, an SQP solver (QPs by Clarabel) and the MPC
feedback (19) with a certified fallback that keeps the value decrease (25).
The numerics run in Rust (``tmpc._core``); solves, steps and simulations
release the GIL.

Example (the setup of Section VI, parallel parking)::

>>> import numpy as np
>>> import tmpc
>>> robot = tmpc.Robot(wheel_diameter=0.1, track_width=0.1, omega_max=5.0)
>>> ws = tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)
>>> ctrl = tmpc.Controller(robot, ws, target=(1.5, 1.5, 0.0), dt=0.5, horizon=5,
...                        eta=0.75, Q=np.diag([1.0, 1.0, 0.2]),
...                        R=np.diag([1.5, 0.5]), beta=10.0)
>>> u = ctrl.step([1.5, -1.5, 0.0])           # mu(x) of (19)
>>> u.shape, ctrl.last_step.path
((2,), 'cold')
>>> cl = tmpc.simulate(ctrl, [1.5, -1.5, 0.0], steps=60)
>>> bool(np.linalg.norm(cl.x[-1] - ctrl.target) <= 1e-3)
True
>>> bool(np.all(cl.decrease_margin >= -1e-9 * np.maximum(1.0, cl.value[:-1])))
True

Bad input raises :class:`TmpcError` (a ``ValueError``) naming the argument;
a failure to find an admissible input raises :class:`SolverError` (a
``RuntimeError``):

>>> tmpc.Robot(wheel_diameter=0.1, track_width=-1.0, omega_max=5.0)
Traceback (most recent call last):
...
tmpc._core.TmpcError: invalid argument `track_width`: must be > 0, got -1

A simulation that stops early (a rejected state, Ctrl-C) keeps its loop: the
exception carries ``closed_loop`` (the steps done) and ``step`` (the one that
failed):

>>> try:
...     tmpc.simulate(ctrl, [3.0, 0.0, 0.0], steps=5)   # x0 outside C
... except tmpc.TmpcError as e:
...     print(e.step, e.closed_loop.x.shape)
0 (1, 3)

Results are values: their arrays are read-only, and every class (controllers
included, rebuilt from their settings with a cold warm start) pickles and
copies, so ``spawn`` multiprocessing pools can send them.

Submodules (imported on first use): :mod:`tmpc.paper` (the experiment of
Section VI), :mod:`tmpc.plots` (its figures; needs matplotlib), :mod:`tmpc.cli`
(``python -m tmpc``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from tmpc._core import (
    ClosedLoop,
    Controller,
    Robot,
    Solution,
    SolverError,
    StepInfo,
    TmpcError,
    Workspace,
    __version__,
    aux_point,
    constants,
    discretize,
    maneuvers,
    setup,
    simulate,
    stage_cost,
    xi,
)

if TYPE_CHECKING:
    from tmpc import cli, paper, plots

__all__ = [
    "ClosedLoop",
    "Controller",
    "Robot",
    "Solution",
    "SolverError",
    "StepInfo",
    "TmpcError",
    "Workspace",
    "__version__",
    "aux_point",
    "cli",
    "constants",
    "discretize",
    "maneuvers",
    "paper",
    "plots",
    "setup",
    "simulate",
    "stage_cost",
    "xi",
]

# Submodules loaded lazily (PEP 562), so ``import tmpc`` does not import matplotlib.
_SUBMODULES = frozenset({"cli", "paper", "plots"})


def __getattr__(name: str) -> Any:
    """Import the submodules ``cli``, ``paper`` and ``plots`` on first attribute access."""
    if name in _SUBMODULES:
        return importlib.import_module(f"tmpc.{name}")
    raise AttributeError(f"module 'tmpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    """List the public names, the lazy submodules included."""
    return sorted(set(globals()) | set(__all__))
