"""docs/guide.md runs: its ```python blocks are executed in order in one namespace (they assert
what they compute), and its ```rust blocks are verbatim excerpts of examples/custom_robot.rs,
which ``cargo test`` runs through the example's own test."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guide.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```$", GUIDE.read_text(), flags=re.S | re.M)


def test_the_python_blocks_run_in_order(capsys) -> None:  # type: ignore[no-untyped-def]
    code = blocks("python")
    assert len(code) >= 5
    ns: dict[str, object] = {"__name__": "guide"}
    for i, block in enumerate(code):
        exec(compile(block, f"{GUIDE}:python-block-{i}", "exec"), ns)  # noqa: S102
    out = capsys.readouterr().out
    # what the blocks print
    assert "top speed 0.60 m/s" in out
    assert "= 1.01 q/r" in out
    assert "parked after" in out and "rejected:" in out and "`x`" in out
    assert "budget 2 ms" in out


def test_the_rust_blocks_are_excerpts_of_the_tested_example() -> None:
    example = (ROOT / "examples" / "custom_robot.rs").read_text()
    rust = blocks("rust")
    assert rust
    for block in rust:
        assert block in example, block
    # the example is run by cargo test
    assert "test = true" in (ROOT / "Cargo.toml").read_text().split('name = "custom_robot"')[1]


def test_the_guide_has_no_other_code_blocks() -> None:
    langs = re.findall(r"^```(\w*)$", GUIDE.read_text(), flags=re.M)
    # opening fences carry a language, closing ones are bare
    assert set(langs[0::2]) <= {"python", "rust"}, langs
