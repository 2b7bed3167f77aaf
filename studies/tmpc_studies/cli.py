"""Command line of tmpc: ``python -m tmpc_studies <command> ...``.

The same command line runs as ``python -m tmpc_studies``, ``python -m tmpc`` and the console
script ``tmpc``; ``usage:`` lines name the one used (:func:`tmpc_studies.cliutil.invoked_prog`).

Commands
--------
``paper``
    The Section VI experiment (:func:`tmpc_studies.paper.run`):
    ``paper --out DIR [--steps K] [--horizons 1 5] [--quick] [--animate] [--quiet]``.
``animate``
    An animated GIF (or MP4) of closed loops (:func:`tmpc_studies.animate.main`).
``bench peers``, ``bench multistart``, ``bench overhead``
    Delegated to ``tmpc_studies.bench_peers``, ``tmpc_studies.multistart_check``,
    ``tmpc_studies.bench``.
``campaign``
    Delegated to ``tmpc_studies.campaign.main(argv)``.

A delegated command is a module with a ``main(argv: list[str], prog: str) -> int | None``
function (``prog`` optional: the program name with the command words, for ``usage:``);
everything after the command words is handed to it unparsed, and the module is imported only
when its command runs. A new one is added with one line in :data:`DELEGATED` (or at run time
with :func:`register_command`).

Every command takes list options space-separated (``--horizons 1 5``; commas are accepted
too), shows its defaults in ``--help`` and its progress on stderr (``--quiet`` silences it).

Exit codes: 0 success, 1 the command failed (the message is printed to stderr),
2 usage error.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tmpc_studies import cliutil

__all__ = ["DELEGATED", "Delegated", "build_parser", "main", "register_command"]

#: Program name when the invocation is not recognised (see :func:`cliutil.invoked_prog`).
PROG = cliutil.DEFAULT_PROG


@dataclass(frozen=True)
class Delegated:
    """A sub-command implemented by another module.

    Attributes
    ----------
    module : str
        Module with a ``main(argv)`` function, e.g. ``"tmpc_studies.campaign"``.
    help : str
        One-line description shown by ``--help``.
    """

    module: str
    help: str


#: Delegated sub-commands, keyed by their command words.
DELEGATED: dict[tuple[str, ...], Delegated] = {
    ("bench", "peers"): Delegated(
        "tmpc_studies.bench_peers", "compare tmpc against peer solvers (tmpc_studies.bench_peers)"
    ),
    ("bench", "multistart"): Delegated(
        "tmpc_studies.multistart_check",
        "tmpc's cold multistart vs an IPOPT multistart (tmpc_studies.multistart_check)",
    ),
    ("bench", "overhead"): Delegated(
        "tmpc_studies.bench", "the Python call overhead of Controller.step (tmpc_studies.bench)"
    ),
    ("campaign",): Delegated(
        "tmpc_studies.campaign",
        "randomized closed-loop campaign, faults, edges study (tmpc_studies.campaign)",
    ),
    ("animate",): Delegated(
        "tmpc_studies.animate",
        "animated GIF/MP4 of closed loops with their plans (tmpc_studies.animate)",
    ),
    ("rooms",): Delegated(
        "tmpc_studies.rooms", "parking among static obstacles in three maps (tmpc_studies.rooms)"
    ),
}


def register_command(words: Sequence[str], module: str, help: str = "") -> None:
    """Register a delegated sub-command.

    Parameters
    ----------
    words : sequence of str
        Command words, e.g. ``("bench", "peers")``. May not be ``paper``.
    module : str
        Module whose ``main(argv)`` runs the command; imported when it runs.
    help : str
        One-line description for ``--help``.

    Raises
    ------
    ValueError
        If ``words`` is empty, or clashes with ``paper``.
    """
    key = tuple(words)
    if not key or key[0] == "paper":
        raise ValueError(f"cannot register the command {' '.join(key)!r}")
    DELEGATED[key] = Delegated(module, help or f"delegated to {module}")


def _cmd_paper(ns: argparse.Namespace) -> int:
    """Run ``paper``: the Section VI experiment, then print the table."""
    from tmpc_studies import paper

    steps = ns.steps if ns.steps is not None else (paper.QUICK_STEPS if ns.quick else 60)
    horizons = ns.horizons or list(paper.QUICK_HORIZONS if ns.quick else paper.HORIZONS)
    try:
        summary = paper.run(
            ns.out,
            steps=steps,
            horizons=tuple(horizons),
            progress=not ns.quiet,
            print_table=False,
            animate=ns.animate,
        )
    except Exception as exc:  # noqa: BLE001 - any failure: a clear message, exit 1
        print(f"{ns.prog} paper: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(paper.format_table(summary["rows"]))
    print(paper.table_footer(summary))
    out = Path(ns.out)
    print("\n".join(f"wrote {out / name}" for name in summary["files"].values()))
    return 0


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    """Build the argument parser (delegated commands appear only for ``--help``).

    Parameters
    ----------
    prog : str
        Program name for ``usage:`` (default ``python -m tmpc_studies``).

    Returns
    -------
    argparse.ArgumentParser
        The parser; ``parse_args`` sets ``handler`` for the ``paper`` command.
    """
    parser = cliutil.parser(prog, "Tailored MPC for differential-drive robots: the studies.")
    parser.set_defaults(prog=prog)
    sub = parser.add_subparsers(dest="command", metavar="command")
    sub.required = True

    p = sub.add_parser(
        "paper",
        help="run the experiment of Section VI (figures 3 and 4, summary.json)",
        description=cliutil.wrap(
            "Run the Section VI experiment: every initial state of (26) for every "
            "horizon; write DIR/summary.json, DIR/fig3.png, DIR/fig4.png (and DIR/paper.gif "
            "with --animate) and print a table. About 4 s (2-core machine); --animate adds "
            "about 20 s (a cold solve at every closed-loop state for the plans drawn)."
        ),
        formatter_class=cliutil.HelpFormatter,
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/paper"), metavar="DIR", help="output directory"
    )
    p.add_argument(
        "--steps",
        type=cliutil.positive_int,
        default=None,
        metavar="K",
        help="closed-loop steps per run (default 60; --quick: 30)",
    )
    cliutil.add_list_argument(
        p,
        "--horizons",
        item=cliutil.positive_int,
        metavar="N",
        help="prediction horizons (default 1 5; --quick: 1)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a quick check: N = 1 only and 30 steps (3 loops instead of 6), unless "
        "--horizons or --steps are given; the same files",
    )
    p.add_argument(
        "--animate",
        action="store_true",
        help="also write DIR/paper.gif, the closed loops with their plans",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=_cmd_paper)

    # Delegated commands: listed for --help; main() routes them before parsing.
    groups: dict[str, argparse._SubParsersAction] = {}
    for words, spec in sorted(DELEGATED.items()):
        if len(words) == 1:
            sub.add_parser(words[0], help=spec.help, add_help=False)
            continue
        if words[0] not in groups:
            g = sub.add_parser(
                words[0], help=f"{words[0]} commands", formatter_class=cliutil.HelpFormatter
            )
            groups[words[0]] = g.add_subparsers(dest="subcommand", metavar="subcommand")
            groups[words[0]].required = True
        groups[words[0]].add_parser(" ".join(words[1:]), help=spec.help, add_help=False)
    return parser


def _delegate(words: tuple[str, ...], spec: Delegated, rest: list[str], prog: str) -> int:
    """Import ``spec.module`` and run its ``main(rest)``; return its exit code."""
    name = " ".join(words)
    try:
        module = importlib.import_module(spec.module)
    except ModuleNotFoundError as exc:
        if exc.name != spec.module:
            raise
        print(
            f"{prog} {name}: not available: module {spec.module} not found",
            file=sys.stderr,
        )
        return 2
    entry = getattr(module, "main", None)
    if not callable(entry):
        print(f"{prog} {name}: {spec.module} has no main(argv)", file=sys.stderr)
        return 2
    try:
        takes_prog = "prog" in inspect.signature(entry).parameters
    except (TypeError, ValueError):
        takes_prog = False
    rc = entry(rest, prog=f"{prog} {name}") if takes_prog else entry(rest)
    return 0 if rc is None else int(rc)


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.
    prog : str, optional
        Program name for ``usage:`` lines; default the one the user called
        (:func:`tmpc_studies.cliutil.invoked_prog`).

    Returns
    -------
    int
        Exit code: 0 success, 1 failure, 2 usage error.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    prog = prog or cliutil.invoked_prog()
    # Longest match first, so ("bench", "peers") wins over a future ("bench",).
    for words in sorted(DELEGATED, key=len, reverse=True):
        if tuple(args[: len(words)]) == words:
            return _delegate(words, DELEGATED[words], args[len(words) :], prog)
    parser = build_parser(prog)
    try:
        ns = parser.parse_args(args)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        return 2
    return int(ns.handler(ns))
