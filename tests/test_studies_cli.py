"""The studies' command line (``python -m tmpc_studies``): every command's ``--help`` works
without the optional dependencies, shows its defaults and no markup, a missing one is a
one-line message naming the extra, the Python-overhead bench runs as a command with progress,
``python -m tmpc`` and the console script ``tmpc`` forward to it under their own names, and
list options take both styles."""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from tmpc_studies import cli, cliutil

COMMANDS = [
    ["paper"],
    ["campaign"],
    ["animate"],
    ["bench", "peers"],
    ["bench", "multistart"],
    ["bench", "overhead"],
    ["rooms"],
]
MARKUP = re.compile(r":(meth|func|class|mod|attr|data):|``")

# run with casadi and distributed made unimportable, as in the quick-start environment
HIDE = (
    "import sys; sys.modules['casadi'] = None; sys.modules['distributed'] = None; "
    "from tmpc_studies.cli import main; sys.exit(main(sys.argv[1:]))"
)


def run(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize("words", COMMANDS, ids=" ".join)
def test_help_works_without_optional_dependencies(words: list[str]) -> None:
    r = run(HIDE, *words, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout and "Traceback" not in r.stderr


def test_a_missing_extra_is_named() -> None:
    code = (
        "import sys; sys.modules['casadi'] = None\n"
        "from tmpc_studies import peers\n"
        "try:\n"
        "    peers.CasadiOCP\n"
        "    peers.ca.MX\n"
        "except ModuleNotFoundError as e:\n"
        "    print(e)\n"
    )
    r = run(code)
    assert r.returncode == 0, r.stderr
    assert "./studies[bench]" in r.stdout


def test_the_overhead_bench_is_a_command() -> None:
    r = run(HIDE, "bench", "overhead", "--min-steps", "20", "--horizons", "1")
    assert r.returncode == 0, r.stderr
    assert "N = 1:" in r.stdout and "Python overhead" in r.stdout
    assert re.search(r"\[bench overhead: steps\] 180/180 \(", r.stderr)  # progress
    q = run(HIDE, "bench", "overhead", "--min-steps", "20", "--horizons", "1", "--quiet")
    assert q.returncode == 0 and q.stderr == ""


def test_python_m_tmpc_forwards_to_the_studies() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "tmpc", "--help"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: python -m tmpc [-h] command")
    for word in ("paper", "campaign", "animate", "bench"):
        assert word in r.stdout


@pytest.mark.parametrize(
    "argv0, prog",
    [
        ("/x/site-packages/tmpc_studies/__main__.py", "python -m tmpc_studies"),
        ("/x/site-packages/tmpc/__main__.py", "python -m tmpc"),
        ("/x/.venv/bin/tmpc", "tmpc"),
        ("C:\\venv\\Scripts\\tmpc.exe".replace("\\", "/"), "tmpc"),
        ("-c", "python -m tmpc_studies"),
        ("/x/pytest/__main__.py", "python -m tmpc_studies"),
    ],
)
def test_invoked_prog(argv0: str, prog: str) -> None:
    assert cliutil.invoked_prog(argv0) == prog


def _console_script() -> str | None:
    here = Path(sys.executable).parent / "tmpc"
    return str(here) if here.exists() else shutil.which("tmpc")


@pytest.mark.parametrize(
    "words, usage",
    [
        ([], "usage: tmpc [-h]"),
        (["paper"], "usage: tmpc paper [-h]"),
        (["campaign"], "usage: tmpc campaign [-h]"),
        (["bench", "overhead"], "usage: tmpc bench overhead [-h]"),
    ],
)
def test_console_script_names_itself(words: list[str], usage: str) -> None:
    script = _console_script()
    if script is None:
        pytest.skip("the console script tmpc is not installed in this environment")
    r = subprocess.run([script, *words, "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(usage), r.stdout[:200]
    bad = subprocess.run([script, *words, "--nonsense"], capture_output=True, text=True, timeout=120)
    # a delegated command reports under its own name; for paper, argparse reports unknown
    # options from the top-level parser: still under the name "tmpc"
    delegated = tuple(words) in cli.DELEGATED
    name = " ".join(["tmpc", *words]) if delegated else "tmpc"
    assert bad.returncode == 2 and bad.stderr.startswith(f"usage: {name} ")
    assert f"\n{name}: error: " in bad.stderr


def _parsers(monkeypatch: pytest.MonkeyPatch, words: list[str]) -> list[argparse.ArgumentParser]:
    """The parsers a command builds for ``--help`` (recorded, output discarded)."""
    seen: list[argparse.ArgumentParser] = []
    real = argparse.ArgumentParser.parse_args

    def record(self: argparse.ArgumentParser, *a: Any, **k: Any) -> Any:
        seen.append(self)
        return real(self, *a, **k)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", record)
    monkeypatch.setattr(argparse.ArgumentParser, "print_help", lambda self, file=None: None)
    assert cli.main([*words, "--help"]) == 0
    return seen


@pytest.mark.parametrize("words", COMMANDS, ids=" ".join)
def test_help_shows_defaults_and_no_markup(
    words: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    parsers = _parsers(monkeypatch, words)
    assert parsers
    p = parsers[-1]
    if words == ["paper"]:  # the top-level parser routes it to the paper sub-parser
        p = p._subparsers._group_actions[0].choices["paper"]  # type: ignore[union-attr]
    text = p.format_help()
    assert not MARKUP.search(text), MARKUP.search(text)
    fmt = p.formatter_class(prog=p.prog)
    for action in p._actions:
        if not action.option_strings or action.nargs == 0 or action.required:
            continue
        shown = fmt._get_help_string(action) or ""
        assert "default" in shown, f"{' '.join(words)} {action.option_strings[0]}: {shown!r}"
        if action.default not in (None, argparse.SUPPRESS):
            value = " ".join(map(str, action.default)) if isinstance(action.default, list) else str(action.default)
            assert value in shown, (action.option_strings[0], shown)


def test_plain_strips_markup() -> None:
    assert cliutil.plain("Overhead of :meth:`tmpc.Controller.step`.") == "Overhead of tmpc.Controller.step."
    assert cliutil.plain(":func:`~tmpc.simulate` and ``--x``") == "simulate and --x"


def _parse(build: Any, args: list[str]) -> argparse.Namespace:
    return build().parse_args(args)


@pytest.mark.parametrize(
    "args",
    [["--horizons", "1", "5"], ["--horizons", "1,5"], ["--horizons", "1,", "5"], ["--horizons", "1, 5"]],
)
def test_horizons_take_both_styles(args: list[str]) -> None:
    from tmpc_studies import animate, campaign

    top = cli.build_parser()
    assert top.parse_args(["paper", *args]).horizons == [1, 5]
    assert campaign.build_parser().parse_args(["--out", "x", *args]).horizons == [1, 5]
    assert animate.build_parser().parse_args(args).horizons == [1, 5]


def test_list_options_reject_bad_values(capsys: pytest.CaptureFixture[str]) -> None:
    from tmpc_studies import campaign

    assert cli.main(["paper", "--horizons", "1,0"]) == 2
    assert "argument --horizons: must be >= 1, got 0" in capsys.readouterr().err
    assert cli.main(["paper", "--horizons", ","]) == 2
    assert "--horizons: expected at least one value" in capsys.readouterr().err
    ns = campaign.build_parser().parse_args(["--out", "x", "--setups", "paper,wide", "hexagon"])
    assert ns.setups == ["paper", "wide", "hexagon"]
    assert campaign.main(["--out", "x", "--setups", "paper", "pentagon"]) == 2
    err = capsys.readouterr().err
    assert "--setups: unknown value 'pentagon' (known: paper wide hexagon)" in err


def test_progress_counter(capsys: pytest.CaptureFixture[str]) -> None:
    bar = cliutil.Progress("job", 3, interval=0.0)
    for _ in range(3):
        bar.update(note="x")
    err = capsys.readouterr().err.splitlines()
    assert [line.split(" (")[0] for line in err] == ["[job] 1/3", "[job] 2/3", "[job] 3/3"]
    slow = cliutil.Progress("job", 3, interval=3600.0)
    for _ in range(3):
        slow.update()
    assert [line.split(" (")[0] for line in capsys.readouterr().err.splitlines()] == [
        "[job] 1/3",
        "[job] 3/3",
    ]  # the first line, then only the last within the interval
    off = cliutil.Progress("job", 3, enabled=False)
    off.update()
    assert capsys.readouterr().err == ""
