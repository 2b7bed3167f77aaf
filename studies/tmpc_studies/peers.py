"""Independent CasADi formulation of OCP (18) and the peer solvers tmpc is compared with.

This module re-implements the tailored MPC problem of Schulze Darup & Worthmann from the
paper's equations only, with CasADi, so that tmpc's own solver can be cross-checked and
benchmarked against general-purpose NLP solvers (IPOPT, FATROP, CasADi's ``sqpmethod``).
It does not import tmpc's Rust extension (``tmpc._core``); only :func:`tmpc_controller`
imports ``tmpc`` lazily, when it is called.

The problem (OCP (18), multiple shooting, numbered as in the paper):

* state ``x = (x1, x2, x3)``, input ``u = (u1, u2)`` (forward speed, turn rate);
* exact zero-order-hold model (6)/(7), written in a form valid for every ``u2``::

      xi(t, x, u) = x + (t u1 sinc(t u2/2) cos(x3 + t u2/2),
                         t u1 sinc(t u2/2) sin(x3 + t u2/2),
                         t u2),              f(x, u) = xi(dt, x, u);

* stage cost (8) ``l(x,u) = int_0^dt ||xi(t,x,u) - x*||_Q^2 dt + dt ||u||_R^2`` (the integral
  by 10-point Gauss-Legendre quadrature) and ``l_phi = l + beta dt ||u||_R^2``;
* horizon ``N >= 1``, ``M = N + 4`` inputs ``u_0..u_{M-1}``, states ``x_0..x_M``, ``x_0`` given,
  ``x_M = x*``;
* ``u_k in U ∩ D`` for ``k < N`` and ``u_k in D`` for ``N <= k <= N+3``, with
  ``U = {2|u1| + b|u2| <= d omega_max}`` (4) and ``D = {|u2| <= eta pi / dt}`` (11);
* ``x_k in X ∩ E`` for ``k = 1..M-1``: position in the convex polygon ``C = {p : A p <= b}``
  (3) and ``|x3 - x3*| <= pi`` (14);
* the auxiliary point (12) ``g(x_k, u_k) in C`` for every ``k = 0..M-1``;
* cost ``sum_{k<N} l(x_k, u_k) + sum_{k=N}^{N+3} l_phi(x_k, u_k)``.

Decision variables are ordered stage-wise, ``w = (x_0, v_0, x_1, v_1, ..., x_{M-1}, v_{M-1}, x_M)``,
and the constraints likewise (stage ``k``: the gap-closing constraint ``x_{k+1} - f(x_k, u_k) = 0``
first, then the path constraints of stage ``k``), so FATROP's structure detection sees an
optimal-control problem. ``v_k`` is either ``u_k`` itself (``inputs="speeds"``) or the wheel-speed
pair ``(2 u1 + b u2, 2 u1 - b u2) = d (omega_2, omega_1)`` of (2) (``inputs="wheels"``), a linear
change of variables under which ``U`` becomes a box; the OCP is the same. ``x_0`` and ``x_M`` are
pinned through equal variable bounds (``pin="bounds"``) or stage equality constraints
(``pin="constraints"``), so one NLP serves every start ``x_0`` without rebuilding.

Solver configurations (the defaults of :class:`CasadiOCP`; each converges on both setups):

* ``"ipopt"``: inputs ``u``, ``U`` as the 4 linear inequalities ``±2 u1 ± b u2 <= d omega_max``
  (two two-sided rows), ``D`` and ``E`` as variable bounds; exact Hessian, MUMPS,
  ``tol = constr_viol_tol = dual_inf_tol = compl_inf_tol = 1e-10``, ``bound_relax_factor = 0``
  (IPOPT relaxes bounds by 1e-8 by default, which lets the solution violate (18) and shifts
  the optimal value by ~1e-9 relative).
* ``"fatrop"``: ``structure_detection = "auto"`` with the ``equality`` hint, exact Hessian,
  ``tol = 1e-9``, wheel-speed inputs (so ``U`` is a box, ``D`` a linear row), ``x_0``/``x_M``
  as stage equalities. With the 4 inequalities on ``u`` instead, FATROP stalls (large inertia
  regularisation, dual infeasibility stuck near 1e-5, up to the iteration limit) whenever the
  optimum sits on the corner ``u2 = 0`` of ``U`` (full-speed straight driving), which is
  common here. FATROP has no ``bound_relax_factor`` option and relaxes inequality bounds by
  about 1e-8 relative, so they are tightened by :data:`FATROP_BOUND_SHRINK` beforehand and
  its solutions satisfy (18) exactly. With ``tol = 1e-10`` many more warm-started solves
  end with ``SOLVER_RET_UNKNOWN`` (mostly near the target, where the cost is ~0).
* ``"sqpmethod"``: CasADi's SQP, ``qrqp`` QP solver (``max_iter = 200``), exact Hessian **without**
  convexification, line search, ``tol_pr = tol_du = 1e-10``, at most 100 iterations. This
  converges quadratically from good guesses (warm starts: 2-5 iterations) but can fail from
  far (the QPs are then non-convex). On failure :meth:`CasadiOCP.solve` runs a second
  ``sqpmethod`` with ``convexify_strategy = "eigen-clip"`` (robust but only linearly
  convergent, since the Lagrangian Hessian is indefinite at the solutions) from the same
  guess perturbed by 1e-7 (CasADi's eigen-clip fails at iteration 0 on the exact zeros of the
  structured guesses), then the exact-Hessian SQP again from its result. ``regularize`` and
  ``limited-memory`` (BFGS) were tried and converge too slowly to reach 1e-10.

Two problem setups are provided: :func:`paper_setup` (Section VI of the paper) and
:func:`second_setup` (a different robot in a pentagonal workspace, documented there).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np


class _LazyCasadi:
    """``casadi``, imported on first use, so that importing this module (and every ``--help``)
    works without the ``bench`` extra; a missing casadi is one clear error naming the extra."""

    def __getattr__(self, name: str):
        try:
            import casadi
        except ImportError as e:
            raise ModuleNotFoundError(
                "the CasADi peers need casadi: pip install './studies[bench]'"
            ) from e
        globals()["ca"] = casadi
        return getattr(casadi, name)


ca = _LazyCasadi()

__all__ = [
    "FATROP_BOUND_SHRINK",
    "SECOND_HORIZON",
    "SOLVERS",
    "CasadiController",
    "CasadiOCP",
    "MultistartResult",
    "Robot",
    "Setup",
    "SolveResult",
    "best_cold",
    "constraint_violation",
    "f",
    "g_point",
    "initial_guesses",
    "maneuvers",
    "paper_setup",
    "paper_starts",
    "polygon_halfspaces",
    "random_starts",
    "second_setup",
    "shift_solution",
    "simulate",
    "sinc",
    "stage_cost",
    "stage_cost_phi",
    "tanc",
    "tmpc_controller",
    "total_cost",
    "xi",
]

#: Names of the CasADi solver configurations :class:`CasadiOCP` knows.
SOLVERS = ("ipopt", "fatrop", "sqpmethod")

# Threshold below which sinc / tanc use their Taylor series.  At |a| = 0.05 the truncation
# error of the series below is < 1e-25 and the direct formula's rounding error in the
# second derivative is ~1e-13, so values, gradients and Hessians are accurate on both sides.
_TAYLOR_THRESHOLD = 0.05

# 10-point Gauss-Legendre nodes and weights on [-1, 1].
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(10)


# --------------------------------------------------------------------------------------
# Problem data
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Robot:
    """Differential-drive robot parameters of (2) and (4).

    Attributes:
        wheel_diameter: ``d`` in metres.
        track_width: ``b`` in metres.
        omega_max: largest wheel angular speed ``omega_max`` in rad/s.
    """

    wheel_diameter: float
    track_width: float
    omega_max: float

    @property
    def speed_bound(self) -> float:
        """``d * omega_max``, the right-hand side of ``2|u1| + b|u2| <= d omega_max`` (4)."""
        return self.wheel_diameter * self.omega_max


@dataclass(eq=False)
class Setup:
    """All data of OCP (18) except the horizon and the start state.

    Attributes:
        name: short label used in reports.
        robot: the robot (``d``, ``b``, ``omega_max``).
        dt: sampling period ``Delta t`` in seconds.
        eta: the ``eta`` of ``D`` (11), in ``(0, 1)`` (Lemma 2 needs ``[0.5, 1)``).
        Q: state weight, (3, 3) symmetric positive definite.
        R: input weight, (2, 2) symmetric positive definite.
        beta: extra input weight of the terminal steps, ``l_phi = l + beta dt ||u||_R^2``.
        target: ``x*`` as a length-3 array.
        vertices: the workspace polygon ``C`` as (n, 2) vertices in counter-clockwise order.
        box: ``(xmin, xmax, ymin, ymax)`` if ``C`` is an axis-aligned rectangle, else ``None``
            (only used to build the matching ``tmpc.Workspace.box``).
    """

    name: str
    robot: Robot
    dt: float
    eta: float
    Q: np.ndarray
    R: np.ndarray
    beta: float
    target: np.ndarray
    vertices: np.ndarray
    box: tuple | None = None
    A: np.ndarray = field(init=False, repr=False)
    bvec: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.Q = np.asarray(self.Q, dtype=float).reshape(3, 3)
        self.R = np.asarray(self.R, dtype=float).reshape(2, 2)
        self.target = np.asarray(self.target, dtype=float).reshape(3)
        v = np.asarray(self.vertices, dtype=float).reshape(-1, 2)
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if area2 < 0:  # make the order counter-clockwise
            v = v[::-1].copy()
        self.vertices = v
        self.A, self.bvec = polygon_halfspaces(v)
        if not (0.0 < self.eta < 1.0):
            raise ValueError("eta must lie in (0, 1)")
        if self.dt <= 0:
            raise ValueError("dt must be positive")
        if np.any(self.A @ self.target[:2] > self.bvec + 1e-12):
            raise ValueError("target position must lie in the workspace C")

    @classmethod
    def from_box(
        cls, name: str, xmin: float, xmax: float, ymin: float, ymax: float, **kwargs
    ) -> Setup:
        """Build a setup whose workspace is the rectangle ``[xmin, xmax] x [ymin, ymax]``."""
        verts = np.array(
            [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=float
        )
        return cls(name=name, vertices=verts, box=(xmin, xmax, ymin, ymax), **kwargs)

    @property
    def u2_max(self) -> float:
        """Bound of ``D`` (11): ``|u2| <= eta pi / dt``."""
        return self.eta * math.pi / self.dt

    def in_workspace(self, p: np.ndarray, tol: float = 0.0) -> bool:
        """Whether the position ``p`` (2,) lies in ``C`` up to ``tol``."""
        return bool(np.all(self.A @ np.asarray(p, dtype=float)[:2] <= self.bvec + tol))


def polygon_halfspaces(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Halfspace form ``A p <= b`` (unit-norm rows) of a convex polygon with CCW vertices."""
    v = np.asarray(vertices, dtype=float)
    e = np.roll(v, -1, axis=0) - v
    normals = np.stack([e[:, 1], -e[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    b = np.sum(normals * v, axis=1)
    # convexity check: every vertex inside every halfspace
    if np.any(normals @ v.T > b[:, None] + 1e-9):
        raise ValueError("workspace polygon must be convex")
    return normals, b


def _core_setup(name: str) -> Setup:
    """The setup ``name`` as defined once in the Rust core (``tmpc.setup``): only its data is
    taken from tmpc; the formulation here stays independent."""
    import tmpc

    p = tmpc.setup(name)
    v = np.asarray(p["vertices"], dtype=float)
    is_box = len(v) == 4 and len(set(v[:, 0])) == 2 and len(set(v[:, 1])) == 2
    return Setup(
        name=name,
        robot=Robot(
            wheel_diameter=p["wheel_diameter"],
            track_width=p["track_width"],
            omega_max=p["omega_max"],
        ),
        dt=p["dt"],
        eta=p["eta"],
        Q=np.asarray(p["Q"]),
        R=np.asarray(p["R"]),
        beta=p["beta"],
        target=np.asarray(p["target"]),
        vertices=v,
        box=(
            (float(v[:, 0].min()), float(v[:, 0].max()), float(v[:, 1].min()), float(v[:, 1].max()))
            if is_box
            else None
        ),
    )


def paper_setup() -> Setup:
    """Section VI of the paper: ``b = d = 0.1``, ``omega_max = 5``, ``dt = 0.5``,
    ``C = [-2, 2]^2``, ``eta = 0.75``, ``Q = diag(1, 1, 0.2)``, ``R = diag(1.5, 0.5)``,
    ``beta = 10``, ``x* = (1.5, 1.5, 0)`` (``tmpc.setup("paper")``)."""
    return _core_setup("paper")


def paper_starts() -> list[np.ndarray]:
    """The three initial states (26) of Section VI."""
    return [
        np.array([-1.5, 1.5, 0.5 * math.pi]),
        np.array([-1.5, -1.5, math.pi]),
        np.array([1.5, -1.5, 0.0]),
    ]


#: Horizon used with :func:`second_setup`.
SECOND_HORIZON = 3


def second_setup() -> Setup:
    """A second, deliberately different problem (not from the paper).

    * robot: wheel diameter ``d = 0.15``, track width ``b = 0.3``, ``omega_max = 8``
      (so ``|u1| <= 0.6`` m/s, ``|u2| <= 4`` rad/s under ``U``);
    * ``dt = 0.3`` s, ``eta = 0.6`` (``|u2| <= 2 pi`` rad/s under ``D``);
    * workspace ``C``: the convex pentagon with vertices
      ``(-3, -1), (1, -1), (1.5, 0.8), (0, 2), (-3, 1.5)``;
    * target ``x* = (0.5, 0.5, pi/4)`` (a non-zero heading, so ``E`` is not centred at 0);
    * ``Q = diag(1, 2, 0.3)``, ``R = diag(1, 0.2)``, ``beta = 20``;
    * horizon :data:`SECOND_HORIZON` ``= 3``; starts from :func:`random_starts`.
    """
    return _core_setup("pentagon")


def random_starts(
    setup: Setup, n: int, seed: int = 20240611, margin: float = 0.0
) -> list[np.ndarray]:
    """``n`` start states drawn uniformly from ``X ∩ E`` with a fixed seed.

    Positions are uniform in ``C`` shrunk by ``margin`` (rejection sampling from the bounding
    box), headings uniform in ``[x3* - pi, x3* + pi]``.
    """
    rng = np.random.default_rng(seed)
    lo = setup.vertices.min(axis=0)
    hi = setup.vertices.max(axis=0)
    out: list[np.ndarray] = []
    while len(out) < n:
        p = rng.uniform(lo, hi)
        if np.all(setup.A @ p <= setup.bvec - margin):
            th = setup.target[2] + rng.uniform(-math.pi, math.pi)
            out.append(np.array([p[0], p[1], th]))
    return out


# --------------------------------------------------------------------------------------
# Model, auxiliary point, cost (numpy and CasADi)
# --------------------------------------------------------------------------------------


def _is_casadi(*args) -> bool:
    # by the type's module, so that numpy arguments never import casadi
    return any(type(a).__module__.split(".")[0] == "casadi" for a in args)


def sinc(a):
    """``sin(a)/a`` with value 1 at 0; smooth (Taylor series for ``|a| < 0.05``).

    Works on floats, numpy arrays and CasADi SX/MX expressions.
    """
    if _is_casadi(a):
        small = ca.fabs(a) < _TAYLOR_THRESHOLD
        safe = ca.if_else(small, _TAYLOR_THRESHOLD, a)
        a2 = a * a
        series = 1 - a2 / 6 * (
            1 - a2 / 20 * (1 - a2 / 42 * (1 - a2 / 72 * (1 - a2 / 110)))
        )
        return ca.if_else(small, series, ca.sin(safe) / safe)
    a = np.asarray(a, dtype=float)
    a2 = a * a
    series = 1 - a2 / 6 * (1 - a2 / 20 * (1 - a2 / 42 * (1 - a2 / 72 * (1 - a2 / 110))))
    small = np.abs(a) < _TAYLOR_THRESHOLD
    safe = np.where(small, 1.0, a)
    out = np.where(small, series, np.sin(safe) / safe)
    return out if out.ndim else float(out)


# Taylor coefficients of tan(a)/a in powers of a^2 (radius of convergence pi/2).
_TANC_COEFFS = (
    1.0,
    1.0 / 3.0,
    2.0 / 15.0,
    17.0 / 315.0,
    62.0 / 2835.0,
    1382.0 / 155925.0,
    21844.0 / 6081075.0,
)


def tanc(a):
    """``tan(a)/a`` with value 1 at 0, for ``|a| < pi/2``; smooth (Taylor series near 0).

    Works on floats, numpy arrays and CasADi SX/MX expressions.
    """
    if _is_casadi(a):
        small = ca.fabs(a) < _TAYLOR_THRESHOLD
        safe = ca.if_else(small, _TAYLOR_THRESHOLD, a)
        a2 = a * a
        series = 0
        for c in reversed(_TANC_COEFFS):
            series = series * a2 + c
        return ca.if_else(small, series, ca.tan(safe) / safe)
    a = np.asarray(a, dtype=float)
    a2 = a * a
    series = np.zeros_like(a)
    for c in reversed(_TANC_COEFFS):
        series = series * a2 + c
    small = np.abs(a) < _TAYLOR_THRESHOLD
    safe = np.where(small, 1.0, a)
    out = np.where(small, series, np.tan(safe) / safe)
    return out if out.ndim else float(out)


def xi(t, x, u):
    """Exact solution (6)/(7) of (1) at time ``t`` from state ``x`` under constant input ``u``.

    ``xi(t) = x + (t u1 sinc(t u2/2) cos(x3 + t u2/2), t u1 sinc(t u2/2) sin(x3 + t u2/2), t u2)``.
    numpy: ``x`` (3,), ``u`` (2,), scalar ``t`` -> (3,); CasADi expressions -> a 3x1 expression.
    """
    if _is_casadi(t, x, u):
        h = t * u[1] / 2
        s = t * u[0] * sinc(h)
        return ca.vertcat(
            x[0] + s * ca.cos(x[2] + h), x[1] + s * ca.sin(x[2] + h), x[2] + t * u[1]
        )
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    h = t * u[1] / 2
    s = t * u[0] * sinc(h)
    return np.array(
        [x[0] + s * math.cos(x[2] + h), x[1] + s * math.sin(x[2] + h), x[2] + t * u[1]]
    )


def f(setup: Setup, x, u):
    """Discrete-time model ``f(x, u) = xi(dt, x, u)`` (numpy or CasADi)."""
    return xi(setup.dt, x, u)


def g_point(setup: Setup, x, u):
    """Auxiliary point (12): ``(x1, x2) + (dt u1 / 2) tanc(dt u2 / 2) (cos x3, sin x3)``."""
    dt = setup.dt
    if _is_casadi(x, u):
        s = dt * u[0] / 2 * tanc(dt * u[1] / 2)
        return ca.vertcat(x[0] + s * ca.cos(x[2]), x[1] + s * ca.sin(x[2]))
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    s = dt * u[0] / 2 * tanc(dt * u[1] / 2)
    return np.array([x[0] + s * math.cos(x[2]), x[1] + s * math.sin(x[2])])


def stage_cost(setup: Setup, x, u):
    """Stage cost (8), ``int_0^dt ||xi(t,x,u) - x*||_Q^2 dt + dt ||u||_R^2``.

    The integral is evaluated by 10-point Gauss-Legendre quadrature on ``[0, dt]``; the
    integrand is a trigonometric polynomial in ``t`` of low frequency (``|u2| dt <= eta pi``
    under ``D``), for which this is exact to rounding (see the tests against scipy's quad).
    numpy or CasADi.
    """
    dt = setup.dt
    Q = setup.Q
    R = setup.R
    xs = setup.target
    cas = _is_casadi(x, u)
    acc = 0
    for s, w in zip(_GL_NODES, _GL_WEIGHTS):
        t = dt * (s + 1) / 2
        e = xi(t, x, u) - (ca.DM(xs) if cas else xs)
        acc = acc + w * (ca.bilin(ca.DM(Q), e, e) if cas else float(e @ Q @ e))
    integral = dt / 2 * acc
    if cas:
        return integral + dt * ca.bilin(ca.DM(R), u, u)
    u = np.asarray(u, dtype=float)
    return integral + dt * float(u @ R @ u)


def stage_cost_phi(setup: Setup, x, u):
    """Adapted stage cost of the terminal steps, ``l_phi = l + beta dt ||u||_R^2``."""
    if _is_casadi(x, u):
        return stage_cost(setup, x, u) + setup.beta * setup.dt * ca.bilin(
            ca.DM(setup.R), u, u
        )
    u = np.asarray(u, dtype=float)
    return stage_cost(setup, x, u) + setup.beta * setup.dt * float(u @ setup.R @ u)


def simulate(setup: Setup, x0, u) -> np.ndarray:
    """States ``x_0..x_M`` (M+1, 3) of the exact model from ``x0`` under inputs ``u`` (M, 2)."""
    u = np.asarray(u, dtype=float).reshape(-1, 2)
    x = np.empty((u.shape[0] + 1, 3))
    x[0] = np.asarray(x0, dtype=float)
    for k in range(u.shape[0]):
        x[k + 1] = f(setup, x[k], u[k])
    return x


def total_cost(setup: Setup, horizon: int, x, u) -> float:
    """Objective of (18) for states ``x`` (M+1, 3) and inputs ``u`` (M, 2), ``M = horizon + 4``."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    tot = 0.0
    for k in range(u.shape[0]):
        tot += (
            stage_cost(setup, x[k], u[k])
            if k < horizon
            else stage_cost_phi(setup, x[k], u[k])
        )
    return tot


def constraint_violation(setup: Setup, horizon: int, x0, u, x) -> dict:
    """Largest violation (>= 0) of each constraint family of (18), evaluated with numpy.

    Keys: ``initial`` (``x_0 = x0``), ``dynamics`` (``x_{k+1} = f(x_k, u_k)``), ``terminal``
    (``x_M = x*``), ``U`` (``k < N``), ``D`` (all ``k``), ``C`` (``x_1..x_{M-1}``), ``E``
    (``x_1..x_{M-1}``), ``g`` (``g(x_k, u_k)``, all ``k``), and ``max`` over all of them.
    """
    u = np.asarray(u, dtype=float).reshape(-1, 2)
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    M = horizon + 4
    if u.shape[0] != M or x.shape[0] != M + 1:
        raise ValueError(f"expected u ({M},2) and x ({M + 1},3)")
    rob = setup.robot
    viol = {
        "initial": float(np.max(np.abs(x[0] - np.asarray(x0, dtype=float)))),
        "dynamics": max(
            float(np.max(np.abs(x[k + 1] - f(setup, x[k], u[k])))) for k in range(M)
        ),
        "terminal": float(np.max(np.abs(x[M] - setup.target))),
        "U": max(
            0.0,
            max(
                2 * abs(u[k, 0]) + rob.track_width * abs(u[k, 1]) - rob.speed_bound
                for k in range(horizon)
            ),
        ),
        "D": max(0.0, float(np.max(np.abs(u[:, 1]) - setup.u2_max))),
        "C": max(
            0.0,
            max(float(np.max(setup.A @ x[k, :2] - setup.bvec)) for k in range(1, M)),
        ),
        "E": max(0.0, float(np.max(np.abs(x[1:M, 2] - setup.target[2]) - math.pi))),
        "g": max(
            0.0,
            max(
                float(np.max(setup.A @ g_point(setup, x[k], u[k]) - setup.bvec))
                for k in range(M)
            ),
        ),
    }
    viol["max"] = max(viol.values())
    return viol


# --------------------------------------------------------------------------------------
# Initial guesses (Lemma 2 maneuvers)
# --------------------------------------------------------------------------------------


def maneuvers(setup: Setup, xs) -> list[dict]:
    """Terminal maneuvers of the Lemma 2 proof from state ``xs`` to ``x*``.

    For every ``gamma_j = atan2(x2* - x2, x1* - x1) + j pi`` within ``pi`` of ``x3*`` (so every
    heading on the way stays in ``E``) the robot (i) rotates from ``x3`` to ``gamma_j``, (ii)
    drives straight to the target position in one step (forward for even ``j``, backward for
    odd ``j``), (iii) rotates to ``x3*``. A rotation that does not fit in one step of ``D`` is
    split into two equal halves; both placements of the split (first or second rotation) are
    returned when every step is in ``D``. Unlike (28a) of the proof, the first rotation may
    exceed ``pi`` (up to ``2 eta pi``), which gives the turn "the other way round" when it is
    shorter in cost.

    Returns:
        A list of dicts with keys ``u`` ((4, 2) inputs), ``direction`` (+1 forward, -1 backward),
        ``split`` (``"first"`` or ``"second"``), and ``segments`` (``(rot1, dist, rot2)``:
        rotation angles in rad and signed distance in m).
    """
    xs = np.asarray(xs, dtype=float)
    xt = setup.target
    dt = setup.dt
    lim = setup.eta * math.pi + 1e-12
    dx, dy = xt[0] - xs[0], xt[1] - xs[1]
    delta = math.hypot(dx, dy)
    gamma0 = math.atan2(dy, dx)
    out = []
    seen = set()
    for j in range(-4, 5):
        gam = gamma0 + j * math.pi
        # gamma must lie in E; the rotation from x3 to gamma may exceed pi when it is split
        # into two steps (the split checks below), unlike in (28a)
        if abs(gam - xt[2]) > math.pi + 1e-12:
            continue
        direction = 1 if j % 2 == 0 else -1
        r1 = gam - xs[2]
        r2 = xt[2] - gam
        dist = direction * delta
        drive = [dist / dt, 0.0]
        for split in ("first", "second"):
            if split == "first":
                rows = [[0.0, r1 / 2 / dt], [0.0, r1 / 2 / dt], drive, [0.0, r2 / dt]]
                ok = abs(r1) / 2 <= lim and abs(r2) <= lim
            else:
                rows = [[0.0, r1 / dt], drive, [0.0, r2 / 2 / dt], [0.0, r2 / 2 / dt]]
                ok = abs(r1) <= lim and abs(r2) / 2 <= lim
            key = (round(r1, 12), round(dist, 12), split)
            if ok and key not in seen:
                seen.add(key)
                out.append(
                    {
                        "u": np.array(rows),
                        "direction": direction,
                        "split": split,
                        "segments": (r1, dist, r2),
                    }
                )
    return out


def _spread_maneuver(setup: Setup, segments, n_steps: int) -> np.ndarray | None:
    """The path of a maneuver driven over ``n_steps`` steps (Lemma 4: same path, slower).

    Steps are allotted to the three segments roughly in proportion to the time each needs at
    the ``U`` limit, at least one per non-trivial segment and enough for ``D``.
    """
    r1, dist, r2 = segments
    rob = setup.robot
    lim = setup.eta * math.pi
    need = [
        abs(r1) * rob.track_width / rob.speed_bound,
        2 * abs(dist) / rob.speed_bound,
        abs(r2) * rob.track_width / rob.speed_bound,
    ]
    min_steps = [
        math.ceil(abs(r1) / lim - 1e-12) if abs(r1) > 1e-12 else 0,
        1 if abs(dist) > 1e-12 else 0,
        math.ceil(abs(r2) / lim - 1e-12) if abs(r2) > 1e-12 else 0,
    ]
    if sum(min_steps) > n_steps:
        return None
    total = sum(need)
    if total <= 0:
        return np.zeros((n_steps, 2))
    alloc = list(min_steps)
    for _ in range(n_steps - sum(alloc)):
        # give the next step to the segment whose per-step effort is largest
        i = max(
            range(3), key=lambda s: need[s] / max(alloc[s], 1e-9) if need[s] > 0 else -1
        )
        alloc[i] += 1
    rows = []
    dt = setup.dt
    for seg, (val, n) in enumerate(zip(segments, alloc)):
        for _ in range(n):
            rows.append([val / n / dt, 0.0] if seg == 1 else [0.0, val / n / dt])
    rows += [[0.0, 0.0]] * (n_steps - len(rows))
    return np.array(rows)


def initial_guesses(
    setup: Setup, horizon: int, x0, n_random: int = 0, seed: int = 0
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Initial guesses ``(label, u (M,2), x (M+1,3))`` for a cold solve of (18) from ``x0``.

    Structured guesses, all feasible for (18):

    * ``zeros+maneuver``: ``N`` zero inputs, then a 4-step maneuver of :func:`maneuvers`
      (forward and backward, both rotation splits) -- the sequence (24) of Theorem 6;

    and, not necessarily feasible, ``spread``: the path of each maneuver driven over all
    ``M`` steps (slower, Lemma 4). Then ``n_random`` random perturbations of the structured
    guesses (Gaussian noise on the inputs, states re-simulated; seeded by ``seed``).
    """
    x0 = np.asarray(x0, dtype=float)
    M = horizon + 4
    out = []
    mans = maneuvers(setup, x0)
    for m in mans:
        u = np.vstack([np.zeros((horizon, 2)), m["u"]])
        tag = f"zeros+maneuver[{'fwd' if m['direction'] > 0 else 'bwd'},{m['split']}]"
        out.append((tag, u, simulate(setup, x0, u)))
    spread_seen = set()
    for m in mans:
        key = (round(m["segments"][0], 9), round(m["segments"][1], 9))
        if key in spread_seen:
            continue
        spread_seen.add(key)
        u = _spread_maneuver(setup, m["segments"], M)
        if u is not None:
            tag = f"spread[{'fwd' if m['direction'] > 0 else 'bwd'}]"
            out.append((tag, u, simulate(setup, x0, u)))
    if n_random > 0 and out:
        rng = np.random.default_rng(seed)
        scale = np.array([0.5 * setup.robot.speed_bound, 0.3 * setup.u2_max])
        base = list(out)
        for i in range(n_random):
            _, ub, _ = base[i % len(base)]
            u = ub + rng.normal(size=ub.shape) * scale
            u[:, 1] = np.clip(u[:, 1], -0.95 * setup.u2_max, 0.95 * setup.u2_max)
            out.append((f"random[{i}]", u, simulate(setup, x0, u)))
    return out


def shift_solution(setup: Setup, u, x, x_new) -> tuple[np.ndarray, np.ndarray]:
    """Warm-start guess for the next MPC step from the previous solution ``(u, x)``.

    Inputs are shifted by one and a zero input is appended (it keeps the robot at ``x*``,
    so the terminal equality stays satisfied); states are shifted, the last one repeated, and
    the first replaced by the measured state ``x_new``.
    """
    u = np.asarray(u, dtype=float)
    x = np.asarray(x, dtype=float)
    us = np.vstack([u[1:], np.zeros((1, 2))])
    xs = np.vstack([np.asarray(x_new, dtype=float)[None, :], x[2:], x[-1:]])
    return us, xs


# --------------------------------------------------------------------------------------
# The NLP
# --------------------------------------------------------------------------------------


class SolveResult(NamedTuple):
    """Result of :meth:`CasadiOCP.solve`; unpacks as ``cost, u, x, iterations, success``.

    Attributes:
        cost: objective value of (18) at the returned point.
        u: inputs (M, 2).
        x: states (M+1, 3).
        iterations: solver iterations.
        success: solver reported success *and* the point satisfies (18) to 1e-6.
        status: the solver's return status string.
        solve_time: wall time of the solver call in seconds.
        violation: largest violation of a constraint of (18) (:func:`constraint_violation`).
    """

    cost: float
    u: np.ndarray
    x: np.ndarray
    iterations: int
    success: bool
    status: str = ""
    solve_time: float = 0.0
    violation: float = float("inf")

    @property
    def feasible(self) -> bool:
        """Whether the point satisfies every constraint of (18) to 1e-6."""
        return bool(self.violation <= 1e-6 and math.isfinite(self.cost))


def _default_options(solver: str, max_iter: int) -> tuple[str, dict]:
    if solver == "ipopt":
        return "ipopt", {
            "print_time": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "tol": 1e-10,
                "constr_viol_tol": 1e-10,
                "dual_inf_tol": 1e-10,
                "compl_inf_tol": 1e-10,
                "acceptable_tol": 1e-8,
                "acceptable_iter": 5,
                "bound_relax_factor": 0.0,
                "max_iter": max_iter,
                "linear_solver": "mumps",
            },
        }
    if solver == "fatrop":
        return "fatrop", {
            "print_time": False,
            "structure_detection": "auto",
            "debug": False,
            "fatrop": {
                "print_level": 0,
                "tol": 1e-9,
                "constr_viol_tol": 1e-10,
                "max_iter": max_iter,
            },
        }
    if solver in ("sqpmethod", "sqpmethod-convexified"):
        opts = {
            "print_time": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "qpsol": "qrqp",
            "qpsol_options": {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": False,
                "max_iter": 200,
            },
            "hessian_approximation": "exact",
            "tol_pr": 1e-10,
            "tol_du": 1e-10,
            "max_iter": min(max_iter, 100),
            "max_iter_ls": 20,
            "error_on_fail": False,
        }
        if solver == "sqpmethod-convexified":
            opts["convexify_strategy"] = "eigen-clip"
            opts["convexify_margin"] = 1e-6
            opts["tol_du"] = 1e-8
        return "sqpmethod", opts
    raise ValueError(f"unknown solver {solver!r}; expected one of {SOLVERS}")


#: Relative amount by which inequality bounds are tightened for FATROP (see CasadiOCP).
FATROP_BOUND_SHRINK = 1.05e-8


def _shrink(
    lb: np.ndarray, ub: np.ndarray, rel: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tighten finite, non-equal bounds by ``rel * max(1, |bound|)``."""
    lb = lb.copy()
    ub = ub.copy()
    ineq = lb < ub
    fl = ineq & np.isfinite(lb)
    fu = ineq & np.isfinite(ub)
    lb[fl] += rel * np.maximum(1.0, np.abs(lb[fl]))
    ub[fu] -= rel * np.maximum(1.0, np.abs(ub[fu]))
    return lb, ub


class CasadiOCP:
    """OCP (18) for one setup and horizon, built once as a CasADi ``nlpsol``.

    Args:
        setup: problem data.
        horizon: ``N >= 1``.
        solver: ``"ipopt"``, ``"fatrop"`` or ``"sqpmethod"`` (configurations in the module
            docstring).
        max_iter: iteration limit of the solver.
        options: if given, replaces the default nlpsol options entirely.

    The NLP is symbolic in SX; ``x_0`` enters only through variable bounds, so :meth:`solve`
    reuses the same solver object for every start state.
    """

    def __init__(
        self,
        setup: Setup,
        horizon: int,
        solver: str = "ipopt",
        max_iter: int = 500,
        options: dict | None = None,
        pin: str | None = None,
        inputs: str | None = None,
    ):
        if horizon < 1:
            raise ValueError("horizon must be >= 1")
        self.setup = setup
        self.horizon = int(horizon)
        self.M = self.horizon + 4
        self.solver_name = solver
        if pin is None:
            pin = "constraints" if solver == "fatrop" else "bounds"
        if pin not in ("bounds", "constraints"):
            raise ValueError("pin must be 'bounds' or 'constraints'")
        self.pin = pin
        if inputs is None:
            inputs = "wheels" if solver == "fatrop" else "speeds"
        if inputs not in ("speeds", "wheels"):
            raise ValueError("inputs must be 'speeds' or 'wheels'")
        self.inputs = inputs
        b = setup.robot.track_width
        # wheels: v = T_inv u = (2 u1 + b u2, 2 u1 - b u2) = d (omega_2, omega_1), see (2)
        self._T = np.array([[0.25, 0.25], [0.5 / b, -0.5 / b]])
        self._Tinv = np.array([[2.0, b], [2.0, -b]])
        self._build(solver, max_iter, options)

    # layout: w = [x_0, u_0, x_1, u_1, ..., x_{M-1}, u_{M-1}, x_M]
    def _xi(self, k: int) -> slice:
        return slice(5 * k, 5 * k + 3)

    def _ui(self, k: int) -> slice:
        return slice(5 * k + 3, 5 * k + 5)

    def _build(self, solver: str, max_iter: int, options: dict | None) -> None:
        s = self.setup
        N, M = self.horizon, self.M
        rob = s.robot
        nw = 5 * M + 3
        w = ca.SX.sym("w", nw)
        X = [w[self._xi(k)] for k in range(M + 1)]
        if self.inputs == "speeds":
            U = [w[self._ui(k)] for k in range(M)]
        else:
            U = [ca.mtimes(ca.DM(self._T), w[self._ui(k)]) for k in range(M)]
        A = ca.DM(s.A)
        bvec = s.bvec
        J = 0
        g, lbg, ubg, eq, kind = [], [], [], [], []
        for k in range(M):
            xk, uk = X[k], U[k]
            J = J + (stage_cost(s, xk, uk) if k < N else stage_cost_phi(s, xk, uk))
            # gap closing: x_{k+1} = f(x_k, u_k)
            g.append(X[k + 1] - f(s, xk, uk))
            lbg += [0.0] * 3
            ubg += [0.0] * 3
            eq += [True] * 3
            kind += ["dynamics"] * 3
            if k == 0 and self.pin == "constraints":
                # x_0 = given start, as a stage-0 equality (bounds set in solve())
                self._g_x0 = slice(len(lbg), len(lbg) + 3)
                g.append(xk)
                lbg += [0.0] * 3
                ubg += [0.0] * 3
                eq += [True] * 3
                kind += ["initial"] * 3
            # (12): g(x_k, u_k) in C for all k
            g.append(ca.mtimes(A, g_point(s, xk, uk)))
            lbg += [-np.inf] * len(bvec)
            ubg += list(bvec)
            eq += [False] * len(bvec)
            kind += ["g"] * len(bvec)
            # (3): x_k in C for k = 1..M-1 (x_0 is given)
            if k >= 1:
                g.append(ca.mtimes(A, xk[0:2]))
                lbg += [-np.inf] * len(bvec)
                ubg += list(bvec)
                eq += [False] * len(bvec)
                kind += ["C"] * len(bvec)
            # (4): u_k in U for k < N, as |2 u1 + b u2| <= d w and |2 u1 - b u2| <= d w
            # (variable bounds when the inputs are wheel speeds)
            if k < N and self.inputs == "speeds":
                g.append(
                    ca.vertcat(
                        2 * uk[0] + rob.track_width * uk[1],
                        2 * uk[0] - rob.track_width * uk[1],
                    )
                )
                lbg += [-rob.speed_bound] * 2
                ubg += [rob.speed_bound] * 2
                eq += [False, False]
                kind += ["U", "U"]
            # (11): u_k in D, a linear constraint when the inputs are wheel speeds
            if self.inputs == "wheels":
                g.append(uk[1])
                lbg.append(-s.u2_max)
                ubg.append(s.u2_max)
                eq.append(False)
                kind.append("D")
        if self.pin == "constraints":
            # x_M = x* as an equality on the last stage
            g.append(X[M])
            lbg += list(s.target)
            ubg += list(s.target)
            eq += [True] * 3
            kind += ["terminal"] * 3
        self._lbg = np.array(lbg)
        self._ubg = np.array(ubg)
        lbw = np.full(nw, -np.inf)
        ubw = np.full(nw, np.inf)
        wkind = ["free"] * nw
        for k in range(M):
            if self.inputs == "speeds":
                # (11): u_k in D for every k
                lbw[5 * k + 4] = -s.u2_max
                ubw[5 * k + 4] = s.u2_max
                wkind[5 * k + 4] = "D"
            elif k < N:
                # (4): |d omega_i| <= d omega_max for k < N
                lbw[self._ui(k)] = -rob.speed_bound
                ubw[self._ui(k)] = rob.speed_bound
                wkind[5 * k + 3 : 5 * k + 5] = ["U", "U"]
        for k in range(1, M):
            # (14): |x3 - x3*| <= pi for k = 1..M-1
            lbw[5 * k + 2] = s.target[2] - math.pi
            ubw[5 * k + 2] = s.target[2] + math.pi
            wkind[5 * k + 2] = "E"
        if self.pin == "bounds":
            lbw[self._xi(M)] = s.target  # x_M = x*
            ubw[self._xi(M)] = s.target
            wkind[self._xi(M)] = ["terminal"] * 3
            wkind[self._xi(0)] = ["initial"] * 3
        self._gkind = np.array(kind)
        self._wkind = np.array(wkind)
        self._lbw = lbw
        self._ubw = ubw
        nlp = {"x": w, "f": J, "g": ca.vertcat(*g)}
        plugin, opts = (
            _default_options(solver, max_iter) if options is None else (solver, options)
        )
        if plugin == "fatrop":
            # FATROP relaxes every inequality bound by about 1e-8 * max(1, |bound|) (it has no
            # bound_relax_factor option); shrink the inequality bounds by that much so that its
            # solutions satisfy the original constraints of (18).
            self._lbg, self._ubg = _shrink(self._lbg, self._ubg, FATROP_BOUND_SHRINK)
            self._lbw, self._ubw = _shrink(self._lbw, self._ubw, FATROP_BOUND_SHRINK)
        if plugin == "fatrop":
            opts = dict(opts)
            opts.setdefault("equality", eq)
        self._nlp_fn = ca.Function("nlp_fg", [w], [J, ca.vertcat(*g)])
        self.solver = ca.nlpsol(f"ocp18_{solver}", plugin, nlp, opts)
        self._fallback = None
        if solver == "sqpmethod" and options is None:
            _, fopts = _default_options("sqpmethod-convexified", max_iter)
            self._fallback = ca.nlpsol(
                "ocp18_sqpmethod_convexified", "sqpmethod", nlp, fopts
            )

    def pack(self, u, x) -> np.ndarray:
        """Stack inputs (M, 2) and states (M+1, 3) into the decision vector ``w``."""
        u = np.asarray(u, dtype=float).reshape(self.M, 2)
        x = np.asarray(x, dtype=float).reshape(self.M + 1, 3)
        w = np.empty(5 * self.M + 3)
        if self.inputs == "wheels":
            u = u @ self._Tinv.T
        for k in range(self.M):
            w[self._xi(k)] = x[k]
            w[self._ui(k)] = u[k]
        w[self._xi(self.M)] = x[self.M]
        return w

    def unpack(self, w) -> tuple[np.ndarray, np.ndarray]:
        """Split a decision vector into inputs (M, 2) and states (M+1, 3)."""
        w = np.asarray(w, dtype=float).ravel()
        u = np.array([w[self._ui(k)] for k in range(self.M)])
        if self.inputs == "wheels":
            u = u @ self._T.T
        x = np.array([w[self._xi(k)] for k in range(self.M + 1)])
        return u, x

    def nlp_violation(self, x0, u, x) -> dict:
        """Violation of the NLP's own constraints (rows and bounds) at ``(u, x)``, by family.

        Evaluates exactly what the solver sees (after the FATROP bound tightening), so tests
        can check that the NLP encodes every constraint of (18). Keys as in
        :func:`constraint_violation` (``initial``, ``dynamics``, ``terminal``, ``U``, ``D``,
        ``C``, ``E``, ``g``) plus ``max``.
        """
        w = self.pack(u, x)
        _, gv = self._nlp_fn(w)
        gv = np.array(gv).ravel()
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        lbw, ubw = self._lbw.copy(), self._ubw.copy()
        x0 = np.asarray(x0, dtype=float).reshape(3)
        if self.pin == "bounds":
            lbw[self._xi(0)] = x0
            ubw[self._xi(0)] = x0
        else:
            lbg[self._g_x0] = x0
            ubg[self._g_x0] = x0
        vg = np.maximum(np.maximum(lbg - gv, gv - ubg), 0.0)
        vw = np.maximum(np.maximum(lbw - w, w - ubw), 0.0)
        out = {}
        for name in ("initial", "dynamics", "terminal", "U", "D", "C", "E", "g"):
            parts = [vg[self._gkind == name], vw[self._wkind == name]]
            out[name] = float(max((np.max(p) for p in parts if p.size), default=0.0))
        out["max"] = max(out.values())
        return out

    def default_guess(self, x0) -> tuple[np.ndarray, np.ndarray]:
        """The first structured guess of :func:`initial_guesses` (``N`` zeros + maneuver)."""
        _, u, x = initial_guesses(self.setup, self.horizon, x0)[0]
        return u, x

    def solve(self, x0, guess=None) -> SolveResult:
        """Solve (18) from the start ``x0`` (3,).

        Args:
            x0: start state, should lie in ``X ∩ E``.
            guess: ``None`` (use :meth:`default_guess`), an input array (M, 2) (states are
                simulated from ``x0``), or a tuple ``(u (M,2), x (M+1,3))``.

        Returns:
            A :class:`SolveResult` (unpacks as ``cost, u, x, iterations, success``).
        """
        x0 = np.asarray(x0, dtype=float).reshape(3)
        if guess is None:
            u0, xg = self.default_guess(x0)
        elif isinstance(guess, tuple):
            u0, xg = guess
        else:
            u0 = np.asarray(guess, dtype=float).reshape(self.M, 2)
            xg = simulate(self.setup, x0, u0)
        xg = np.array(xg, dtype=float).reshape(self.M + 1, 3)
        xg[0] = x0
        xg[-1] = self.setup.target
        w0 = self.pack(u0, xg)
        # keep the guess inside the variable bounds (interior-point solvers require it)
        w0 = np.clip(w0, self._lbw, self._ubw)
        lbw = self._lbw.copy()
        ubw = self._ubw.copy()
        lbg = self._lbg
        ubg = self._ubg
        if self.pin == "bounds":
            lbw[self._xi(0)] = x0
            ubw[self._xi(0)] = x0
        else:
            lbg = lbg.copy()
            ubg = ubg.copy()
            lbg[self._g_x0] = x0
            ubg[self._g_x0] = x0
        t0 = time.perf_counter()
        w, cost, ok, status, iters = self._run(self.solver, w0, lbw, ubw, lbg, ubg, x0)
        if not ok and self._fallback is not None:
            # sqpmethod phase 2: convexified SQP from a slightly perturbed guess (CasADi's
            # eigen-clip can fail on the exact zeros of the structured guesses), then
            # phase 3: exact-Hessian SQP again from its result, for fast local convergence.
            wp = np.clip(w0 + 1e-7 * np.sin(np.arange(w0.size) + 1.0), lbw, ubw)
            w1, c1, ok1, st1, it1 = self._run(
                self._fallback, wp, lbw, ubw, lbg, ubg, x0
            )
            iters += it1
            if np.all(np.isfinite(w1)):
                w2, c2, ok2, st2, it2 = self._run(
                    self.solver, w1, lbw, ubw, lbg, ubg, x0
                )
                iters += it2
                if ok2 or not ok1:
                    w, cost, ok, status = w2, c2, ok2, "convexified+exact: " + st2
                else:
                    w, cost, ok, status = w1, c1, ok1, "convexified: " + st1
        elapsed = time.perf_counter() - t0
        u, x = self.unpack(w)
        if np.all(np.isfinite(w)) and math.isfinite(cost):
            viol = constraint_violation(self.setup, self.horizon, x0, u, x)["max"]
        else:
            viol = float("inf")
        return SolveResult(cost, u, x, iters, ok, status, elapsed, viol)

    def _run(self, fn, w0, lbw, ubw, lbg, ubg, x0):
        """One solver call; returns ``(w, cost, success, status, iterations)``."""
        res = fn(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        try:
            stats = fn.stats()
        except RuntimeError:  # sqpmethod's stats() can fail after a QP failure
            stats = {"return_status": "stats unavailable", "success": False}
        w = np.array(res["x"]).ravel()
        cost = float(res["f"])
        status = str(stats.get("return_status", ""))
        ok = bool(stats.get("success", False))
        if np.all(np.isfinite(w)) and math.isfinite(cost):
            u, x = self.unpack(w)
            viol = constraint_violation(self.setup, self.horizon, x0, u, x)["max"]
        else:
            viol = np.inf
        return w, cost, ok and viol <= 1e-6, status, int(stats.get("iter_count", -1))


# --------------------------------------------------------------------------------------
# Multistart
# --------------------------------------------------------------------------------------


class MultistartResult(NamedTuple):
    """Result of :func:`best_cold`.

    Attributes:
        best: the best successful :class:`SolveResult` (``None`` if every start failed).
        label: label of the initial guess that produced ``best``.
        values: ``(label, cost, success)`` for every start, in order.
        plain: the result from the plain guess (the first ``zeros+maneuver`` guess).
        results: every :class:`SolveResult`, in the order of ``values``.
    """

    best: SolveResult | None
    label: str
    values: list
    plain: SolveResult | None
    results: list


def best_cold(
    setup: Setup,
    horizon: int,
    x0,
    solver: str = "ipopt",
    n_random: int = 8,
    seed: int = 0,
    ocp: CasadiOCP | None = None,
) -> MultistartResult:
    """Best cold value ``V_N(x0)`` over many starts (structured guesses + random perturbations).

    Args:
        setup, horizon, x0: the problem.
        solver: CasADi solver name (ignored if ``ocp`` is given).
        n_random: number of randomly perturbed guesses added to the structured ones.
        seed: seed of the perturbations.
        ocp: a prebuilt :class:`CasadiOCP` to reuse.
    """
    if ocp is None:
        ocp = CasadiOCP(setup, horizon, solver)
    best = None
    label = ""
    values = []
    results = []
    plain = None
    for i, (lab, u, x) in enumerate(
        initial_guesses(setup, horizon, x0, n_random, seed)
    ):
        r = ocp.solve(x0, (u, x))
        values.append((lab, r.cost, r.success))
        results.append(r)
        if i == 0:
            plain = r
        if r.success and (best is None or r.cost < best.cost):
            best, label = r, lab
    return MultistartResult(best, label, values, plain, results)


# --------------------------------------------------------------------------------------
# Closed loop
# --------------------------------------------------------------------------------------


class CasadiController:
    """Warm-started MPC feedback law (19) with a CasADi solver, mirroring ``tmpc.Controller``.

    The first :meth:`step` after construction or :meth:`reset` is a cold multistart over the
    structured guesses (:func:`best_cold` with ``n_random`` perturbations); later steps are
    warm-started from the previous plan shifted by one step (:func:`shift_solution`), primal
    only (no multipliers), as users of these solvers usually do. A warm solve that does not
    converge but returns a point feasible for (18) (to 1e-6) is applied as it is (and counted
    as not converged); an infeasible one triggers a cold multistart; if that fails too the
    first input of the shifted previous plan is applied (feasible by Theorem 6).

    Attributes:
        last: the :class:`SolveResult` whose plan was used in the latest step.
        history: per step ``dict(iterations, success, feasible, status, cold, solve_time,
            cost)``.
    """

    def __init__(
        self,
        setup: Setup,
        horizon: int,
        solver: str = "ipopt",
        n_random: int = 0,
        seed: int = 0,
        max_iter: int = 500,
    ):
        self.setup = setup
        self.horizon = horizon
        self.solver_name = solver
        self.n_random = n_random
        self.seed = seed
        self.ocp = CasadiOCP(setup, horizon, solver, max_iter=max_iter)
        self.last: SolveResult | None = None
        self.history: list[dict] = []

    def reset(self) -> None:
        """Forget the previous solution (the next step is cold)."""
        self.last = None
        self.history = []

    def solve(self, x0) -> SolveResult:
        """Cold multistart solve from ``x0``; returns the best :class:`SolveResult`."""
        ms = best_cold(
            self.setup,
            self.horizon,
            x0,
            n_random=self.n_random,
            seed=self.seed,
            ocp=self.ocp,
        )
        if ms.best is not None:
            return ms.best
        feas = [r for r in ms.results if r.feasible]
        if feas:
            return min(feas, key=lambda r: r.cost)
        return ms.plain

    def step(self, x) -> np.ndarray:
        """Feedback ``mu(x)``: the first input of the (warm-started) solution, shape (2,)."""
        x = np.asarray(x, dtype=float).reshape(3)
        cold = self.last is None
        if cold:
            r = self.solve(x)
        else:
            guess = shift_solution(self.setup, self.last.u, self.last.x, x)
            r = self.ocp.solve(x, guess)
            if not r.feasible:
                rc = self.solve(x)
                cold = True
                if rc.feasible:
                    r = rc
        if not r.feasible and self.last is not None:
            us, xs = shift_solution(self.setup, self.last.u, self.last.x, x)
            viol = constraint_violation(self.setup, self.horizon, x, us, xs)["max"]
            r = SolveResult(
                total_cost(self.setup, self.horizon, xs, us),
                us,
                xs,
                r.iterations,
                False,
                "fallback: shifted previous plan",
                r.solve_time,
                viol,
            )
        self.history.append(
            {
                "iterations": r.iterations,
                "success": r.success,
                "feasible": r.feasible,
                "status": r.status,
                "cold": cold,
                "solve_time": r.solve_time,
                "cost": r.cost,
            }
        )
        self.last = r
        return np.array(r.u[0], dtype=float)


def tmpc_controller(setup: Setup, horizon: int):
    """The matching ``tmpc.Controller`` (imports ``tmpc`` lazily; needs its Rust extension)."""
    import tmpc

    rob = tmpc.Robot(
        wheel_diameter=setup.robot.wheel_diameter,
        track_width=setup.robot.track_width,
        omega_max=setup.robot.omega_max,
    )
    if setup.box is not None:
        xmin, xmax, ymin, ymax = setup.box
        ws = tmpc.Workspace.box(xmin=xmin, xmax=xmax, ymin=ymin, ymax=ymax)
    else:
        ws = tmpc.Workspace.polygon(np.ascontiguousarray(setup.vertices))
    return tmpc.Controller(
        rob,
        ws,
        target=tuple(float(v) for v in setup.target),
        dt=setup.dt,
        horizon=horizon,
        eta=setup.eta,
        Q=np.array(setup.Q),
        R=np.array(setup.R),
        beta=setup.beta,
    )
