"""Type stubs of the compiled core ``tmpc._core`` (kept honest by ``python -m mypy.stubtest tmpc._core``).

Array arguments accept any array-like of real numbers (lists, tuples, integer or float arrays,
non-contiguous views, masked arrays without masked entries); shapes and finiteness are checked
and a violation raises :class:`TmpcError` naming the argument, as do ``str``/``bytes``/
``bytearray``, string or ``None`` entries and masked entries. A ``TypeError``/``ValueError``/
``OverflowError`` of the conversion becomes :class:`TmpcError`; other exceptions raised during
it (``KeyboardInterrupt``, ``MemoryError``, ...) propagate unchanged.

Arrays returned by calls are new, writable float64 ndarrays. Array attributes and properties
are read-only: those of :class:`Solution`, :class:`StepInfo` and :class:`ClosedLoop` are created
once, when the result is built (the same object on every access); those of :class:`Controller`
and :class:`Workspace` are new on every access. Every class pickles (all protocols) and supports
``copy.copy``/``copy.deepcopy``.
"""

from typing import Literal, TypedDict, final, overload

import numpy as np
import numpy.typing as npt
from typing_extensions import TypeAlias

_Array: TypeAlias = npt.NDArray[np.float64]
_Hessian: TypeAlias = Literal["exact_augmented", "exact_projected", "gauss_newton"]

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

__version__: str

class TmpcError(ValueError):
    """Bad input (shape, type, NaN/inf, range, or a state/target outside its set)."""

class SolverError(RuntimeError):
    """No admissible input could be produced (or an internal error occurred)."""

class _Constants(TypedDict):
    r: float
    q: float
    beta_min: float
    q_any_target: float
    beta_min_any_target: float

class _Setup(TypedDict):
    wheel_diameter: float
    track_width: float
    omega_max: float
    vertices: npt.NDArray[np.float64]
    target: npt.NDArray[np.float64]
    dt: float
    eta: float
    beta: float
    Q: npt.NDArray[np.float64]
    R: npt.NDArray[np.float64]

class _ControllerConstants(_Constants):
    beta_satisfies_theorem: bool

class _Maneuver(TypedDict):
    u: _Array
    x: _Array
    direction: Literal["forward", "backward"]
    split: Literal["first_rotation", "last_rotation", "drive"]
    heading: float

@final
class Robot:
    """Differential-drive robot (2), (4): wheel diameter ``d`` [m], track width ``b`` [m],
    wheel speed limit ``omega_max`` [rad/s], footprint ``radius`` [m].

    Top speed ``d omega_max / 2`` [m/s], top turn rate ``d omega_max / b`` [rad/s]. The
    footprint is the disk of ``radius`` around the reference point (the midpoint of the wheel
    axle); the controller keeps it inside the workspace C by working on ``C.shrink(radius)``.
    Immutable; pickles and copies (radius included).
    """

    def __new__(
        cls,
        wheel_diameter: float,
        track_width: float,
        omega_max: float,
        radius: float = 0.0,
    ) -> Robot: ...
    @property
    def wheel_diameter(self) -> float:
        """Wheel diameter ``d`` [m]."""
    @property
    def track_width(self) -> float:
        """Track width ``b`` [m] (distance between the wheels' contact points)."""
    @property
    def omega_max(self) -> float:
        """Wheel angular speed limit [rad/s]."""
    @property
    def radius(self) -> float:
        """Footprint radius [m] (0: a point robot)."""
    def wheel_speeds(self, u: npt.ArrayLike) -> _Array:
        """(2): wheel speeds ``(omega_1, omega_2)`` [rad/s] (left, right) of the input
        ``u = (u1 [m/s], u2 [rad/s])``, shape (2,)."""
    def input_from_wheel_speeds(self, w: npt.ArrayLike) -> _Array:
        """Inverse of (2), shape (2,)."""

@final
class Workspace:
    """Convex compact workspace ``C = {p : a_i . p <= b_i}`` (unit normals, CCW vertices).

    Immutable (read-only arrays); at most 256 sides (``MAX_SIDES``). Pickles and copies as
    ``Workspace.polygon(vertices)``, which rebuilds it exactly.
    """

    @staticmethod
    def box(xmin: float, xmax: float, ymin: float, ymax: float) -> Workspace: ...
    @staticmethod
    def polygon(vertices: npt.ArrayLike) -> Workspace: ...
    @staticmethod
    def from_halfspaces(A: npt.ArrayLike, b: npt.ArrayLike) -> Workspace: ...
    @property
    def vertices(self) -> _Array:
        """Vertices, counter-clockwise, shape (n, 2)."""
    @property
    def normals(self) -> _Array:
        """Unit outward normals, shape (n, 2)."""
    @property
    def offsets(self) -> _Array:
        """Offsets ``b_i``, shape (n,)."""
    def shrink(self, distance: float) -> Workspace:
        """``C ⊖ disk(distance)`` [m]: where a disk of that radius fits in C.

        The half-planes ``a_i . p <= b_i - distance`` with redundant sides removed (a convex
        polygon again); ``distance`` negative, not finite or leaving no room raises
        :class:`TmpcError` naming ``distance``.
        """
    def contains(self, p: npt.ArrayLike, tol: float = 1e-9) -> bool: ...
    def __len__(self) -> int: ...

@final
class Solution:
    """Result of :meth:`Controller.solve` (immutable, read-only arrays; pickles and copies)."""

    @property
    def cost(self) -> float: ...
    @property
    def u(self) -> _Array: ...
    @property
    def x(self) -> _Array: ...
    @property
    def status(self) -> str: ...
    @property
    def iterations(self) -> int: ...
    @property
    def total_iterations(self) -> int: ...
    @property
    def qp_iterations(self) -> int: ...
    @property
    def kkt_residual(self) -> float: ...
    @property
    def max_violation(self) -> float: ...
    @property
    def solve_time(self) -> float: ...
    @property
    def starts(self) -> int: ...
    @property
    def converged_starts(self) -> int: ...
    @property
    def heading_shift(self) -> float: ...

@final
class StepInfo:
    """What the last :meth:`Controller.step` did (immutable, read-only array; pickles)."""

    @property
    def u(self) -> _Array: ...
    @property
    def value(self) -> float: ...
    @property
    def candidate_cost(self) -> float: ...
    @property
    def path(self) -> Literal["sqp", "fallback", "cold"]: ...
    @property
    def fallback(self) -> bool: ...
    @property
    def nominal(self) -> bool: ...
    @property
    def status(self) -> str: ...
    @property
    def iterations(self) -> int: ...
    @property
    def qp_iterations(self) -> int: ...
    @property
    def feasibility_corrected(self) -> bool:
        """Whether this step's SQP run converged by the feasibility correction (its inputs rolled
        out and the terminal inputs put back on ``x*`` instead of one more QP)."""
    @property
    def kkt_residual(self) -> float: ...
    @property
    def max_violation(self) -> float: ...
    @property
    def solve_time(self) -> float: ...
    @property
    def heading_shift(self) -> float: ...
    @property
    def projection(self) -> float:
        """Max-norm distance the measured state was moved onto X∩E (0 inside, at most
        :attr:`Controller.state_tolerance`)."""
    @property
    def beta_satisfies_theorem(self) -> bool: ...

@final
class ClosedLoop:
    """Result of :func:`simulate` over K steps (immutable, read-only arrays; pickles and copies).

    A loop that stopped early (``closed_loop`` of an exception raised by :func:`simulate`) holds
    the K steps done: ``x`` has K + 1 rows, ``value`` K entries, ``decrease_margin`` K - 1.
    """

    @property
    def x(self) -> _Array: ...
    @property
    def u(self) -> _Array: ...
    @property
    def value(self) -> _Array: ...
    @property
    def stage_cost(self) -> _Array: ...
    @property
    def decrease_margin(self) -> _Array: ...
    @property
    def wheel_speeds(self) -> _Array: ...
    @property
    def fallbacks(self) -> int: ...
    @property
    def paths(self) -> list[str]: ...
    @property
    def solve_time(self) -> _Array: ...
    @property
    def max_violation(self) -> float:
        """Largest continuous-time violation along the loop (dense sampling): of U, D, E, and of
        C by the footprint disk (how far the disk of ``robot.radius`` reaches out of C, m)."""
    @property
    def predicted_x(self) -> _Array: ...
    @property
    def predicted_u(self) -> _Array: ...

@final
class Controller:
    """The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19).

    Units: the state ``x = (x1, x2, x3)`` is the pose of the midpoint of the wheel axle,
    ``x1``, ``x2`` in m and the heading ``x3`` in rad counter-clockwise from the x1 axis; the
    input ``u = (u1, u2)`` is the forward speed in m/s and the turn rate in rad/s (ROS:
    ``linear.x`` and ``angular.z`` of a Twist); ``dt`` is in s.

    Parameters (docs/guide.md has a worked example):

    * ``dt``: the control period [s] at which :meth:`step` is called (0.05 to 0.5 s).
    * ``horizon`` ``N``: steps with the stage cost; 1 to 10 is the intended range (longer is
      cheaper in closed loop, slower to solve). OCP (18) has ``N + 4`` steps.
    * ``eta`` in ``[0.5, 1)``: the four terminal steps turn at most ``eta pi / dt`` (D of
      (11)), i.e. ``eta pi`` rad per step (Lemma 2 needs a quarter turn: ``eta >= 0.5``).
      The point g of (12) lies ``(dt u1 / 2) tan(dt u2 / 2) / (dt u2 / 2)`` ahead, which
      grows without bound as ``eta`` nears 1, so a large ``eta`` makes ``g`` in C restrictive
      near walls; 0.6 to 0.75 is a good start.
    * ``Q`` (3x3 SPD): weight of the pose error (m², m², rad²); ``R`` (2x2 SPD): weight of the
      input ((m/s)², (rad/s)²); a larger ``R`` gives slower, smoother motion.
    * ``beta`` > 0: extra weight of the terminal steps' inputs (``l_phi``). Theorem 6 (the
      value decrease (25), hence convergence) is proven for ``beta >= q / r`` of (21);
      ``beta="auto"`` uses ``1.01 q / r`` (reported by :attr:`beta`, and
      ``constants()["beta_satisfies_theorem"]`` is then True). Smaller values (the paper uses
      10) often work, are checked along every simulated loop, but carry no proof.

    Pickles and copies: the copy is a new controller from the same arguments and settings, with
    a cold warm start. A controller in use by another thread when the process forked raises
    :class:`SolverError` in the child (create a new one there).
    """

    def __new__(
        cls,
        robot: Robot,
        workspace: Workspace,
        target: npt.ArrayLike,
        dt: float,
        horizon: int,
        eta: float,
        Q: npt.ArrayLike,
        R: npt.ArrayLike,
        beta: float | Literal["auto"],
        *,
        normalize_heading: bool = True,
        max_iterations: int = 100,
        kkt_tolerance: float = 1e-8,
        time_budget: float | None = None,
        hessian: _Hessian = "exact_augmented",
        multistart_threads: int = 1,
        qp_failure_period: int = 0,
        state_tolerance: float = 1e-06,
        nominal_tolerance: float = 1e-08,
        accept_tolerance: float = 1e-07,
        real_time: bool = False,
    ) -> Controller: ...
    @property
    def horizon(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def eta(self) -> float: ...
    @property
    def beta(self) -> float:
        """Terminal weight ``beta`` (for ``beta="auto"``: the computed ``1.01 q / r``)."""
    @property
    def target(self) -> _Array: ...
    @property
    def robot(self) -> Robot: ...
    @property
    def workspace(self) -> Workspace:
        """The workspace C as given (the room the footprint disk stays in)."""
    @property
    def reference_workspace(self) -> Workspace:
        """``workspace.shrink(robot.radius)``: the set OCP (18) constrains the reference point
        to (C itself for radius 0)."""
    @property
    def Q(self) -> _Array: ...
    @property
    def R(self) -> _Array: ...
    @property
    def normalize_heading(self) -> bool: ...
    @property
    def max_iterations(self) -> int: ...
    @property
    def kkt_tolerance(self) -> float: ...
    @property
    def multistart_threads(self) -> int: ...
    @property
    def real_time(self) -> bool:
        """Certified real-time mode: one QP per warm step, terminal-corrected, certified."""
    @property
    def qp_failure_period(self) -> int: ...
    @property
    def time_budget(self) -> float | None: ...
    @property
    def hessian(self) -> _Hessian: ...
    @property
    def state_tolerance(self) -> float:
        """A measured state outside X∩E by at most this much is projected onto X∩E."""
    @property
    def nominal_tolerance(self) -> float:
        """A measured state this close to the predicted one counts as nominal."""
    @property
    def accept_tolerance(self) -> float:
        """Largest constraint violation accepted for an applied sequence."""
    @property
    def last_step(self) -> StepInfo | None: ...
    @property
    def plan(self) -> tuple[_Array, _Array] | None:
        """The plan applied at the last :meth:`step`: inputs (N+4, 2) and predicted states
        (N+5, 3) in the caller's heading frame; None before the first step, after :meth:`reset`
        or after a failed step."""
    def solve(self, x0: npt.ArrayLike) -> Solution:
        """Cold multistart solve of OCP (18) from ``x0``; releases the GIL."""
    def step(self, x: npt.ArrayLike) -> _Array:
        """The feedback ``mu(x)`` of (19), shape (2,); releases the GIL."""
    def reset(self) -> None: ...
    def constants(self) -> _ControllerConstants: ...
    def stage_cost(
        self, x: npt.ArrayLike, u: npt.ArrayLike, terminal: bool = False
    ) -> float: ...
    def evaluate(
        self, x0: npt.ArrayLike, u_seq: npt.ArrayLike
    ) -> tuple[float, float]: ...

@overload
def simulate(ctrl: Controller, x0: npt.ArrayLike, steps: int = 60) -> ClosedLoop:
    """Closed loop (20) from ``x0`` (resets the warm start first); releases the GIL.

    A :class:`Navigator` returns a :class:`NavigationLoop` (its phases and switches; a failed
    step raises without ``closed_loop``; Ctrl-C is checked as for a controller).

    ``steps`` lies in ``0 ..= 10_000_000``. When a step fails, the exception (:class:`TmpcError`,
    :class:`SolverError`, or ``KeyboardInterrupt`` on Ctrl-C, checked about every 20 ms from the
    main thread) has ``closed_loop`` (a :class:`ClosedLoop` of the steps done) and ``step`` (the
    step that failed, 0 when ``x0`` is rejected).
    """

@overload
def simulate(ctrl: Navigator, x0: npt.ArrayLike, steps: int = 60) -> NavigationLoop: ...
def xi(t: float, x: npt.ArrayLike, u: npt.ArrayLike) -> _Array:
    """(6)/(7): the state after time ``t`` under the constant input ``u``, shape (3,)."""

def discretize(x: npt.ArrayLike, u: npt.ArrayLike, dt: float) -> _Array:
    """``f(x, u) = xi(dt, x, u)``, shape (3,)."""

def aux_point(x: npt.ArrayLike, u: npt.ArrayLike, dt: float) -> _Array:
    """(12): the auxiliary point ``g(x, u)``, shape (2,)."""

def stage_cost(
    x: npt.ArrayLike,
    u: npt.ArrayLike,
    *,
    dt: float,
    Q: npt.ArrayLike,
    R: npt.ArrayLike,
    target: npt.ArrayLike,
    beta: float = 1.0,
    terminal: bool = False,
) -> float:
    """(8): ``l(x, u)``, or ``l_phi(x, u)`` if ``terminal``."""

def maneuvers(
    x: npt.ArrayLike,
    *,
    target: npt.ArrayLike,
    dt: float,
    eta: float,
    workspace: Workspace,
) -> list[_Maneuver]:
    """Every admissible Lemma 2 maneuver from ``x`` to ``target``."""

def constants(
    robot: Robot,
    workspace: Workspace,
    target: npt.ArrayLike,
    Q: npt.ArrayLike,
    R: npt.ArrayLike,
) -> _Constants:
    """``r``, ``q`` of (21), ``beta_min = q / r`` and the worst case over all targets in C.

    X of (3) is ``workspace.shrink(robot.radius)`` (as in the controller).
    """

def setup(name: str) -> _Setup:
    """The parameters of a named setup (``"paper"``: Section VI; ``"pentagon"``: the studies'
    second setup), defined once in the Rust core: the keyword arguments of Robot and Controller."""

# --- navigation among static obstacles ------------------------------------------------------

class _Cell(TypedDict):
    polygon: _Array
    shrunk: _Array
    kind: Literal["piece", "bridge", "chain", "seeded"]

class _Overlap(TypedDict):
    cells: tuple[int, int]
    waypoint: _Array
    depth: float

class _Route(TypedDict):
    cells: list[int]
    targets: _Array
    length: float

@final
class Map:
    """A room (simple polygon, shape (n, 2), either orientation) with convex obstacles strictly
    inside it, pairwise disjoint; the free space is the room minus the obstacles. Immutable;
    pickles."""

    def __new__(
        cls, room: npt.ArrayLike, obstacles: list[npt.ArrayLike] | tuple[npt.ArrayLike, ...] | None = None
    ) -> Map: ...
    @property
    def room(self) -> _Array:
        """Room vertices, counter-clockwise, shape (n, 2)."""
    @property
    def obstacles(self) -> list[_Array]:
        """Obstacle vertices, counter-clockwise, each shape (m, 2)."""
    def is_free(self, p: npt.ArrayLike) -> bool:
        """Whether ``p`` lies in the (closed) free space."""
    def clearance(self, p: npt.ArrayLike) -> float:
        """Distance of ``p`` to the nearest wall or obstacle (0 outside the free space)."""

@final
class NavigatorStepInfo:
    """What the last :meth:`Navigator.step` did (immutable; does not pickle)."""

    @property
    def step(self) -> StepInfo:
        """The phase controller's report (its ``solve_time`` includes a switch's cold solve)."""
    @property
    def u(self) -> _Array: ...
    @property
    def phase(self) -> int: ...
    @property
    def phases(self) -> int: ...
    @property
    def switched(self) -> bool: ...
    @property
    def switch_time(self) -> float:
        """Wall time of the switch's cold step [s] (0 without a switch)."""
    @property
    def plan_time(self) -> float: ...
    @property
    def total_time(self) -> float: ...

@final
class NavigationLoop:
    """Result of :func:`simulate` of a :class:`Navigator` (immutable; does not pickle)."""

    @property
    def closed_loop(self) -> ClosedLoop: ...
    @property
    def x(self) -> _Array: ...
    @property
    def u(self) -> _Array: ...
    @property
    def phase(self) -> list[int]: ...
    @property
    def switch_steps(self) -> list[int]: ...
    @property
    def switch_time(self) -> _Array: ...
    @property
    def plan_time(self) -> float: ...
    @property
    def route_cells(self) -> list[int]: ...
    @property
    def goals(self) -> _Array: ...
    @property
    def route_length(self) -> float: ...

@final
class Navigator:
    """One tailored controller per phase of a route through overlapping convex cells of the
    free space shrunk by the footprint ``radius`` (0: the robot's own radius; two different
    nonzero radii raise); the route is planned at the first :meth:`step`. Pickles and copies (a new navigator from the same arguments, without the
    route and the warm starts)."""

    def __new__(
        cls,
        robot: Robot,
        map: Map,
        target: npt.ArrayLike,
        dt: float,
        horizon: int,
        eta: float,
        Q: npt.ArrayLike,
        R: npt.ArrayLike,
        beta: float,
        *,
        radius: float = 0.0,
        min_overlap: float = 0.01,
        max_iterations: int = 100,
        real_time: bool = False,
    ) -> Navigator: ...
    @property
    def map(self) -> Map: ...
    @property
    def radius(self) -> float: ...
    @property
    def target(self) -> _Array: ...
    @property
    def dt(self) -> float: ...
    @property
    def cells(self) -> list[_Cell]: ...
    @property
    def overlaps(self) -> list[_Overlap]: ...
    @property
    def route(self) -> _Route | None: ...
    def step(self, x: npt.ArrayLike) -> _Array:
        """The input ``u`` of the current phase's controller at ``x``, shape (2,)."""
    @property
    def last_step(self) -> NavigatorStepInfo | None: ...
    def reset(self) -> None:
        """Forget the route and the warm starts."""
    @staticmethod
    def _rebuild(
        robot: Robot,
        map: Map,
        target: npt.ArrayLike,
        dt: float,
        horizon: int,
        eta: float,
        Q: npt.ArrayLike,
        R: npt.ArrayLike,
        beta: float,
        radius: float,
        min_overlap: float,
        max_iterations: int,
        real_time: bool,
    ) -> Navigator: ...
