"""Shared pieces of the studies' command line: one style of options, help text and progress.

Every command of ``python -m tmpc_studies`` (:mod:`tmpc_studies.cli`) builds its parser with
:func:`parser`, so that

* the program name in ``usage:`` is the one the user typed (``python -m tmpc_studies``,
  ``python -m tmpc`` or the console script ``tmpc``; :func:`invoked_prog`);
* the help shows every default (:class:`HelpFormatter`) and no reStructuredText markup
  (:func:`plain`);
* list options (``--horizons``, ``--setups``, ``--solvers``, ``--families``) take
  space-separated values and accept commas too: ``--horizons 1 5``, ``--horizons 1,5`` and
  ``--horizons 1, 5`` are the same (:func:`add_list_argument`).

:class:`Progress` is the counter line on stderr shown by everything that takes more than a
second.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

__all__ = [
    "DEFAULT_PROG",
    "HelpFormatter",
    "Progress",
    "add_list_argument",
    "invoked_prog",
    "parser",
    "plain",
    "positive_int",
    "wrap",
]

#: Program name used when the invocation cannot be recognised (tests, ``python -c``).
DEFAULT_PROG = "python -m tmpc_studies"

#: Packages whose ``__main__`` runs this command line (``python -m PACKAGE``).
_MAIN_PACKAGES = ("tmpc_studies", "tmpc")
#: Console scripts installed for it (``[project.scripts]`` of ``studies/pyproject.toml``).
_SCRIPTS = ("tmpc",)


def invoked_prog(argv0: str | None = None) -> str:
    """The program name as the user called it, for ``usage:`` lines.

    Parameters
    ----------
    argv0 : str, optional
        ``sys.argv[0]`` (the default). ``.../tmpc_studies/__main__.py`` and
        ``.../tmpc/__main__.py`` (``python -m ...``) give ``python -m tmpc_studies`` and
        ``python -m tmpc``; the console script ``.../bin/tmpc`` gives ``tmpc``.

    Returns
    -------
    str
        The program name; :data:`DEFAULT_PROG` for anything else (``-c``, a test runner).
    """
    a0 = sys.argv[0] if argv0 is None else argv0
    base = os.path.basename(a0)
    if base == "__main__.py":
        pkg = os.path.basename(os.path.dirname(os.path.abspath(a0)))
        if pkg in _MAIN_PACKAGES:
            return f"python -m {pkg}"
        return DEFAULT_PROG
    stem = base[:-4] if base.lower().endswith(".exe") else base
    if stem in _SCRIPTS:
        return stem
    return DEFAULT_PROG


_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``([^`]*)``")


def plain(text: str) -> str:
    """Strip reStructuredText markup from a docstring for a ``--help`` text.

    ``:meth:`tmpc.Controller.step``` becomes ``tmpc.Controller.step`` (a leading ``~`` keeps
    the last component only, as Sphinx shows it), double back-quoted literals lose their
    quotes.

    Examples
    --------
    >>> plain("Overhead of :meth:`tmpc.Controller.step`, ``--min-steps``")
    'Overhead of tmpc.Controller.step, --min-steps'
    >>> plain(":func:`~tmpc.simulate`")
    'simulate'
    """

    def role(m: re.Match[str]) -> str:
        target = m.group(1)
        if m.group(0).split("`", 1)[1].startswith("~"):
            return target.rsplit(".", 1)[-1]
        return target

    return _LITERAL.sub(r"\1", _ROLE.sub(role, text))


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help formatter: descriptions as written, every default shown.

    An option's help gets `` (default: VALUE)`` appended unless it already says ``default``
    (for defaults computed at run time, e.g. "default 1000; --quick: 6"). Lists are shown as
    they are typed (``1 5``); ``None`` and flags show nothing.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        d = action.default
        if (
            "default" in text
            or not action.option_strings
            or d is None
            or d is argparse.SUPPRESS
            or isinstance(d, bool)
            or action.nargs == 0
        ):
            return text
        shown = " ".join(map(str, d)) if isinstance(d, (list, tuple)) else str(d)
        return f"{text} (default: {shown.replace('%', '%%')})"


def parser(prog: str, description: str, **kwargs: Any) -> argparse.ArgumentParser:
    """An :class:`argparse.ArgumentParser` in the style of every studies command.

    Parameters
    ----------
    prog : str
        Program name with the command words, e.g. ``"tmpc campaign"``.
    description : str
        Description; reStructuredText markup is removed (:func:`plain`), paragraphs
        (separated by blank lines) are wrapped at 79 columns.
    **kwargs
        Passed on (``epilog``, ...).

    Returns
    -------
    argparse.ArgumentParser
        With :class:`HelpFormatter`.
    """
    kwargs.setdefault("formatter_class", HelpFormatter)
    return argparse.ArgumentParser(prog=prog, description=wrap(description), **kwargs)


def wrap(text: str) -> str:
    """``text`` without markup (:func:`plain`), each paragraph wrapped at 79 columns."""
    return "\n\n".join(
        textwrap.fill(" ".join(par.split()), width=79) for par in plain(text).split("\n\n")
    )


def positive_int(text: str) -> int:
    """Argparse type: an integer ``>= 1``.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is not an integer or is below 1.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


class _ListAction(argparse.Action):
    """Collect ``nargs="+"`` values, each possibly comma-separated, converted by ``item``."""

    def __init__(
        self,
        option_strings: Sequence[str],
        dest: str,
        item: Callable[[str], Any] = str,
        allowed: Sequence[str] | None = None,
        **kwargs: Any,
    ) -> None:
        self.item = item
        self.allowed = None if allowed is None else tuple(allowed)
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        out: list[Any] = []
        for token in values if isinstance(values, list) else [values]:
            for part in str(token).split(","):
                part = part.strip()
                if not part:
                    continue
                if self.allowed is not None and part not in self.allowed:
                    parser.error(
                        f"argument {option_string}: unknown value {part!r} "
                        f"(known: {' '.join(self.allowed)})"
                    )
                try:
                    out.append(self.item(part))
                except (ValueError, argparse.ArgumentTypeError) as exc:
                    parser.error(f"argument {option_string}: {exc}")
        if not out:
            parser.error(f"argument {option_string}: expected at least one value")
        setattr(namespace, self.dest, out)


def add_list_argument(
    p: argparse.ArgumentParser | argparse._ArgumentGroup,
    flag: str,
    *,
    item: Callable[[str], Any] = str,
    allowed: Sequence[str] | None = None,
    default: Sequence[Any] | None = None,
    metavar: str | None = None,
    help: str = "",
) -> None:
    """Add a list option: space-separated values (``nargs="+"``), commas accepted too.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser.
    flag : str
        The option, e.g. ``"--horizons"``.
    item : callable, default str
        Converts one value (e.g. :func:`positive_int`); its ``ValueError`` or
        ``argparse.ArgumentTypeError`` is a usage error naming the option.
    allowed : sequence of str, optional
        The values allowed (checked before ``item``).
    default : sequence, optional
        Default list (shown in the help); ``None`` for a default computed later.
    metavar : str, optional
        Name of one value in the help.
    help : str
        Help text.
    """
    p.add_argument(
        flag,
        nargs="+",
        action=_ListAction,
        item=item,
        allowed=allowed,
        default=None if default is None else list(default),
        metavar=metavar,
        help=help,
    )


class Progress:
    """A counter line on stderr: ``[label] 3/10 ...``, for work taking more than a second.

    On a terminal the line is rewritten in place (carriage return); otherwise a line is
    printed at most every ``interval`` seconds, and always for the last item.

    Parameters
    ----------
    label : str
        Prefix, e.g. ``"animate"``.
    total : int
        Number of items.
    enabled : bool, default True
        ``False`` prints nothing.
    stream : file, optional
        Default ``sys.stderr``.
    interval : float, default 2.0
        Seconds between lines when ``stream`` is not a terminal.
    """

    def __init__(
        self,
        label: str,
        total: int,
        *,
        enabled: bool = True,
        stream: IO[str] | None = None,
        interval: float = 2.0,
    ) -> None:
        self.label, self.total, self.enabled = label, int(total), bool(enabled)
        self.stream = sys.stderr if stream is None else stream
        self.interval = float(interval)
        self.done = 0
        self._t0 = time.perf_counter()
        self._last = -float("inf")
        isatty = getattr(self.stream, "isatty", None)
        self._tty = bool(isatty and isatty())

    def update(self, n: int = 1, note: str = "") -> None:
        """Count ``n`` more items done and show the line (``note`` appended)."""
        self.done += int(n)
        if not self.enabled:
            return
        now = time.perf_counter()
        last = self.done >= self.total
        if not (self._tty or last or now - self._last >= self.interval):
            return
        self._last = now
        text = f"[{self.label}] {self.done}/{self.total} ({now - self._t0:.1f} s)"
        if note:
            text += f" {note}"
        if self._tty:
            end = "\n" if last else ""
            self.stream.write("\r" + text[:99].ljust(99) + end)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
