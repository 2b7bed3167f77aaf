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
    """Differential-drive robot: wheel diameter ``d``, track width ``b``, wheel speed limit.

    Immutable; pickles and copies.
    """

    def __new__(
        cls, wheel_diameter: float, track_width: float, omega_max: float
    ) -> Robot: ...
    @property
    def wheel_diameter(self) -> float: ...
    @property
    def track_width(self) -> float: ...
    @property
    def omega_max(self) -> float: ...
    def wheel_speeds(self, u: npt.ArrayLike) -> _Array:
        """(2): wheel speeds ``(omega_1, omega_2)`` of the input ``u``, shape (2,)."""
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
    def max_violation(self) -> float: ...
    @property
    def predicted_x(self) -> _Array: ...
    @property
    def predicted_u(self) -> _Array: ...

@final
class Controller:
    """The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19).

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
        beta: float,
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
    def beta(self) -> float: ...
    @property
    def target(self) -> _Array: ...
    @property
    def robot(self) -> Robot: ...
    @property
    def workspace(self) -> Workspace: ...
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
    """``r``, ``q`` of (21), ``beta_min = q / r`` and the worst case over all targets in C."""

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
    free space shrunk by the footprint ``radius``; the route is planned at the first
    :meth:`step`. Pickles and copies (a new navigator from the same arguments, without the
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
