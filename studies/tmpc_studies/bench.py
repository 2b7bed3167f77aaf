"""Python call overhead of :meth:`tmpc.Controller.step` and step-time percentiles.

Runs the closed loops of Section VI (the three initial states (26), 60 steps each, repeated
until at least ``--min-steps`` warm steps are collected) for each horizon and, for every warm
call ``u = ctrl.step(x)``, compares the wall time seen from Python with the time the Rust core
measured for the same step (``ctrl.last_step.solve_time``). The difference is the cost of the
binding: argument conversion and checks, releasing and re-acquiring the GIL, locking the
controller and building the returned array. Cold steps (first step of each loop) are excluded.

Usage::

    python -m tmpc_studies bench overhead [--min-steps 1000] [--horizons 1 5] [--quick] [--quiet]

Prints a table; makes no assertions. Progress (a counter of the steps timed) goes to stderr.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from tmpc_studies import cliutil

__all__ = ["PERCENTILES", "main", "measure"]

#: Percentiles printed for the step times.
PERCENTILES: tuple[float, ...] = (50.0, 90.0, 99.0, 100.0)


def measure(
    horizon: int,
    min_steps: int = 1000,
    steps_per_loop: int = 60,
    progress: cliutil.Progress | None = None,
) -> dict[str, Any]:
    """Time warm ``ctrl.step`` calls along the Section VI closed loops.

    Parameters
    ----------
    horizon : int
        Prediction horizon ``N``.
    min_steps : int
        Collect at least this many warm steps.
    steps_per_loop : int
        Closed-loop steps per run (the controller is reset between runs).
    progress : cliutil.Progress, optional
        Counted once per closed loop (``steps_per_loop`` steps).

    Returns
    -------
    dict
        ``wall`` and ``rust``: arrays of per-step times [s] (same calls), ``overhead``:
        ``wall - rust`` [s], ``paths``: the path of each step.
    """
    import tmpc
    from tmpc_studies import paper

    ctrl = paper.controller(horizon)
    wall: list[float] = []
    rust: list[float] = []
    paths: list[str] = []
    while len(wall) < min_steps:
        for x0 in paper.INITIAL_STATES:
            ctrl.reset()
            x = np.array(x0, dtype=float)
            for _ in range(steps_per_loop):
                t0 = time.perf_counter()
                u = ctrl.step(x)
                t1 = time.perf_counter()
                info = ctrl.last_step
                if info is None:  # step() always records a report
                    raise RuntimeError("ctrl.last_step is None after ctrl.step")
                if info.path != "cold":
                    wall.append(t1 - t0)
                    rust.append(info.solve_time)
                    paths.append(info.path)
                x = tmpc.discretize(x, u, ctrl.dt)
            if progress is not None:
                progress.update(steps_per_loop, note=f"N = {horizon}")
    w = np.array(wall)
    r = np.array(rust)
    return {"wall": w, "rust": r, "overhead": w - r, "paths": paths}


def _starts() -> Any:
    """The three initial states (26)."""
    from tmpc_studies import paper

    return paper.INITIAL_STATES


def _us(a: np.ndarray, q: float) -> str:
    return f"{np.percentile(a, q) * 1e6:9.1f}"


def main(
    argv: Sequence[str] | None = None, prog: str = "python -m tmpc_studies bench overhead"
) -> int:
    """Run the benchmark and print the table.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    prog : str
        Program name for ``usage:``.

    Returns
    -------
    int
        Exit code 0 (2 for a usage error).
    """
    p = cliutil.parser(
        prog,
        __doc__.split("\n")[0] + " About 10 s for the defaults.",
    )
    p.add_argument(
        "--min-steps",
        type=cliutil.positive_int,
        default=None,
        metavar="K",
        help="warm steps per horizon (default 1000; --quick: 100)",
    )
    cliutil.add_list_argument(
        p, "--horizons", item=cliutil.positive_int, default=[1, 5], metavar="N", help="horizons"
    )
    p.add_argument("--quick", action="store_true", help="100 warm steps per horizon")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    try:
        ns = p.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    min_steps = ns.min_steps if ns.min_steps is not None else (100 if ns.quick else 1000)
    # measure() runs passes over the three starts, 60 steps each (59 of them warm)
    per_pass = 60 * len(_starts())
    per_horizon = -(-min_steps // (per_pass - len(_starts()))) * per_pass
    bar = cliutil.Progress(
        "bench overhead: steps", per_horizon * len(ns.horizons), enabled=not ns.quiet
    )

    head = "  ".join(
        f"p{q:g}".rjust(9) if q < 100 else "max".rjust(9) for q in PERCENTILES
    )
    print("Section VI closed loops, warm ctrl.step calls (times in microseconds)")
    for n in ns.horizons:
        m = measure(n, min_steps, progress=bar)
        k = m["wall"].size
        fb = sum(p == "fallback" for p in m["paths"])
        print(f"\nN = {n}: {k} warm steps ({fb} fallbacks)")
        print(f"  {'':<22}{head}")
        for label, a in (
            ("step, wall (Python)", m["wall"]),
            ("step, Rust solve_time", m["rust"]),
            ("Python overhead", m["overhead"]),
        ):
            print(f"  {label:<22}" + "  ".join(_us(a, q) for q in PERCENTILES))
        print(
            f"  median Python overhead per step: {np.median(m['overhead']) * 1e6:.2f} us "
            f"(median share of the step's wall time: "
            f"{100 * np.median(m['overhead'] / m['wall']):.1f}%)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(prog="python -m tmpc_studies.bench"))
