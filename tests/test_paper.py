"""Tests of the Section VI experiment (tmpc_studies.paper), its figures (tmpc_studies.plots) and the CLI.

Two layers:

* pure tests that need no compiled extension: the figures from synthetic arrays,
  the table, the checks of (25) and of convergence, the constants of (21) in
  numpy, the CLI routing, and the whole ``paper.run`` pipeline on a stand-in for
  ``tmpc.simulate``;
* tests against the real extension ``tmpc._core``: ``python -m tmpc_studies paper`` in a
  subprocess, ``paper.controller``, and the controller's constants against the
  numpy ones.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread
from tmpc_studies import cli, paper, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ROW_KEYS = {
    "case",
    "label",
    "x0",
    "N",
    "steps",
    "V0",
    "settle_step",
    "final_error",
    "decrease_held",
    "min_margin",
    "fallbacks",
    "median_step_us",
    "max_step_us",
    "max_violation",
    "beta_satisfies_theorem",
    "motion",
}
MOTION_KEYS = {
    "direction",
    "run",
    "forward_m",
    "backward_m",
    "side",
    "left_m",
    "right_m",
    "min_x1",
    "max_x1",
    "min_x2",
    "max_x2",
}
SUMMARY_KEYS = {
    "experiment",
    "parameters",
    "constants",
    "paper_printed",
    "note",
    "tolerances",
    "rows",
    "all_decrease_held",
    "all_converged",
    "statements",
    "files",
}
README = Path(__file__).resolve().parents[1] / "README.md"
CONSTANT_KEYS = {
    "r",
    "q",
    "beta_min",
    "q_any_target",
    "beta_min_any_target",
    "beta_satisfies_theorem",
}


# --- helpers -----------------------------------------------------------------------------


def assert_png_not_blank(path: Path, min_std: float = 0.02) -> np.ndarray:
    """Assert ``path`` is a PNG with visible content; return its pixels."""
    assert path.is_file(), f"{path} was not written"
    assert path.read_bytes()[:8] == PNG_MAGIC, f"{path} is not a PNG"
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    rgb = img[..., :3]
    assert float(rgb.std()) > min_std, f"{path} looks blank (std {rgb.std():.4f})"
    # not a single-colour image with a few specks: many pixels differ from white
    assert float(np.mean(rgb.min(axis=2) < 0.9)) > 0.01
    return img


def synthetic_trace(case: int, n: int, steps: int = 30) -> dict[str, Any]:
    """A plausible closed loop from initial state ``case`` of (26) to the target."""
    x0 = paper.INITIAL_STATES[case - 1]
    tgt = paper.TARGET
    mid = np.array([0.0, 0.0]) + 0.2 * n * np.array([1.0, -1.0])

    def path(s: np.ndarray) -> np.ndarray:
        """Quadratic Bezier from x0 over ``mid`` to the target, with tangent headings."""
        s = s[:, None]
        p = (1 - s) ** 2 * x0[:2] + 2 * s * (1 - s) * mid + s**2 * tgt[:2]
        dp = 2 * (1 - s) * (mid - x0[:2]) + 2 * s * (tgt[:2] - mid)
        th = np.arctan2(dp[:, 1], dp[:, 0])
        return np.column_stack([p, th])

    k = np.arange(steps + 1)
    x = path(1 - np.exp(-k / 5.0))
    pred = path(np.linspace(0, 1, n + 5))
    value = 30.0 * np.exp(-k / (3.0 + n))
    w = 4.0 * np.exp(-np.arange(steps) / 8.0)
    wheel = np.column_stack([w * np.cos(0.5 * np.arange(steps)), -w])
    return {
        "case": case,
        "N": n,
        "predicted_x": pred,
        "x": x,
        "value": value,
        "wheel_speeds": wheel,
    }


def synthetic_traces(steps: int = 30) -> list[dict[str, Any]]:
    """Six synthetic traces: three cases times N = 1, 5."""
    return [synthetic_trace(c, n, steps) for c in (1, 2, 3) for n in (1, 5)]


class FakeClosedLoop(types.SimpleNamespace):
    """Stand-in for the result of ``tmpc.simulate``."""


def fake_tmpc(margin_offset: float = 0.0) -> types.SimpleNamespace:
    """A stand-in for the ``tmpc`` package honouring the documented contract."""
    made: list[Any] = []

    class Robot:
        def __init__(self, wheel_diameter: float, track_width: float, omega_max: float):
            self.wheel_diameter, self.track_width, self.omega_max = (
                wheel_diameter,
                track_width,
                omega_max,
            )

    class Workspace:
        def __init__(self, vertices: np.ndarray):
            self.vertices = vertices

        @staticmethod
        def box(xmin: float, xmax: float, ymin: float, ymax: float) -> Workspace:
            return Workspace(
                np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
            )

    class Controller:
        def __init__(self, robot: Robot, workspace: Workspace, **kw: Any):
            self.robot, self.workspace = robot, workspace
            self.horizon, self.dt = kw["horizon"], kw["dt"]
            self.target = np.asarray(kw["target"], dtype=float)
            self.kw = kw
            made.append(self)

        def constants(self) -> dict[str, Any]:
            return paper.reference_constants(beta=self.kw["beta"])

    def simulate(ctrl: Controller, x0: np.ndarray, steps: int) -> FakeClosedLoop:
        case = 1 + int(np.argmin(np.linalg.norm(paper.INITIAL_STATES - x0, axis=1)))
        t = synthetic_trace(case, ctrl.horizon, steps)
        t["x"][-1] = ctrl.target  # arrives exactly
        stage = 0.5 * -np.diff(t["value"])
        margin = -np.diff(t["value"]) - stage + margin_offset
        return FakeClosedLoop(
            x=t["x"],
            u=np.zeros((steps, 2)),
            value=t["value"],
            stage_cost=stage,
            decrease_margin=margin,
            wheel_speeds=t["wheel_speeds"],
            fallbacks=1,
            paths=["sqp"] * steps,
            solve_time=np.full(steps, 250e-6),
            max_violation=0.0,
            predicted_x=t["predicted_x"],
            predicted_u=np.zeros((ctrl.horizon + 4, 2)),
        )

    return types.SimpleNamespace(
        Robot=Robot,
        Workspace=Workspace,
        Controller=Controller,
        simulate=simulate,
        made=made,
    )


# --- plots, no extension needed -----------------------------------------------------------


def test_fig3_from_synthetic_arrays_is_a_non_blank_png(tmp_path: Path) -> None:
    ws = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    out = plots.plot_fig3(
        tmp_path / "fig3.png",
        synthetic_traces(),
        workspace=ws,
        target=paper.TARGET,
        case_labels={1: "one", 2: "two", 3: "three"},
    )
    assert out == tmp_path / "fig3.png"
    img = assert_png_not_blank(out)
    assert img.shape[1] > img.shape[0]  # two panels side by side


def test_fig4_from_synthetic_arrays_is_a_non_blank_png(tmp_path: Path) -> None:
    out = plots.plot_fig4(tmp_path / "fig4.png", synthetic_traces(), omega_max=5.0)
    assert_png_not_blank(out)


def test_fig4_log_panel_survives_zero_values(tmp_path: Path) -> None:
    traces = synthetic_traces()
    for t in traces:
        t["value"][-5:] = 0.0
    assert_png_not_blank(plots.plot_fig4(tmp_path / "f.png", traces, omega_max=5.0))


def test_figures_need_only_their_keys(tmp_path: Path) -> None:
    fig3_only = [
        {k: t[k] for k in ("case", "N", "predicted_x", "x")} for t in synthetic_traces()
    ]
    ws = np.array([[-2.0, -2.0], [2.0, -2.0], [0.0, 2.5]])  # any polygon
    assert_png_not_blank(
        plots.plot_fig3(
            tmp_path / "a.png", fig3_only, workspace=ws, target=[1.5, 1.5, 0.0]
        )
    )
    fig4_only = [
        {k: t[k] for k in ("case", "N", "value", "wheel_speeds")}
        for t in synthetic_traces()
    ]
    assert_png_not_blank(plots.plot_fig4(tmp_path / "b.png", fig4_only, omega_max=5.0))


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda t: t.pop("x"), "lacks 'x'"),
        (lambda t: t.update(x=np.zeros((4, 2))), "shape"),
        (lambda t: t.update(predicted_x=np.zeros((0, 3))), "shape"),
    ],
)
def test_fig3_rejects_bad_traces(tmp_path: Path, mutate: Any, match: str) -> None:
    traces = synthetic_traces()
    mutate(traces[0])
    ws = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    with pytest.raises(ValueError, match=match):
        plots.plot_fig3(tmp_path / "x.png", traces, workspace=ws, target=paper.TARGET)


def test_fig4_rejects_duplicates_and_empty_input(tmp_path: Path) -> None:
    traces = synthetic_traces()
    with pytest.raises(ValueError, match="two traces"):
        plots.plot_fig4(tmp_path / "x.png", traces + traces[:1], omega_max=5.0)
    with pytest.raises(ValueError, match="no traces"):
        plots.plot_fig4(tmp_path / "x.png", [], omega_max=5.0)
    bad = synthetic_traces()
    bad[2]["wheel_speeds"] = np.zeros(5)
    with pytest.raises(ValueError, match="wheel_speeds"):
        plots.plot_fig4(tmp_path / "x.png", bad, omega_max=5.0)


def test_robot_triangle_points_along_heading() -> None:
    tri = plots.robot_triangle([1.0, 2.0, math.pi / 2], size=0.5)
    np.testing.assert_allclose(tri[0], [1.0, 2.3], atol=1e-12)  # tip 0.6 * size ahead
    assert tri[1][1] < 2.0 and tri[2][1] < 2.0  # rear corners behind
    assert tri[1][0] < 1.0 < tri[2][0]  # left / right of the heading


def test_horizon_styles_follow_the_paper() -> None:
    assert plots.horizon_styles([5, 1, 5, 1]) == {1: "-", 5: "--"}


# --- paper.py pure parts -----------------------------------------------------------------


def test_section_vi_constants() -> None:
    assert paper.ROBOT == {"wheel_diameter": 0.1, "track_width": 0.1, "omega_max": 5.0}
    assert paper.DT == 0.5 and paper.ETA == 0.75 and paper.BETA == 10.0
    np.testing.assert_array_equal(paper.Q, np.diag([1.0, 1.0, 0.2]))
    np.testing.assert_array_equal(paper.R, np.diag([1.5, 0.5]))
    np.testing.assert_array_equal(paper.TARGET, [1.5, 1.5, 0.0])
    assert paper.INITIAL_STATES.shape == (3, 3)
    np.testing.assert_allclose(
        paper.INITIAL_STATES,
        [[-1.5, 1.5, math.pi / 2], [-1.5, -1.5, math.pi], [1.5, -1.5, 0.0]],
    )
    with pytest.raises(ValueError):
        paper.INITIAL_STATES[0, 0] = 0.0  # read-only


def test_reference_constants_match_section_vi_and_errata() -> None:
    c = paper.reference_constants()
    assert set(c) == CONSTANT_KEYS
    # r = (d w)^2 / (a^T R^-1 a), a = (2, b)
    a = np.array([2.0, 0.1])
    assert c["r"] == pytest.approx(
        0.5**2 / (a @ np.linalg.solve(paper.R, a)), rel=1e-12
    )
    assert c["r"] == pytest.approx(0.0931, abs=5e-5)
    assert c["q"] == pytest.approx(
        2 * 3.5**2 + 0.2 * math.pi**2, rel=1e-12
    )  # ≈ 26.4739
    assert c["q_any_target"] == pytest.approx(
        33.9739, abs=5e-5
    )  # the paper's printed q
    assert c["beta_min_any_target"] == pytest.approx(365.1064, rel=1e-3)
    assert c["beta_min"] == pytest.approx(c["q"] / c["r"])
    assert c["beta_satisfies_theorem"] is False
    assert paper.reference_constants(beta=400.0)["beta_satisfies_theorem"] is True


def test_settle_step() -> None:
    tol = 1e-3
    assert paper.settle_step([0.0, 0.0], tol) == 0
    assert paper.settle_step([1.0, 0.5, 1e-4, 1e-5], tol) == 2
    assert paper.settle_step([1.0, 1e-4, 1.0, 1e-4], tol) == 3  # must *stay* within
    assert paper.settle_step([1.0, 1e-4, 1.0], tol) is None
    assert paper.settle_step([1.0, float("nan"), 0.0], tol) == 2


def test_decrease_check() -> None:
    held, low = paper.decrease_check([0.1, 0.0, 1e-3], [10.0, 5.0, 2.0, 1.0])
    assert held and low == 0.0
    # round-off allowance scales with max(1, V_N(x_k))
    assert paper.decrease_check([-5e-9], [10.0])[0]
    assert not paper.decrease_check([-2e-8], [10.0])[0]
    assert not paper.decrease_check([-2e-9], [0.5])[0]
    assert not paper.decrease_check([float("nan")], [1.0])[0]
    with pytest.raises(ValueError):
        paper.decrease_check([0.0, 0.0], [1.0])


def _row(case: int, n: int, **kw: Any) -> dict[str, Any]:
    """A table row with plausible values."""
    row = {
        "case": case,
        "label": paper.CASE_LABELS[case - 1],
        "x0": [0.0, 0.0, 0.0],
        "N": n,
        "steps": 60,
        "V0": 12.3456,
        "settle_step": 30,
        "final_error": 1e-6,
        "decrease_held": True,
        "min_margin": 1e-3,
        "fallbacks": 0,
        "median_step_us": 812.4,
        "max_step_us": 4000.0,
        "max_violation": 0.0,
        "beta_satisfies_theorem": False,
    }
    row.update(kw)
    return row


def test_format_table_is_aligned_and_complete() -> None:
    rows = [_row(c, n) for c in (1, 2, 3) for n in (1, 5)]
    rows[-1].update(settle_step=None, decrease_held=False, min_margin=float("nan"))
    text = paper.format_table(rows)
    lines = text.splitlines()
    assert len(lines) == 2 + len(rows)
    assert set(lines[1]) <= {"-", " "}
    for label in paper.CASE_LABELS:
        assert label in text
    assert ">60" in lines[-1] and " no " in lines[-1]
    assert "12.3456" in text and "812" in text
    # right-aligned numeric column: the N column ends at the same offset in all lines
    header = lines[0]
    end = header.index(" N ") + 2
    assert all(line[end - 1] in "N15" for line in lines[2:])


def test_run_pipeline_on_a_stand_in_extension(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = fake_tmpc()
    monkeypatch.setattr(paper, "_tmpc", lambda: fake)
    summary = paper.run(tmp_path / "out", steps=20, horizons=(1, 5), progress=True)
    cap = capsys.readouterr()
    assert cap.err.count("[tmpc paper] run ") == 6
    assert cap.err.count("[tmpc paper] writing fig3.png and fig4.png") == 1
    for label in paper.CASE_LABELS:
        assert label in cap.out
    assert [c.horizon for c in fake.made] == [1, 5, 1, 5, 1, 5]
    assert fake.made[0].kw["beta"] == 10.0 and fake.made[0].kw["dt"] == 0.5
    written = json.loads(
        (tmp_path / "out" / "summary.json").read_text(encoding="utf-8")
    )
    assert written == summary
    assert set(summary) == SUMMARY_KEYS
    assert set(summary["constants"]) == CONSTANT_KEYS
    assert "33.97" in summary["note"] and "ERRATA" in summary["note"]
    assert len(summary["rows"]) == 6
    for row in summary["rows"]:
        assert set(row) == ROW_KEYS
        assert (
            row["steps"] == 20
            and row["settle_step"] == 20
            and row["final_error"] == 0.0
        )
        assert row["decrease_held"] and row["fallbacks"] == 1
        assert row["median_step_us"] == pytest.approx(250.0)
        assert row["beta_satisfies_theorem"] is False
    assert summary["all_decrease_held"] and summary["all_converged"]
    assert_png_not_blank(tmp_path / "out" / "fig3.png")
    assert_png_not_blank(tmp_path / "out" / "fig4.png")


def test_run_reports_a_violated_decrease(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(paper, "_tmpc", lambda: fake_tmpc(margin_offset=-100.0))
    summary = paper.run(
        tmp_path, steps=5, horizons=(2,), progress=False, print_table=False
    )
    assert len(summary["rows"]) == 3
    assert not summary["all_decrease_held"]
    assert all(r["min_margin"] < 0 and not r["decrease_held"] for r in summary["rows"])


@pytest.mark.parametrize("kw", [{"steps": 0}, {"horizons": ()}, {"horizons": (1, 0)}])
def test_run_rejects_bad_arguments(tmp_path: Path, kw: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        paper.run(tmp_path, progress=False, **kw)


# --- CLI, no extension needed ------------------------------------------------------------


def test_cli_usage_errors_return_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert cli.main(["paper", "--steps", "0"]) == 2
    assert cli.main(["paper", "--horizons"]) == 2
    assert cli.main(["bench"]) == 2
    assert cli.main(["nonsense"]) == 2
    assert "--steps" in capsys.readouterr().err


def test_cli_help_lists_all_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("paper", "bench", "campaign"):
        assert word in out
    assert cli.main(["bench", "--help"]) == 0
    assert "peers" in capsys.readouterr().out


def test_cli_paper_passes_arguments_and_prints_the_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(paper, "_tmpc", lambda: fake_tmpc())
    rc = cli.main(
        [
            "paper",
            "--out",
            str(tmp_path),
            "--steps",
            "7",
            "--horizons",
            "2",
            "3",
            "--quiet",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0
    assert cap.err == ""  # --quiet
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert (
        summary["parameters"]["horizons"] == [2, 3]
        and summary["parameters"]["steps"] == 7
    )
    assert (
        cap.out.count(paper.CASE_LABELS[2]) == 2
    )  # table printed once, 2 rows per case
    assert "summary.json" in cap.out


def test_cli_paper_failure_is_reported(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def boom(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(paper, "run", boom)
    assert cli.main(["paper", "--out", "unused"]) == 1
    assert "RuntimeError: solver exploded" in capsys.readouterr().err


def test_cli_delegates_bench_peers_and_campaign(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[tuple[str, list[str]]] = []
    for name, rc in (("tmpc_studies.bench_peers", None), ("tmpc_studies.campaign", 3)):
        mod = types.ModuleType(name)
        mod.main = lambda argv, name=name, rc=rc: calls.append((name, list(argv))) or rc
        monkeypatch.setitem(sys.modules, name, mod)
    assert cli.main(["bench", "peers", "--fast", "x"]) == 0
    assert cli.main(["campaign", "--help"]) == 3
    assert calls == [
        ("tmpc_studies.bench_peers", ["--fast", "x"]),
        ("tmpc_studies.campaign", ["--help"]),
    ]


def test_cli_register_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "DELEGATED", dict(cli.DELEGATED))
    mod = types.ModuleType("tmpc_test_extra_cmd")
    mod.main = lambda argv: len(argv)
    monkeypatch.setitem(sys.modules, "tmpc_test_extra_cmd", mod)
    cli.register_command(["extra"], "tmpc_test_extra_cmd", "test")
    assert cli.main(["extra", "a", "b"]) == 2
    cli.register_command(["extra2"], "tmpc_test_no_such_module_xyz")
    assert cli.main(["extra2"]) == 2
    with pytest.raises(ValueError):
        cli.register_command(["paper"], "x")


# --- against the real extension -----------------------------------------------------------


@pytest.fixture(scope="module")
def paper_cli_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Run the README's ``python -m tmpc_studies paper --out DIR`` once; return (DIR, stdout)."""
    out = tmp_path_factory.mktemp("paper") / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "tmpc_studies", "paper", "--out", str(out)],
        check=False,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    )
    assert proc.stderr.count("[tmpc paper] run ") == 6  # progress lines
    assert proc.stderr.count("[tmpc paper] writing") == 1
    return out, proc.stdout


def test_cli_paper_writes_figures_and_summary(paper_cli_run: tuple[Path, str]) -> None:
    out, stdout = paper_cli_run
    assert_png_not_blank(out / "fig3.png")
    assert_png_not_blank(out / "fig4.png")
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert set(summary) == SUMMARY_KEYS
    assert CONSTANT_KEYS <= set(summary["constants"])
    rows = summary["rows"]
    assert len(rows) == 6
    assert sorted((r["case"], r["N"]) for r in rows) == [
        (c, n) for c in (1, 2, 3) for n in (1, 5)
    ]
    for r in rows:
        assert set(r) == ROW_KEYS
        assert set(r["motion"]) == MOTION_KEYS
        assert r["steps"] == paper.STEPS == 60
        assert r["V0"] > 0
        assert r["beta_satisfies_theorem"] is False  # beta = 10 < q / r
    for label in paper.CASE_LABELS:
        assert label in stdout
    assert paper.format_table(rows) in stdout


def test_cli_paper_value_decreases(paper_cli_run: tuple[Path, str]) -> None:
    """(25) holds numerically at every step (Section VI), although beta < beta_min."""
    out, _ = paper_cli_run
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    bad = [
        (r["case"], r["N"], r["min_margin"])
        for r in summary["rows"]
        if not r["decrease_held"]
    ]
    assert not bad, f"(25) violated in (case, N, min margin): {bad}"
    assert summary["all_decrease_held"]


def test_controller_horizon_and_defaults() -> None:
    ctrl = paper.controller(1)
    assert ctrl.horizon == 1
    assert ctrl.dt == pytest.approx(paper.DT)
    np.testing.assert_allclose(ctrl.target, paper.TARGET)
    assert ctrl.robot.omega_max == pytest.approx(paper.OMEGA_MAX)
    np.testing.assert_allclose(
        np.sort(np.asarray(ctrl.workspace.vertices), axis=0),
        np.sort([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]], axis=0),
    )
    assert paper.controller().horizon == 5
    assert paper.controller(3, beta=400.0).constants()["beta_satisfies_theorem"] is True


def test_controller_constants_match_numpy_reference() -> None:
    got = paper.controller(1).constants()
    want = paper.reference_constants()
    assert set(want) <= set(got)
    for key in ("r", "q", "beta_min", "q_any_target", "beta_min_any_target"):
        assert got[key] == pytest.approx(want[key], rel=1e-9), key
    assert bool(got["beta_satisfies_theorem"]) is False


def test_first_predicted_step_is_the_feedback() -> None:
    """cl.predicted_u[0] is the input applied at k = 0, and the table covers every case."""
    import tmpc

    x0 = paper.INITIAL_STATES[2]
    cl = tmpc.simulate(paper.controller(1), x0, steps=2)
    assert cl.predicted_x.shape == (1 + 5, 3) and cl.predicted_u.shape == (1 + 4, 2)
    np.testing.assert_allclose(cl.predicted_x[0], x0, atol=1e-12)
    np.testing.assert_allclose(cl.u[0], cl.predicted_u[0], atol=1e-9)
    np.testing.assert_allclose(cl.predicted_x[-1], paper.TARGET, atol=1e-5)
    row = paper.summarize_run(
        cl,
        case=3,
        horizon=1,
        x0=x0,
        target=paper.TARGET,
        constants=paper.controller(1).constants(),
    )
    assert paper.CASE_LABELS[2] in paper.format_table([row])


# --- the facts behind the README's words ----------------------------------------------------


def _unicycle_steps(x0: Any, u: np.ndarray, dt: float) -> np.ndarray:
    """States of straight-or-turning steps by the exact unicycle solution (6)/(7), in numpy."""
    xs = [np.asarray(x0, dtype=float)]
    for u1, u2 in u:
        x1, x2, th = xs[-1]
        if abs(u2) < 1e-12:
            nxt = [x1 + u1 * dt * math.cos(th), x2 + u1 * dt * math.sin(th), th]
        else:
            r = u1 / u2
            nxt = [
                x1 + r * (math.sin(th + u2 * dt) - math.sin(th)),
                x2 - r * (math.cos(th + u2 * dt) - math.cos(th)),
                th + u2 * dt,
            ]
        xs.append(np.array(nxt))
    return np.array(xs)


def test_motion_facts_against_the_path_driven() -> None:
    """Path lengths against a dense polyline of the exact path; side and runs by hand."""
    rng = np.random.default_rng(3)
    dt = 0.5
    u = np.column_stack([rng.uniform(-0.1, 0.25, 30), rng.uniform(-1.0, 1.0, 30)])
    u[:7, 0] = np.abs(u[:7, 0]) + 0.01  # a forward run first: steps 0..6
    u[7, 0] = -0.05
    x = _unicycle_steps([0.0, 0.0, 0.3], u, dt)
    m = paper.motion_facts(x, u, target=[1.0, 1.0, 0.0], dt=dt)
    # arc length of every step from 200 sub-steps of the exact solution
    fwd = bwd = 0.0
    for k in range(len(u)):
        sub = _unicycle_steps(x[k], np.tile(u[k], (200, 1)), dt / 200)
        length = float(np.sum(np.hypot(*np.diff(sub[:, :2], axis=0).T)))
        fwd, bwd = (fwd + length, bwd) if u[k, 0] > 0 else (fwd, bwd + length)
    assert m["forward_m"] == pytest.approx(fwd, rel=1e-6)
    assert m["backward_m"] == pytest.approx(bwd, rel=1e-6)
    assert fwd > bwd and m["direction"] == "forward"
    assert m["run"] == [0, 6]  # the first run of u1 > 0
    assert m["min_x1"] == x[:, 0].min() and m["max_x2"] == x[:, 1].max()


@pytest.mark.parametrize("sign, side", [(1.0, "left"), (-1.0, "right")])
def test_motion_facts_side_of_the_line(sign: float, side: str) -> None:
    # from (0, 0) to (2, 0): a detour through (1, sign * 0.8) lies left (+x2) or right
    t = np.linspace(0, 1, 21)
    x = np.column_stack([2 * t, sign * 0.8 * np.sin(math.pi * t), np.zeros_like(t)])
    x[3, 1] = -sign * 0.1  # a small excursion to the other side
    u = np.column_stack([np.full(20, 0.2), np.zeros(20)])
    m = paper.motion_facts(x, u, target=[2.0, 0.0, 0.0], dt=0.5)
    assert m["side"] == side
    assert m[f"{side}_m"] == pytest.approx(0.8)
    assert m[("right" if side == "left" else "left") + "_m"] == pytest.approx(0.1)
    assert m["direction"] == "forward" and m["run"] == [0, 19]
    assert m["backward_m"] == 0.0 and m["forward_m"] == pytest.approx(20 * 0.2 * 0.5)


def _motion_row(n: int, direction: str, side: str, run: list[int]) -> dict[str, Any]:
    fwd = direction == "forward"
    return {
        "case": paper.PARKING_CASE,
        "N": n,
        "motion": {
            "direction": direction, "run": run, "side": side,
            "forward_m": 3.2 if fwd else 0.1, "backward_m": 0.15 if fwd else 3.0,
            "min_x1": 1.234, "max_x1": 1.6, "min_x2": -1.5, "max_x2": 1.5,
            "left_m": 0.3, "right_m": 0.1,
        },
    }  # fmt: skip


def test_parking_statement_says_what_the_rows_say() -> None:
    same = [_motion_row(5, "forward", "left", [0, 28]), _motion_row(1, "forward", "left", [0, 26])]
    text = paper.parking_statement(same)
    assert text.startswith(
        "In the parallel-parking case both horizons drive forward around the left of the line"
    )
    assert text.index("N = 1: u1 > 0 for steps 0–26") < text.index("N = 5: u1 > 0 for steps 0–28")
    assert "3.20 m forward, smallest x1 1.23 m, then 0.15 m backward onto x*" in text
    mixed = [_motion_row(1, "forward", "left", [0, 26]), _motion_row(5, "backward", "right", [2, 30])]
    text = paper.parking_statement(mixed)
    assert "N = 1 drives forward around the left" in text
    assert "N = 5 drives backward around the right (u1 < 0 for steps 2–30, 3.00 m backward" in text
    assert "both horizons" not in text
    with pytest.raises(ValueError, match="no row of case 3"):
        paper.parking_statement([{**same[0], "case": 1}])


def test_table_and_footer_fit_100_columns() -> None:
    rows = [_row(c, n, max_step_us=258441.0, min_margin=-4.89e-21) for c in (1, 2, 3) for n in (1, 5)]
    summary = {"rows": rows, "constants": paper.reference_constants()}
    text = paper.format_table(rows) + "\n" + paper.table_footer(summary)
    assert max(len(line) for line in text.splitlines()) <= 100
    assert "Theorem 6's condition does not hold" in text and "284.5" in text


def test_cli_paper_quick_runs_fewer_loops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = fake_tmpc()
    monkeypatch.setattr(paper, "_tmpc", lambda: fake)
    assert cli.main(["paper", "--out", str(tmp_path), "--quick", "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert summary["parameters"]["steps"] == paper.QUICK_STEPS == 30
    assert summary["parameters"]["horizons"] == list(paper.QUICK_HORIZONS) == [1]
    assert len(fake.made) == 3 and {c.horizon for c in fake.made} == {1}
    # explicit options win over --quick
    assert cli.main(["paper", "--out", str(tmp_path), "--quick", "--steps", "4", "--horizons", "2,3", "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert summary["parameters"]["steps"] == 4 and summary["parameters"]["horizons"] == [2, 3]


def test_cli_paper_quick_with_the_extension(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "tmpc_studies", "paper", "--quick", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("[tmpc paper] run ") == 3
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert [(r["case"], r["N"], r["steps"]) for r in summary["rows"]] == [
        (c, 1, 30) for c in (1, 2, 3)
    ]
    assert summary["all_decrease_held"]
    for name in ("fig3.png", "fig4.png"):
        assert_png_not_blank(tmp_path / name)
    lines = proc.stdout.splitlines()
    assert [ln for ln in lines if ln.startswith("wrote ")] == [
        f"wrote {tmp_path / name}" for name in ("summary.json", "fig3.png", "fig4.png")
    ]
    assert max(len(line) for line in lines if not line.startswith("wrote ")) <= 100


# --- the README's paper section against the experiment's output ------------------------------


def _readme() -> str:
    return README.read_text(encoding="utf-8")


def _flat(text: str) -> str:
    """Whitespace (line breaks of the Markdown source) collapsed to single spaces."""
    return " ".join(text.split())


def _readme_table() -> list[str]:
    """The row lines of the README's table of the paper command's output."""
    text = _readme()
    start = text.index("Output of the first command")
    block = text[text.index("```text", start) + len("```text") : text.index("```\n", text.index("```text", start) + 7)]
    lines = [ln for ln in block.strip("\n").splitlines() if ln.strip()]
    return [ln for ln in lines[2:] if "  " in ln and not ln.startswith(("settle:", "min margin:", "beta"))]


def test_readme_parking_sentence_is_the_experiments(paper_cli_run: tuple[Path, str]) -> None:
    out, _ = paper_cli_run
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    sentence = summary["statements"]["parking"]
    assert sentence == paper.parking_statement(summary["rows"])
    assert sentence in _flat(_readme()), f"README does not say: {sentence}"
    # from the data: both horizons take the same way around (one of two mirror-image minima of
    # equal value, see the next test), and the README says which
    park = [r for r in summary["rows"] if r["case"] == paper.PARKING_CASE]
    ways = {(r["motion"]["direction"], r["motion"]["side"]) for r in park}
    assert len(ways) == 1
    (direction, side), = ways
    assert f"both horizons drive {direction} around the {side}" in _flat(_readme())


def test_parking_plan_and_its_mirror_image_have_the_same_value() -> None:
    """The README's remark on the parking case: the cold plan with every input negated is
    admissible and has the same value (evaluated independently by ``Controller.evaluate``), so
    the direction the loop takes is a tie between two minima."""
    import tmpc

    for n in (1, 5):
        s = tmpc.setup("paper")
        ctrl = tmpc.Controller(
            tmpc.Robot(
                wheel_diameter=s["wheel_diameter"],
                track_width=s["track_width"],
                omega_max=s["omega_max"],
            ),
            tmpc.Workspace.polygon(np.asarray(s["vertices"])),
            target=s["target"], dt=s["dt"], eta=s["eta"], beta=s["beta"], Q=s["Q"], R=s["R"],
            horizon=n,
        )  # fmt: skip
        x0 = np.array(paper.INITIAL_STATES[paper.PARKING_CASE - 1])
        sol = ctrl.solve(x0)
        u = np.asarray(sol.u)
        cost, viol = ctrl.evaluate(x0, -u)
        assert viol <= 1e-9
        assert abs(cost - sol.cost) <= 1e-9 * sol.cost
        # a different plan: the first input drives and turns (its negation the other way)
        assert abs(u[0, 0]) > 0.05 and abs(u[0, 1]) > 1.0


def test_readme_table_is_the_experiments(paper_cli_run: tuple[Path, str]) -> None:
    """Every column but the timings and the round-off margins, row by row."""
    out, stdout = paper_cli_run
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    ours = [line for line in paper.format_table(summary["rows"]).splitlines()[2:]]
    theirs = _readme_table()
    assert len(theirs) == len(ours) == 6
    pick = [0, 1, 2, 3, 5, 7]  # x0, N, V_N(x0), settle, (25), fallbacks
    for a, b in zip(theirs, ours):
        ca, cb = re.split(r"\s{2,}", a.strip()), re.split(r"\s{2,}", b.strip())
        assert [ca[i] for i in pick] == [cb[i] for i in pick], (a, b)
        assert float(ca[4]) < paper.CONVERGENCE_TOL and float(cb[4]) < paper.CONVERGENCE_TOL
    # the footer is printed as the README shows it
    footer = paper.table_footer(summary)
    assert footer in stdout and footer in _readme()


def test_readme_numbers_of_the_paper_section(paper_cli_run: tuple[Path, str]) -> None:
    out, _ = paper_cli_run
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    text = _flat(_readme())
    rows = summary["rows"]
    fb1 = sum(r["fallbacks"] for r in rows if r["N"] == 1)
    fb5 = sum(r["fallbacks"] for r in rows if r["N"] == 5)
    words = {1: "one", 2: "two", 3: "three", 4: "four"}
    assert f"The {words[fb1]} fallbacks (N = 1)" in text
    assert fb5 == 0 and "the N = 5 loops have none" in text
    k = summary["constants"]
    assert f"r = {k['r']:.4f} and q = {k['q']:.4f}" in text
    assert f"beta_min = q/r = {k['beta_min']:.1f}" in text
    assert f"q = {paper.PAPER_PRINTED['q']:.4f}" in text and f"q_any_target" in text
    assert summary["all_converged"] and "Every loop reaches the target" in text
    assert summary["all_decrease_held"] and "(25) holds at every step" in text
    # the quick-start paragraph: what the command runs and writes
    assert "three starts, N = 1 and N = 5, 60 closed-loop steps each" in text
    assert summary["parameters"]["horizons"] == [1, 5] and summary["parameters"]["steps"] == 60
    for name in summary["files"].values():
        assert f"out/paper/{name}" in text


# --- what the figures say ---------------------------------------------------------------------


def test_thin_poses_against_brute_force() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        n = int(rng.integers(1, 40))
        poses = np.column_stack([np.cumsum(rng.uniform(-0.1, 0.1, (n, 2)), axis=0), rng.uniform(-3, 3, n)])
        gap = float(rng.uniform(0.0, 0.2))
        keep = list(plots.thin_poses(poses, gap))
        assert keep[0] == 0 and keep == sorted(set(keep))
        # brute force: walk the poses, keep one iff it is >= gap from the last kept
        last, want = None, []
        for i, p in enumerate(poses):
            if last is None or math.dist(p[:2], poses[last][:2]) >= gap:
                want.append(i)
                last = i
        assert keep == want
    # turning on the spot: one robot; 0 keeps all
    spot = np.array([[0.0, 0.0, a] for a in np.linspace(0, 3, 5)])
    assert list(plots.thin_poses(spot, 0.1)) == [0]
    assert list(plots.thin_poses(spot, 0.0)) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="min_gap"):
        plots.thin_poses(spot, -1.0)


def _texts(fig: Any) -> list[str]:
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]


def test_fig3_legend_explains_the_robots_and_thins_them() -> None:
    ws = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    traces = synthetic_traces()
    spot = np.array(traces[0]["predicted_x"])
    spot[1:4, :2] = spot[0, :2]  # three turns on the spot after the start
    traces[0]["predicted_x"] = spot
    fig = plots.figure3(traces, workspace=ws, target=paper.TARGET)
    legend = " | ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert "N = 1: solid line, robot filled" in legend
    assert "N = 5: dashed line, robot hollow" in legend
    assert "target pose x* (black outline" in legend
    ax_a = fig.axes[0]
    assert "none within 0.12 m" in ax_a.get_title()
    robots = [p for p in ax_a.patches if len(p.get_xy()) == 4]  # closed triangles
    want = sum(len(plots.thin_poses(np.asarray(t["predicted_x"]), plots.MIN_GAP)) for t in traces)
    assert len(robots) == want + 1  # + the target outline
    every = plots.figure3(traces, workspace=ws, target=paper.TARGET, min_gap=0.0)
    assert len([p for p in every.axes[0].patches if len(p.get_xy()) == 4]) == 1 + sum(
        len(t["predicted_x"]) for t in traces
    )
    # the footprint: one disk per robot drawn, only with a radius
    assert not [p for p in ax_a.patches if type(p).__name__ == "Circle"]
    disk = plots.figure3(traces, workspace=ws, target=paper.TARGET, footprint_radius=0.2)
    circles = [p for p in disk.axes[0].patches if type(p).__name__ == "Circle"]
    assert len(circles) == want and all(c.get_radius() == 0.2 for c in circles)
    assert "footprint disk, radius 0.2 m" in [t.get_text() for t in disk.legends[0].get_texts()]
    assert "footprint" not in legend


def test_fig4_titles_units_and_log_floor() -> None:
    traces = synthetic_traces()
    traces[0]["value"][-10:] = 1e-19  # below the floor
    traces[1]["value"][-3:] = 0.0
    fig = plots.figure4(traces, omega_max=5.0)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("(a1)") and titles[1].startswith("(a2)")
    assert f"below {plots.LOG_FLOOR:.0e}" in titles[1]
    assert all(t.startswith("(b)") for t in titles[2:])
    assert len(set(titles)) == len(titles)
    ylabels = [ax.get_ylabel() for ax in fig.axes[2:] if ax.get_ylabel()]
    assert ylabels and all("[rad/s]" in y for y in ylabels)
    assert not any("1/s" in t for t in _texts(fig))
    ax_log = fig.axes[1]
    for line in ax_log.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        y = y[np.isfinite(y)]
        assert y.size == 0 or y.min() >= plots.LOG_FLOOR
    assert ax_log.get_ylim()[0] < plots.LOG_FLOOR
