"""The randomized closed-loop campaign (tmpc.campaign): a quick campaign, local vs Dask, faults.

The quick campaign runs the first starts of every setup for N = 1, 3, 5 on two local worker
processes, and again on a real ``distributed.LocalCluster`` (two worker processes, TCP on
loopback): everything but the wall times must be identical.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tmpc
from tmpc import campaign as C

QUICK: dict[str, Any] = {
    "setups": tuple(C.SETUPS),
    "horizons": (1, 3, 5),
    "starts": 3,
    "seed": 0,
    "steps": 80,
    "chunk": 2,
    "progress": False,
}

ROW_KEYS = {
    "setup", "horizon", "case", "runs", "converged", "converged_fraction", "steps_median",
    "steps_max", "final_error_max", "max_violation", "violating_runs", "decrease_failures",
    "decrease_failure_runs", "min_rel_margin", "fallbacks", "steps_total", "paths", "statuses",
    "max_input_load", "max_turn_load", "nonfinite_inputs", "errors", "error_messages",
    "clipped_steps", "max_clip", "plant_max_outside", "neighbourhood", "step_time_us",
    "unconverged",
}  # fmt: skip


@pytest.fixture(scope="module")
def local_report() -> dict[str, Any]:
    return C.run_campaign(workers=2, **QUICK)


@pytest.fixture(scope="module")
def fault_report() -> dict[str, Any]:
    return C.run_faults(
        setups=("paper", "pentagon"), horizons=(1,), starts=2, workers=2, progress=False
    )


# --- starts -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(C.SETUPS))
def test_starts_are_seeded_uniform_in_x_and_e(name: str) -> None:
    s = C.SETUPS[name]
    a = C.sample_starts(s, 300, seed=7)
    np.testing.assert_array_equal(a, C.sample_starts(s, 300, seed=7))
    np.testing.assert_array_equal(
        a[:10], C.sample_starts(s, 10, seed=7)
    )  # prefix-stable
    assert not np.array_equal(a, C.sample_starts(s, 300, seed=8))
    ws = s.workspace()
    assert all(ws.contains(p[:2], 0.0) for p in a)
    h = a[:, 2] - s.target[2]
    assert np.all(np.abs(h) <= math.pi)
    # spread over all headings and the whole workspace
    assert h.min() < -2.5 and h.max() > 2.5
    v = np.array(s.vertices)
    span = np.ptp(v, axis=0)
    assert np.all(np.ptp(a[:, :2], axis=0) > 0.8 * span)


def test_setups_are_valid_and_as_described() -> None:
    assert len(C.SETUPS) >= 3
    assert len(C.SETUPS["pentagon"].vertices) >= 5
    w = np.array(C.SETUPS["wide"].vertices)
    assert np.ptp(w[:, 0]) != np.ptp(w[:, 1])  # non-square rectangle
    assert C.SETUPS["wide"].dt != C.SETUPS["paper"].dt
    for s in C.SETUPS.values():
        ws = s.workspace()
        np.testing.assert_allclose(ws.vertices, np.array(s.vertices), atol=1e-15)
        if s.name != "paper":  # targets near the boundary
            d = -np.max(ws.normals @ np.array(s.target[:2]) - ws.offsets)
            assert 0.0 < d <= 0.2


# --- one closed loop ------------------------------------------------------------------------


def test_closed_loop_reproduces_simulate() -> None:
    s = C.SETUPS["pentagon"]
    ctrl = s.controller(3)
    x0 = C.sample_starts(s, 1, seed=3)[0]
    rec = C.closed_loop(ctrl, s, x0, 60)
    cl = tmpc.simulate(ctrl, x0, steps=60)
    assert rec["fallbacks"] == cl.fallbacks
    assert rec["paths"] == {p: cl.paths.count(p) for p in set(cl.paths)}
    assert rec["max_violation"] == pytest.approx(cl.max_violation, abs=1e-12)
    err = np.linalg.norm(cl.x - ctrl.target, axis=1)
    assert rec["final_error"] == pytest.approx(err[-1], abs=1e-15)
    held = cl.decrease_margin >= -1e-9 * np.maximum(1.0, cl.value[:-1])
    assert rec["decrease_failures"] == int(np.sum(~held))
    assert rec["value0"] == cl.value[0]
    # a controller's history does not change a run
    again = C.closed_loop(s.controller(3), s, x0, 60)
    assert C.deterministic(again) == C.deterministic(rec)


def test_outside_x_raises_and_the_campaign_clips() -> None:
    s = C.SETUPS["paper"]
    ctrl = s.controller(1)
    with pytest.raises(tmpc.TmpcError, match="`x`"):
        ctrl.step([2.0 + 1e-6, 0.0, 0.0])
    # noise of 3 cm at a target 3.3 cm from an edge: measurements outside C are projected,
    # never an error
    s = C.SETUPS["pentagon"]
    case = C.Case("edge_noise", "test", noise=0.03)
    rng = np.random.default_rng(0)
    rec = C.closed_loop(s.controller(1), s, s.target, 30, case, rng)
    assert rec["completed"] and rec["errors"] == []
    assert rec["clipped_steps"] > 0 and 0.0 < rec["max_clip"] < 0.2
    assert rec["max_input_load"] <= 1.0 + 1e-9 and rec["max_turn_load"] <= 1.0 + 1e-9


# --- the quick campaign ----------------------------------------------------------------------


def test_quick_campaign_report(local_report: dict[str, Any]) -> None:
    rep = local_report
    assert {
        "config",
        "engine",
        "workers",
        "setups",
        "results",
        "runs",
        "decrease_recheck",
        "elapsed_s",
    } <= set(rep)
    assert rep["decrease_recheck"] == []
    assert rep["engine"] == "local"
    assert len(rep["results"]) == len(C.SETUPS) * 3
    assert len(rep["runs"]) == len(C.SETUPS) * 3 * QUICK["starts"]
    for s in rep["setups"].values():
        assert {"r", "q", "beta_min"} <= set(s["constants"])
    for row in rep["results"]:
        assert set(row) == ROW_KEYS
        assert row["runs"] == QUICK["starts"]
        assert row["converged_fraction"] == 1.0, row["unconverged"]
        assert row["violating_runs"] == 0 and row["max_violation"] <= C.VIOLATION_TOL
        assert row["decrease_failures"] == 0
        assert row["errors"] == 0 and row["nonfinite_inputs"] == 0
        assert (
            row["max_input_load"] <= 1.0 + 1e-9 and row["max_turn_load"] <= 1.0 + 1e-9
        )
        assert row["steps_total"] == QUICK["starts"] * QUICK["steps"]
        assert sum(row["statuses"].values()) == row["steps_total"]
        assert row["paths"].get("cold") == QUICK["starts"]
        t = row["step_time_us"]
        assert (
            0
            < t["warm"]["p50"]
            <= t["warm"]["p90"]
            <= t["warm"]["p99"]
            <= t["warm"]["max"]
        )
        assert 0 < row["steps_median"] <= row["steps_max"] <= QUICK["steps"]


def test_decrease_failures_are_rechecked_with_theorem_beta() -> None:
    # start 509 of the paper setup (seed 0), N = 1: with beta = 10 < q/r the value decrease
    # (25) fails at k = 0 (the shifted sequence needs the alpha split of u_N); with
    # beta = 1.01 q/r (Theorem 6) it holds at every step
    s = C.SETUPS["paper"]
    x0 = C.sample_starts(s, 510, seed=0)[509]
    rec = C.closed_loop(s.controller(1), s, x0, 80, index=509)
    again = C._recheck_decrease([rec], (C.NOMINAL,), 80, 0, 1, None, False)
    assert len(again) == (1 if rec["decrease_failures"] else 0)
    for a in again:
        assert a["failures"] == rec["decrease_failures"] > 0
        assert a["theorem_beta_failures"] == 0 and a["theorem_beta_converged"]
        assert "beta = 1.01 q/r" in "\n".join(C._recheck_lines(again))


def test_aggregation_is_order_independent(local_report: dict[str, Any]) -> None:
    runs = [dict(r, times=[1e-3, 2e-3]) for r in local_report["runs"]]
    shuffled = runs[:]
    random.Random(1).shuffle(shuffled)

    def key(r: dict[str, Any]) -> tuple[str, int, str]:
        return (r["setup"], r["horizon"], r["case"])

    assert sorted(C.summarize(runs), key=key) == sorted(C.summarize(shuffled), key=key)


def test_local_equals_dask(local_report: dict[str, Any]) -> None:
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            protocol="tcp",
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask_report = C.run_campaign(client=client, **QUICK)
        # a scheduler address (as `--scheduler ADDRESS`): a client is opened and closed
        sub = {**QUICK, "setups": ("wide",), "horizons": (1,)}
        by_address = C.run_campaign(scheduler=cluster.scheduler_address, **sub)
    assert C.deterministic(by_address["runs"]) == C.deterministic(
        [r for r in local_report["runs"] if r["setup"] == "wide" and r["horizon"] == 1]
    )
    assert dask_report["engine"] == "dask"
    assert C.deterministic(dask_report) == C.deterministic(local_report)


def test_threads_of_one_process_give_the_same_records() -> None:
    # Dask with processes=False runs items in threads: controllers are per thread
    from concurrent.futures import ThreadPoolExecutor

    items = C.work_items(["wide"], [1], 4, 0, 40, chunk=1)
    seq = [C.run_item(it) for it in items]
    with ThreadPoolExecutor(max_workers=2) as pool:
        par = list(pool.map(C.run_item, items))
    assert C.deterministic(par) == C.deterministic(seq)


def test_report_files(local_report: dict[str, Any], tmp_path: Path) -> None:
    paths = C.write_report(local_report, tmp_path / "out")
    data = json.loads(paths["json"].read_text())
    assert C.deterministic(data["results"]) == C.deterministic(local_report["results"])
    md = paths["markdown"].read_text()
    assert md.count("\n| paper |") == 3 and "## Results" in md
    png = paths["plot"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    argv = ["--out", str(out), "--quick", "--setups", "paper", "--horizons", "1"]
    assert C.main([*argv, "--starts", "2", "--workers", "1", "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {
        "campaign.json",
        "campaign.md",
        "starts.png",
    }
    assert "| paper | 1 | 2 | 100.0% |" in capsys.readouterr().out
    assert tmpc.cli.main(["campaign", "--out", str(out), "--setups", "nope"]) == 2
    assert C.main(["--out", str(out), "--starts", "0"]) == 2
    assert C.main([]) == 2  # --out is required


# --- faults and disturbances -------------------------------------------------------------------


def test_faults_keep_inputs_admissible(fault_report: dict[str, Any]) -> None:
    rows = fault_report["results"]
    assert {r["case"] for r in rows} == {c.name for c in C.FAULT_CASES}
    for r in rows:
        # never an error for a state in X∩E, never an input outside U or D, never NaN
        assert r["errors"] == 0, r["error_messages"]
        assert r["nonfinite_inputs"] == 0
        assert r["max_input_load"] <= 1.0 + 1e-9, r
        assert r["max_turn_load"] <= 1.0 + 1e-9, r
        assert r["steps_total"] == r["runs"] * 80


def test_faults_converge(fault_report: dict[str, Any]) -> None:
    by = {(r["case"], r["setup"]): r for r in fault_report["results"]}
    for setup in ("paper", "pentagon"):
        for case in (
            "sqp_1_iteration",
            "time_budget_1us",
            "sqp_1_iteration_theorem_beta",
            "qp_fail_all",
            "qp_fail_every_3",
        ):
            r = by[case, setup]
            assert r["converged_fraction"] == 1.0, (case, setup)
            assert r["violating_runs"] == 0
            assert r["fallbacks"] > 0  # the certified fallback carries these loops
        # every QP failing: a solve either fails (numerical_failure) or converges without a QP
        # (the warm start already meets the KKT test)
        statuses = by["qp_fail_all", setup]["statuses"]
        assert "cold:numerical_failure" in statuses, statuses
        assert all(
            k.endswith((":numerical_failure", ":converged")) for k in statuses
        ), statuses
        # with beta >= q/r the decrease (25) holds even with one SQP iteration (Theorem 6)
        assert by["sqp_1_iteration_theorem_beta", setup]["decrease_failures"] == 0
        # ±5 % wheel-speed errors, and a one-step delay compensated by prediction: converge
        assert by["wheel_5pct", setup]["converged_fraction"] == 1.0
        assert by["delay_1_compensated", setup]["converged_fraction"] == 1.0
        # noise: a neighbourhood of x* that shrinks with the noise level
        nb = [by[f"noise_{s:g}", setup]["neighbourhood"]["max"] for s in C.NOISE_LEVELS]
        assert nb[0] < 0.1 and nb[0] < nb[-1] < 1.0
    assert len(fault_report["noise_neighbourhood"]) == 2 * len(C.NOISE_LEVELS)


# regression: an applied sequence violated C by 2.3e-8 and the next state was rejected
def test_nominal_loop_from_pentagon_start_756_stays_in_x() -> None:
    s = C.SETUPS["pentagon"]
    x0 = C.sample_starts(s, 757, seed=0)[756]
    rec = C.closed_loop(s.controller(5), s, x0, 80, index=756)
    assert rec["errors"] == [], rec["errors"]
    assert rec["violating_steps"] == 0 and rec["converged"]
