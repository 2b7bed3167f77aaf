"""The README against what it describes: the Python example prints the output shown under it,
and the quick-start paragraph names every package the test command installs.

(The paper section's table, numbers and the parallel-parking sentence are checked against the
paper command's own output in ``tests/test_paper.py``.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _fence(text: str, lang: str, start: int) -> tuple[str, int, int]:
    """The first fenced block of ``lang`` at or after ``start``: (body, begin, end)."""
    begin = text.index(f"```{lang}\n", start)
    body_start = begin + len(lang) + 4
    end = text.index("\n```", body_start)
    return text[body_start : end + 1], begin, end + 4


def test_python_example_prints_what_the_readme_shows() -> None:
    section = README.index("### Python")
    code, _, code_end = _fence(README, "python", section)
    shown, out_begin, _ = _fence(README, "text", code_end)
    between = README[code_end:out_begin].strip()
    assert len(between) < 80, f"the output block must follow the example, found {between!r}"
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == shown, f"README shows:\n{shown}\nthe example prints:\n{r.stdout}"


def _extras(pyproject: Path, name: str) -> list[str]:
    """The packages of the optional dependency ``name`` (a one-line TOML list)."""
    text = pyproject.read_text(encoding="utf-8")
    m = re.search(rf"^{name}\s*=\s*\[([^\]]*)\]", text, re.M)
    assert m, f"{pyproject}: no extra {name!r}"
    return [re.split(r"[<>=!~\[ ]", p.strip().strip("\"'"))[0] for p in m.group(1).split(",") if p.strip()]


def test_quick_start_names_every_test_dependency() -> None:
    start = README.index("## Quick start")
    para = README[start : README.index("## The paper's experiment")]
    assert "pip install '.[test]' './studies[all]'" in para
    packages = _extras(ROOT / "pyproject.toml", "test") + _extras(
        ROOT / "studies" / "pyproject.toml", "all"
    )
    assert {"pytest", "distributed", "casadi"} <= set(packages)
    flat = " ".join(para.split())
    for pkg in packages:
        assert f"`{pkg}`" in flat, f"the quick start does not name {pkg}"


def test_obstacle_example_parks_the_robot() -> None:
    section = README.index("## Parking among static obstacles")
    code, _, _ = _fence(README, "python", section)
    check = (
        "\nimport numpy as _np\n"
        "err = _np.abs(loop.x[-1] - _np.array([4.4, 3.5, 0.0])).max()\n"
        "assert err < 1e-3, err\n"
        "assert len(loop.switch_steps) >= 1, loop.switch_steps\n"
        "print('parked', err)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code + check], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("parked"), r.stdout
