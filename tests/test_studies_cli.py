"""The studies' command line (``python -m tmpc_studies``): every command's ``--help`` works
without the optional dependencies, a missing one is a one-line message naming the extra, the
Python-overhead bench runs as a command, and ``python -m tmpc`` forwards to it."""

from __future__ import annotations

import subprocess
import sys

import pytest

COMMANDS = [
    ["paper"],
    ["campaign"],
    ["bench", "peers"],
    ["bench", "multistart"],
    ["bench", "overhead"],
]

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


def test_python_m_tmpc_forwards_to_the_studies() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "tmpc", "--help"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    assert "python -m tmpc_studies" in r.stdout
