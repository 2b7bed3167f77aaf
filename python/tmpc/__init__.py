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

**Units and meaning.** The state is ``x = (x1, x2, x3)``: the position of the
midpoint of the wheel axle in metres and the heading in radians, counter-clockwise
from the x1 axis. The input is ``u = (u1, u2)``: forward speed in m/s and turn
rate in rad/s (ROS: ``u1`` is ``linear.x`` and ``u2`` is ``angular.z`` of a
Twist). The wheel speeds of (2), ``omega_1 = (2 u1 - b u2) / d`` (left) and
``omega_2 = (2 u1 + b u2) / d`` (right), are in rad/s (:meth:`Robot.wheel_speeds`),
with ``d`` the wheel diameter and ``b`` the track width in metres, and
``|omega_i| <= omega_max`` is the input set U of (4).

**Footprint.** ``Robot(..., radius=r)`` gives the robot a round body: the
disk of radius ``r`` [m] around the reference point must stay inside the
workspace C, at the samples and between them. The controller works on
``C.shrink(r)`` (``Controller.reference_workspace``; ``Controller.workspace``
is C as given), a convex polygon again, so the paper's guarantees carry over;
the target's disk must lie in C too.

**Parameters.** ``dt`` [s] is the control period, ``horizon`` N (1 to 10) the
steps with the stage cost, ``eta`` in [0.5, 1) bounds the terminal steps' turn
rate by ``eta pi / dt``, ``Q`` and ``R`` weight the pose error and the input,
and ``beta`` the terminal steps' inputs: Theorem 6 needs ``beta >= q / r`` of
(21), and ``beta="auto"`` uses ``1.01 q / r`` (see ``help(tmpc.Controller)``).
The repository's ``docs/guide.md`` goes from a robot's data sheet to a
running loop.

This package is the controller library only; numpy is its one dependency. The
studies (the paper's experiment, the campaign, the peer and multistart benches,
the command line ``python -m tmpc_studies``) are the separate package
``tmpc_studies`` in the repository's ``studies/`` directory.
"""

from __future__ import annotations

from tmpc._core import (
    ClosedLoop,
    Controller,
    Map,
    NavigationLoop,
    Navigator,
    NavigatorStepInfo,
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

__all__ = [
    "ClosedLoop",
    "Controller",
    "Map",
    "NavigationLoop",
    "Navigator",
    "NavigatorStepInfo",
    "Robot",
    "Solution",
    "SolverError",
    "StepInfo",
    "TmpcError",
    "Workspace",
    "__version__",
    "aux_point",
    "constants",
    "discretize",
    "maneuvers",
    "setup",
    "simulate",
    "stage_cost",
    "xi",
]
