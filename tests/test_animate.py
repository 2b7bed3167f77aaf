"""The animation of closed loops (tmpc_studies.animate): the GIF has the frames and the size
asked for (read back with Pillow), shows what moves, draws a footprint when the robot has one,
rejects bad input; the plans along a loop are the controller's optimal plans; the command and
``paper --animate`` write a GIF."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib import animation as mpl_animation
from PIL import Image
from tmpc_studies import animate as A
from tmpc_studies import paper

BOX = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])


def synthetic_loop(
    x0: tuple[float, float], steps: int, horizon: int = 1, panel: str = ""
) -> dict[str, Any]:
    """A straight drive from ``x0`` to (1.5, 1.5) with a plan of N + 5 states at every step."""
    s = 1 - np.exp(-np.arange(steps + 1) / 6.0)
    p = np.array(x0) + s[:, None] * (np.array([1.5, 1.5]) - np.array(x0))
    th = math.atan2(1.5 - x0[1], 1.5 - x0[0])
    x = np.column_stack([p, np.full(steps + 1, th)])
    plans = np.stack(
        [np.linspace(xk, [1.5, 1.5, th], horizon + 5) for xk in x]
    )
    return {"x": x, "plans": plans, "panel": panel}


def frames_of(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB"), dtype=float))
        return out


@pytest.mark.parametrize(
    "steps, every, dpi, panels", [(10, 1, 40, 1), (20, 3, 50, 2), (7, 10, 30, 1)]
)
def test_gif_has_the_frames_and_size_asked_for(
    tmp_path: Path, steps: int, every: int, dpi: int, panels: int
) -> None:
    loops = [
        synthetic_loop((-1.5, 1.5), steps, panel="N = 1"),
        synthetic_loop((-1.5, -1.5), steps, panel="N = 1"),
    ]
    if panels == 2:
        loops.append(synthetic_loop((1.5, -1.5), steps, horizon=5, panel="N = 5"))
    out = tmp_path / "loops.gif"
    rep = A.animate(
        loops, BOX, out, target=(1.5, 1.5, 0.0), every=every, dpi=dpi, fps=5
    )
    want_frames = steps // every + 1
    width = int(panels * A.PANEL_INCHES[0] * dpi)
    height = int(A.PANEL_INCHES[1] * dpi)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == want_frames
        assert im.size == (width, height)
        assert im.info["duration"] == pytest.approx(1000 / 5, abs=10)
    assert (rep["frames"], rep["width"], rep["height"]) == (want_frames, width, height)
    assert rep["bytes"] == out.stat().st_size


def test_frames_show_the_motion(tmp_path: Path) -> None:
    out = tmp_path / "m.gif"
    A.animate([synthetic_loop((-1.5, -1.5), 12)], BOX, out, dpi=40)
    f = frames_of(out)
    assert len(f) == 13
    # the robot moves: consecutive frames differ, the last differs most from the first
    diffs = [np.abs(a - b).mean() for a, b in zip(f, f[1:])]
    assert min(diffs[:6]) > 0.0
    assert np.abs(f[0] - f[-1]).mean() > max(diffs[-3:])


def test_footprint_disk_is_drawn_only_for_a_radius(tmp_path: Path) -> None:
    loop = synthetic_loop((0.0, 0.0), 2)
    point = types.SimpleNamespace(track_width=0.1)  # a core without footprints
    disk = types.SimpleNamespace(track_width=0.1, radius=0.5)
    zero = types.SimpleNamespace(track_width=0.1, radius=0.0)
    assert A.footprint_radius(point) == 0.0 and A.footprint_radius(None) == 0.0
    assert A.footprint_radius(disk) == 0.5
    assert A.footprint_radius(types.SimpleNamespace(radius=float("nan"))) == 0.0
    ink = {}
    for name, rob in (("point", point), ("zero", zero), ("disk", disk)):
        out = tmp_path / f"{name}.gif"
        rep = A.animate([loop], BOX, out, robot=rob, dpi=40, steps=0)
        assert rep["footprint_radius"] == A.footprint_radius(rob)
        (f,) = frames_of(out)
        ink[name] = float(np.mean(f.min(axis=2) < 250))  # non-white pixels
    assert ink["point"] == ink["zero"]
    # a disk of radius 0.5 m in a 4.4 m wide panel covers about pi 0.25 / 19 of the axes
    assert ink["disk"] > ink["point"] + 0.01


def test_bad_input_is_named(tmp_path: Path) -> None:
    loop = synthetic_loop((0.0, 0.0), 3)
    with pytest.raises(ValueError, match="empty"):
        A.animate([], BOX, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="gif or .mp4"):
        A.animate([loop], BOX, tmp_path / "a.png")
    with pytest.raises(ValueError, match="every"):
        A.animate([loop], BOX, tmp_path / "a.gif", every=0)
    with pytest.raises(ValueError, match="closed_loops\\[0\\]: x must"):
        A.animate([{"x": np.zeros((4, 2))}], BOX, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="plans must"):
        A.animate([{"x": loop["x"], "plans": loop["plans"][:2]}], BOX, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="workspace"):
        A.animate([loop], BOX[:2], tmp_path / "a.gif")
    if not mpl_animation.writers.is_available("ffmpeg"):
        with pytest.raises(ValueError, match="ffmpeg"):
            A.animate([loop], BOX, tmp_path / "a.mp4")


def test_a_closed_loop_without_plans_shows_its_first_prediction(tmp_path: Path) -> None:
    loop = synthetic_loop((-1.0, 0.0), 4)
    with_plans = tmp_path / "p.gif"
    first_only = tmp_path / "f.gif"
    A.animate([loop], BOX, with_plans, dpi=40)
    A.animate(
        [types.SimpleNamespace(x=loop["x"], predicted_x=loop["plans"][0])],
        BOX,
        first_only,
        dpi=40,
    )
    a, b = frames_of(with_plans), frames_of(first_only)
    np.testing.assert_array_equal(a[0], b[0])  # the same plan at k = 0
    assert np.abs(a[2] - b[2]).mean() > 0  # afterwards only one of them draws a plan


# --- against the real extension -----------------------------------------------------------------


def test_plans_along_a_loop_are_the_controllers_plans() -> None:
    import tmpc

    ctrl = paper.controller(1)
    cl = tmpc.simulate(ctrl, paper.INITIAL_STATES[2], steps=6)
    plans, mismatch = A.plans_along(ctrl, cl.x, cl.u)
    assert plans.shape == (7, 1 + 5, 3) and mismatch.shape == (6,)
    x = np.asarray(cl.x)
    # every plan starts at its closed-loop state ...
    np.testing.assert_allclose(plans[:, 0, :], x, atol=1e-12)
    # ... ends at x* (terminal equality) and begins with the input the loop applied, exactly
    # (the replay is the same computation)
    np.testing.assert_allclose(plans[:, -1, :2], np.tile(paper.TARGET[:2], (7, 1)), atol=1e-6)
    assert np.all(mismatch == 0.0), mismatch
    # the plan at k = 0 is the loop's own prediction
    np.testing.assert_array_equal(plans[0], np.asarray(cl.predicted_x))
    # and the plans are rollouts of their inputs with the exact model (6), independently
    c2 = paper.controller(1)
    for xk in x[:4]:
        c2.step(xk)
        pu, px = c2.plan
        roll = [np.asarray(xk, dtype=float)]
        for uk in pu:
            roll.append(np.asarray(tmpc.discretize(roll[-1], uk, 0.5)))
        np.testing.assert_allclose(np.asarray(roll), px, atol=1e-9)


def test_controller_plan_is_none_without_a_step() -> None:
    ctrl = paper.controller(1)
    assert ctrl.plan is None
    ctrl.step(paper.INITIAL_STATES[0])
    assert ctrl.plan is not None
    ctrl.reset()
    assert ctrl.plan is None


def test_animate_command_writes_the_gif(tmp_path: Path) -> None:
    out = tmp_path / "quick.gif"
    r = subprocess.run(
        [sys.executable, "-m", "tmpc_studies", "animate", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "[animate" in r.stderr  # progress
    with Image.open(out) as im:
        assert im.n_frames == 12 + 1  # --quick: 12 steps, one frame per step
        assert im.size == (int(A.PANEL_INCHES[0] * 40), int(A.PANEL_INCHES[1] * 40))
    assert f"wrote {out}: 13 frames" in r.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "tmpc_studies", "animate", "--out", str(tmp_path / "x.png"),
         "--quick", "--no-plans", "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode == 1 and ".gif or .mp4" in bad.stderr


def test_paper_animate_writes_the_gif_of_the_six_loops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``paper --animate`` with a short loop: one panel per horizon, a frame per step."""
    from tmpc_studies import cli

    assert cli.main(
        ["paper", "--out", str(tmp_path), "--steps", "5", "--animate", "--quiet"]
    ) == 0
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert summary["files"]["animation"] == paper.GIF
    with Image.open(tmp_path / paper.GIF) as im:
        assert im.n_frames == 6
        assert im.size == (int(2 * A.PANEL_INCHES[0] * A.DPI), int(A.PANEL_INCHES[1] * A.DPI))
    assert summary["animation"]["frames"] == 6
    assert summary["animation"]["plan_mismatch_max"] < 1e-3


def test_footprint_radius_of_the_core_robot() -> None:
    """With the core's footprint (``tmpc.Robot(..., radius=...)``) the disk radius is read."""
    import tmpc

    try:
        rob = tmpc.Robot(0.1, 0.1, 5.0, radius=0.05)
    except TypeError:
        pytest.skip("this core has no footprint radius")
    assert A.footprint_radius(rob) == 0.05
    assert A.footprint_radius(tmpc.Robot(0.1, 0.1, 5.0)) == 0.0


def test_animate_command_with_a_footprint(tmp_path: Path) -> None:
    import tmpc

    try:
        tmpc.Robot(0.1, 0.1, 5.0, radius=0.1)
    except TypeError:
        pytest.skip("this core has no footprint radius")
    base = [sys.executable, "-m", "tmpc_studies", "animate", "--quick", "--no-plans", "--quiet"]
    runs = {}
    for r in ("0", "0.2"):
        out = tmp_path / f"r{r}.gif"
        p = subprocess.run([*base, "--radius", r, "--out", str(out)], capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        runs[r] = (p.stdout, frames_of(out))
    assert "footprint radius 0.2 m" in runs["0.2"][0] and "footprint" not in runs["0"][0]
    ink = {r: float(np.mean(f[0].min(axis=2) < 250)) for r, (_, f) in runs.items()}
    assert ink["0.2"] > ink["0"] + 0.005  # three disks of 0.2 m drawn
    bad = subprocess.run([*base, "--radius", "-1", "--out", str(tmp_path / "x.gif")], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 1 and "radius" in bad.stderr
