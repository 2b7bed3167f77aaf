"""Command line of tmpc: ``python -m tmpc_studies <command> ...``.

Commands
--------
``paper``
    The Section VI experiment (:func:`tmpc_studies.paper.run`):
    ``python -m tmpc_studies paper --out DIR [--steps K] [--horizons 1 5] [--quiet]``.
``bench peers``
    Delegated to ``tmpc_studies.bench_peers.main(argv)``.
``campaign``
    Delegated to ``tmpc_studies.campaign.main(argv)``.

A delegated command is a module with a ``main(argv: list[str]) -> int | None``
function; everything after the command words is handed to it unparsed, and the
module is imported only when its command runs. A new one is added with one line
in :data:`DELEGATED` (or at run time with :func:`register_command`).

Exit codes: 0 success, 1 the command failed (the message is printed to stderr),
2 usage error.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DELEGATED", "Delegated", "build_parser", "main", "register_command"]

PROG = "python -m tmpc_studies"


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
        "tmpc_studies.campaign", "run an experiment campaign (tmpc_studies.campaign)"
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


def _positive_int(text: str) -> int:
    """Argparse type: an integer ``>= 1``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _cmd_paper(ns: argparse.Namespace) -> int:
    """Run ``paper``: the Section VI experiment, then print the table."""
    from tmpc_studies import paper

    try:
        summary = paper.run(
            ns.out,
            steps=ns.steps,
            horizons=tuple(ns.horizons),
            progress=not ns.quiet,
            print_table=False,
        )
    except Exception as exc:  # noqa: BLE001 - any failure: a clear message, exit 1
        print(f"{PROG} paper: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(paper.format_table(summary["rows"]))
    out = Path(ns.out)
    files = ", ".join(str(out / name) for name in summary["files"].values())
    print(f"wrote {files}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser (delegated commands appear only for ``--help``).

    Returns
    -------
    argparse.ArgumentParser
        The parser; ``parse_args`` sets ``handler`` for the ``paper`` command.
    """
    parser = argparse.ArgumentParser(
        prog=PROG, description="Tailored MPC for differential-drive robots."
    )
    sub = parser.add_subparsers(dest="command", metavar="command")
    sub.required = True

    p = sub.add_parser(
        "paper",
        help="run the experiment of Section VI (figures 3 and 4, summary.json)",
        description="Run the Section VI experiment: every initial state of (26) for every "
        "horizon; write DIR/summary.json, DIR/fig3.png, DIR/fig4.png and print a table.",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/paper"),
        metavar="DIR",
        help="output directory (default: out/paper)",
    )
    p.add_argument(
        "--steps",
        type=_positive_int,
        default=60,
        metavar="K",
        help="closed-loop steps per run (default: 60)",
    )
    p.add_argument(
        "--horizons",
        type=_positive_int,
        nargs="+",
        default=[1, 5],
        metavar="N",
        help="prediction horizons (default: 1 5)",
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
            g = sub.add_parser(words[0], help=f"{words[0]} commands")
            groups[words[0]] = g.add_subparsers(dest="subcommand", metavar="subcommand")
            groups[words[0]].required = True
        groups[words[0]].add_parser(" ".join(words[1:]), help=spec.help, add_help=False)
    return parser


def _delegate(words: tuple[str, ...], spec: Delegated, rest: list[str]) -> int:
    """Import ``spec.module`` and run its ``main(rest)``; return its exit code."""
    name = " ".join(words)
    try:
        module = importlib.import_module(spec.module)
    except ModuleNotFoundError as exc:
        if exc.name != spec.module:
            raise
        print(
            f"{PROG} {name}: not available: module {spec.module} not found",
            file=sys.stderr,
        )
        return 2
    entry = getattr(module, "main", None)
    if not callable(entry):
        print(f"{PROG} {name}: {spec.module} has no main(argv)", file=sys.stderr)
        return 2
    rc = entry(rest)
    return 0 if rc is None else int(rc)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 1 failure, 2 usage error.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    # Longest match first, so ("bench", "peers") wins over a future ("bench",).
    for words in sorted(DELEGATED, key=len, reverse=True):
        if tuple(args[: len(words)]) == words:
            return _delegate(words, DELEGATED[words], args[len(words) :])
    parser = build_parser()
    try:
        ns = parser.parse_args(args)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        return 2
    return int(ns.handler(ns))
