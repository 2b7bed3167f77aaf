"""The randomized closed-loop campaign (tmpc_studies.campaign): a quick campaign, local vs Dask, faults.

The quick campaign runs the first starts of every setup for N = 1, 3, 5 on two local worker
processes, and again on a real ``distributed.LocalCluster`` (two worker processes, TCP on
loopback): everything but the wall times must be identical.
"""

from __future__ import annotations

import json
import math
import random
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tmpc
import tmpc_studies.cli
from tmpc_studies import campaign as C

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
        setups=("paper", "hexagon"), horizons=(1,), starts=2, workers=2, progress=False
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
    assert len(C.SETUPS["hexagon"].vertices) == 6  # a hexagon (not tmpc.setup("pentagon"))
    assert len(tmpc.setup("pentagon")["vertices"]) == 5
    w = np.array(C.SETUPS["wide"].vertices)
    assert np.ptp(w[:, 0]) != np.ptp(w[:, 1])  # non-square rectangle
    assert C.SETUPS["wide"].dt != C.SETUPS["paper"].dt
    for s in C.SETUPS.values():
        ws = s.workspace()
        np.testing.assert_allclose(ws.vertices, np.array(s.vertices), atol=1e-15)
        if s.name != "paper":  # targets near the boundary
            d = -np.max(ws.normals @ np.array(s.target[:2]) - ws.offsets)
            assert 0.0 < d <= 0.2


def test_hexagon_keeps_the_starts_it_had_as_pentagon() -> None:
    """Renamed for what it is; seeded by its old name, so the recorded runs still apply."""
    hexagon = C.SETUPS["hexagon"]
    old = replace(hexagon, name="pentagon", seed_key=None)
    np.testing.assert_array_equal(C.sample_starts(hexagon, 50), C.sample_starts(old, 50))
    renamed = replace(hexagon, seed_key=None)  # without the key the starts would change
    assert not np.array_equal(C.sample_starts(renamed, 50), C.sample_starts(old, 50))


# --- one closed loop ------------------------------------------------------------------------


def test_closed_loop_reproduces_simulate() -> None:
    s = C.SETUPS["hexagon"]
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
    s = C.SETUPS["hexagon"]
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
    text = capsys.readouterr().out
    # the full table goes to the file, the terminal gets a summary that fits 100 columns
    assert "| paper | 1 | 2 | 100.0% |" in (out / "campaign.md").read_text()
    assert "| paper |" not in text
    assert max(len(line) for line in text.splitlines()) <= C.SUMMARY_WIDTH == 100
    assert re.search(r"^paper\s+1\s+2\s+100\.0%", text, re.M), text
    assert f"full tables: {out / 'campaign.md'}" in text
    assert tmpc_studies.cli.main(["campaign", "--out", str(out), "--setups", "nope"]) == 2
    assert C.main(["--out", str(out), "--starts", "0"]) == 2
    assert C.main([]) == 2  # --out is required


def test_summary_fits_a_terminal(
    local_report: dict[str, Any], fault_report: dict[str, Any]
) -> None:
    text = C.format_summary(local_report, fault_report, {"markdown": "DIR/campaign.md"})
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= C.SUMMARY_WIDTH
    # one line per (setup, N) and per fault case, the numbers of the report
    for r in local_report["results"]:
        pat = rf"^{r['setup']}\s+{r['horizon']}\s+{r['runs']}\s+{100 * r['converged_fraction']:.1f}%"
        assert sum(bool(re.match(pat, line)) for line in lines) == 1, pat
    cases = {r["case"] for r in fault_report["results"]}
    assert sum(line.split(" ")[0] in cases for line in lines) == len(cases)
    # the markdown table is wider: that is why it goes to the file
    md = C.format_markdown(local_report, fault_report)
    assert max(len(line) for line in md.splitlines()) > C.SUMMARY_WIDTH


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
    for setup in ("paper", "hexagon"):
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
def test_nominal_loop_from_hexagon_start_756_stays_in_x() -> None:
    s = C.SETUPS["hexagon"]
    x0 = C.sample_starts(s, 757, seed=0)[756]
    rec = C.closed_loop(s.controller(5), s, x0, 80, index=756)
    assert rec["errors"] == [], rec["errors"]
    assert rec["violating_steps"] == 0 and rec["converged"]


# --- edges study (issue 10) -----------------------------------------------------------------
#
# Targets ON an edge or AT a vertex of C, starts on the boundary, measured states disturbed
# around each tolerance, beta below and above q/r. The tests on `edges_report` and the issue's
# reproducers are regression tests of issue 10: they fail on a core that rejects (or produces)
# states a few 1e-9 m outside C.

EDGE_TINY: dict[str, Any] = {
    "horizons": (1, 3),
    "starts": 1,
    "seed": 0,
    "steps": 80,
    "polygons": 1,
    "progress": False,
}


@pytest.fixture(scope="module")
def edges_report() -> dict[str, Any]:
    # the issue's edge target (0.5, 2, 1) and corner target (2, 2, pi/4), a target at a vertex
    # and one on an edge of a random triangle; 1 start each, N = 1 and 3, every case (beta 10,
    # beta 1.01 q/r, 6 disturbance levels): 4 x 2 x 8 = 64 closed loops
    return C.run_edges(targets=C.QUICK_EDGE_TARGETS, workers=2, **EDGE_TINY)


def _failures(rep: dict[str, Any]) -> str:
    s = rep["summary"]
    lines = [f"{n} x {m}" for m, n in s["messages"][:5]]
    lines += [
        f"{f['target']} N={f['horizon']} {f['case']} start {f['index']}: {f['what']}"
        for f in s["failing"][:10]
    ]
    return "\n".join(lines)


def test_edge_targets_cover_edges_corners_and_polygon_vertices() -> None:
    ts = C.edge_targets(seed=0, polygons=6)
    by = {f: [t for t in ts if t.family == f] for f in C.EDGE_FAMILIES}
    assert len(by["box_edge"]) == 20 and len(by["box_corner"]) == 24
    assert len(by["polygon_vertex"]) == len(by["polygon_edge"]) == 12
    assert len({t.name for t in ts}) == len(ts)
    # the issue's targets
    names = {t.name: t for t in ts}
    assert names["box_edge:top:oblique"].setup.target == (0.5, 2.0, 1.0)
    assert names["box_corner:ne:diagonal_out"].setup.target == (2.0, 2.0, math.pi / 4)
    # all four edges and corners of the box, headings into the wall and along it
    edges = {
        (t.setup.target[0] in (-2.0, 2.0), t.setup.target[:2]) for t in by["box_edge"]
    }
    assert len(edges) == 4
    corners = {t.setup.target[:2] for t in by["box_corner"]}
    assert corners == {(2.0, 2.0), (-2.0, 2.0), (-2.0, -2.0), (2.0, -2.0)}
    into = names["box_edge:right:into"].setup.target
    assert (
        into[2] == 0.0
        and abs(names["box_edge:right:along+"].setup.target[2]) == math.pi / 2
    )
    for t in ts:
        ws = t.setup.workspace()
        p = np.array(t.setup.target[:2])
        c = float(np.max(ws.normals @ p - ws.offsets))
        if t.on_boundary:
            assert abs(c) <= 1e-15, (
                t.name,
                c,
            )  # exactly on the boundary (up to rounding)
        else:
            assert -1e-5 - 1e-15 <= c < 0.0, (t.name, c)
    # random polygons: 3-8 vertices, convex; targets exactly at a vertex / on an edge
    counts = {len(t.setup.vertices) for t in by["polygon_vertex"]}
    assert counts == {3, 4, 5, 6, 7, 8}
    for t in by["polygon_vertex"]:
        assert t.setup.target[:2] in t.setup.vertices
    for t in by["polygon_edge"]:
        v = np.array(t.setup.vertices)
        p = np.array(t.setup.target[:2])
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * (p - v)[:, 1] - e[:, 1] * (p - v)[:, 0]
        i = int(np.argmin(np.abs(cross)))
        lam = float(np.dot(p - v[i], e[i]) / np.dot(e[i], e[i]))
        assert abs(cross[i]) <= 1e-14 and 0.1 <= lam <= 0.9
        assert t.setup.target[:2] not in t.setup.vertices
    assert C.edge_targets(seed=0, polygons=6) == ts  # deterministic
    assert C.random_polygon(1, 0) != C.random_polygon(0, 0)
    with pytest.raises(ValueError, match="unknown edge family"):
        C.edge_targets(families=["nope"])


def test_edge_starts_on_edges_at_vertices_and_inside() -> None:
    t = {x.name: x for x in C.edge_targets(polygons=2)}["polygon_vertex:p1:t0"]
    ws = t.setup.workspace()
    starts = [C.edge_start(t, i, seed=0) for i in range(12)]
    assert starts == [C.edge_start(t, i, seed=0) for i in range(12)]
    assert starts != [C.edge_start(t, i, seed=1) for i in range(12)]
    kinds = [k for _, k in starts]
    assert {kinds.count(k) for k in C.START_KINDS} == {4}
    verts = {tuple(v) for v in t.setup.vertices}
    for x0, kind in starts:
        c = float(np.max(ws.normals @ np.array(x0[:2]) - ws.offsets))
        if kind == "interior":
            assert c < 0.0
        else:
            assert abs(c) <= 1e-15
        assert (x0[:2] in verts) == (kind == "vertex")
        assert abs(x0[2] - t.setup.target[2]) <= math.pi


def test_disturbances_have_their_size_and_push_outward() -> None:
    t = {x.name: x for x in C.edge_targets(polygons=0)}["box_edge:top:oblique"]
    geom = C._Geometry(t.setup)
    x = np.array(t.setup.target)
    rng = np.random.default_rng(0)
    for s in C.EDGE_LEVELS:
        d = C.disturbance(geom, x, s, "outward", rng)
        assert np.linalg.norm(d) == pytest.approx(s, rel=1e-12)
        assert float(geom.outside((x + d)[:2])) == pytest.approx(s, rel=1e-6)
        r = C.disturbance(geom, x, s, "random", rng)
        assert np.linalg.norm(r) == pytest.approx(s, rel=1e-12) and r[2] != 0.0
    assert not C.disturbance(geom, x, 0.0, "none", rng).any()
    # both modes at every level over two starts, and never for undisturbed cases
    for k, case in enumerate(c for c in C.EDGE_CASES if c.level):
        assert {C.edge_mode(case, i) for i in (0, 1)} == {"outward", "random"}
        assert C.edge_mode(case, k) == "outward"
    assert C.edge_mode(C.EDGE_CASES[0], 0) == "none"
    assert [c.level for c in C.EDGE_CASES if c.level] == list(C.EDGE_LEVELS)
    assert [c.theorem_beta for c in C.EDGE_CASES if not c.level] == [False, True]


def test_edges_study_never_raises(edges_report: dict[str, Any]) -> None:
    t = edges_report["summary"]["totals"]
    assert t["runs"] == 64 and t["boundary_runs"] == 64
    # the only exceptions allowed: measurements outside C by the state tolerance itself (to
    # 1e-12, where rounding decides), which the loop then projects
    assert t["stuck_runs"] == 0, _failures(edges_report)
    assert t["exceptions"] == t["borderline_exceptions"], _failures(edges_report)
    assert t["incomplete_runs"] == 0


def test_edges_study_stays_in_c(edges_report: dict[str, Any]) -> None:
    t = edges_report["summary"]["totals"]
    assert t["outside_runs"] == 0, _failures(edges_report)  # the path the robot drives
    assert t["plan_outside_runs"] == 0, _failures(
        edges_report
    )  # the controller's own arc
    assert t["inadmissible_runs"] == 0, _failures(edges_report)  # inputs in U∩D


def test_edges_study_decrease_with_theorem_beta(edges_report: dict[str, Any]) -> None:
    d = edges_report["summary"]["totals"]["decrease"]
    assert d["beta_at_or_above"]["runs"] == 8 and d["beta_below"]["runs"] == 8
    assert d["beta_at_or_above"]["failure_runs"] == 0, _failures(edges_report)


def test_edges_report_structure(edges_report: dict[str, Any], tmp_path: Path) -> None:
    rep = edges_report
    assert {"config", "engine", "targets", "summary", "runs", "step_time_us"} <= set(
        rep
    )
    assert len(rep["runs"]) == 64 and len(rep["targets"]) == 4
    for t in rep["targets"]:
        assert t["beta"] == 10.0 < t["beta_min"]  # the paper's beta is below q/r
    runs = rep["runs"]
    assert {r["case"] for r in runs} == {c.name for c in C.EDGE_CASES}
    for r in runs:
        assert r["beta_ok"] == (r["case"] == "nominal_theorem_beta")
        assert (r["decrease_failures"] is None) == (r["level"] > 0)
        assert (r["mode"] == "none") == (r["level"] == 0)
        assert r["clipped_steps"] == 0 or r["level"] >= C.STATE_TOLERANCE
        assert r["raw_outside_max"] <= C.STATE_TOLERANCE + C.RAW_MARGIN
    s = rep["summary"]
    assert (
        sum(r["runs"] for r in s["by_case"])
        == 64
        == sum(r["runs"] for r in s["by_level"])
    )
    assert sum(r["runs"] for r in s["by_horizon"]) == 64
    shuffled = runs[:]
    random.Random(2).shuffle(shuffled)
    assert C.summarize_edges(shuffled) == s  # order-independent
    paths = C.write_edges_report(rep, tmp_path / "edges")
    assert json.loads(paths["json"].read_text())["summary"]["totals"] == s["totals"]
    md = paths["markdown"].read_text()
    assert "## Summary" in md and "## By disturbance level" in md and "verdict" in md
    assert md.count("\n| box_corner |") == 1 + 8 + 2  # by family, by case, by horizon


def test_edge_items_do_not_depend_on_threads() -> None:
    from concurrent.futures import ThreadPoolExecutor

    tl = C.edge_targets(polygons=0, names=["box_corner:ne:diagonal_out"])
    items = C.edge_items(tl, [1], 2, 0, 20, C.EDGE_CASES[:3], chunk=1)
    seq = [C.run_edge_item(it) for it in items]
    with ThreadPoolExecutor(max_workers=2) as pool:
        par = list(pool.map(C.run_edge_item, items))
    assert C.deterministic(par) == C.deterministic(seq)
    assert sum(len(r) for r in seq) == sum(it.runs for it in items) == 6


@pytest.mark.parametrize(
    ("target", "horizon", "x0", "theorem_beta"),
    [
        ((0.5, 2.0, 1.0), 3, (0.0, 0.0, 0.0), False),
        ((0.5, 2.0, 1.0), 3, (0.0, 0.0, 0.0), True),
        ((2.0, 2.0, math.pi / 4), 3, (-1.5, 1.5, math.pi / 2), False),
        ((2.0, 2.0, math.pi / 4), 3, (-1.5, -1.5, math.pi), False),
        ((2.0, 2.0, math.pi / 4), 3, (1.5, -1.5, 0.0), False),
    ],
)
def test_issue_10_reproducers(
    target: tuple[float, float, float],
    horizon: int,
    x0: tuple[float, float, float],
    theorem_beta: bool,
) -> None:
    # the issue's commands: tmpc.simulate(ctrl, x0, steps=80) raised "x_k is outside the
    # workspace C" a few 1e-9 m outside
    s = replace(C.SETUPS["paper"], name="issue10", target=target)
    if theorem_beta:
        s = replace(s, beta=1.01 * C._beta_min(s))
    ctrl = s.controller(horizon)
    try:
        cl = tmpc.simulate(ctrl, x0, steps=80)
    except (tmpc.TmpcError, tmpc.SolverError) as exc:
        step = getattr(exc, "step", None)
        pytest.fail(f"simulate raised (step {step}): {exc}")
    assert cl.max_violation <= C.VIOLATION_TOL
    geom = C._Geometry(s)
    arcs = geom.arcs(cl.x[:-1], cl.u)
    assert (
        float(geom.outside(arcs[..., :2]).max()) <= C.VIOLATION_TOL
    )  # independent check
    assert float(geom.error(cl.x[-1])) <= C.CONVERGENCE_TOL
    if theorem_beta:
        assert np.all(cl.decrease_margin >= -1e-9 * np.maximum(1.0, cl.value[:-1]))


@pytest.mark.parametrize("name", ["box_edge:top:oblique", "box_corner:ne:diagonal_out"])
def test_measurements_pushed_outward_at_the_target_are_accepted(name: str) -> None:
    # the robot parked at a boundary target, every measurement pushed through the wall by
    # 1e-10 .. 1e-6 (at most the state tolerance: given to the controller as it is)
    t = {x.name: x for x in C.edge_targets(polygons=0)}[name]
    ctrl = C._edge_controller(t.setup, 1, False)
    bad = []
    for k, s in enumerate(C.EDGE_LEVELS):
        if s > C.STATE_TOLERANCE:
            continue
        case = C.EdgeCase(f"disturbed_{s:g}", level=s)
        assert C.edge_mode(case, k) == "outward"
        rec = C.edge_loop(ctrl, t, t.setup.target, 10, case, None, k)
        if rec["stuck"] or rec["outside_steps"] or rec["plan_outside_steps"]:
            bad.append(f"{s:g}: {rec['exceptions']} exceptions {rec['errors'][:1]}, "
                       f"outside excess {rec['outside_excess']}")  # fmt: skip
        assert 0.0 < rec["raw_outside_max"] <= C.STATE_TOLERANCE + C.RAW_MARGIN
    assert not bad, "\n".join(bad)


def test_edges_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "edges"
    argv = [
        "--out",
        str(out),
        "--edges",
        "--quick",
        "--horizons",
        "1",
        "--workers",
        "1",
    ]
    assert C.main([*argv, "--families", "box_corner", "--steps", "20", "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {"edges.json", "edges.md"}
    text = capsys.readouterr().out
    assert "edges study:" in text and "- closed loops: 8 (8 with" in text
    # a summary that fits 100 columns (the file names aside); the tables are in edges.md
    assert max(len(ln) for ln in text.splitlines() if not ln.startswith(("wrote ", "full tables"))) <= 100
    assert f"full tables: {out / 'edges.md'}" in text and "| family |" in (out / "edges.md").read_text()
    assert json.loads((out / "edges.json").read_text())["config"]["targets"] == 1
    assert C.main([*argv, "--faults"]) == 2
    assert C.main([*argv, "--families", "nope"]) == 2
    assert C.main([*argv, "--polygons", "-1"]) == 2


def _replay_edge_loop(name: str, horizon: int, case_name: str, index: int) -> dict:
    """One loop of the edges study, exactly as the study runs it (same seed, start, steps)."""
    t = C.edge_targets(names=[name])[0]
    case = {k.name: k for k in C.EDGE_CASES}[case_name]
    item = next(x for x in C.edge_items([t], [horizon], 5, 0, 80) if index in x.indices)
    j = list(item.indices).index(index)
    ctrl = C._edge_controller(t.setup, horizon, case.theorem_beta)
    seq = np.random.SeedSequence(
        [item.seed, C._stable_id(t.name), horizon, C._stable_id(case.name), index]
    )
    return C.edge_loop(
        ctrl, t, item.starts[j], item.steps, case, np.random.default_rng(seq), index,
        item.start_kinds[j],
    )  # fmt: skip


@pytest.mark.parametrize(
    ("name", "horizon", "index"),
    [
        ("polygon_vertex:p6:t1", 5, 2),
        ("polygon_vertex:p0:t1", 3, 0),
        ("polygon_vertex:p0:t1", 3, 2),
    ],
)
def test_vertex_targets_under_offsets_of_the_acceptance_tolerance_arrive(
    name: str, horizon: int, index: int
) -> None:
    # edges-study loops (random offsets of 1e-7 = accept_tolerance) whose largest error over
    # the last 20 steps was 0.65 / 0.94 / 1.89 on the build before the truncated terminal
    # correction and the turn on the spot: the robot reached the vertex and turned away on
    # shifts that missed x* in heading (the second one still reaches 0.84 without the
    # truncated correction)
    rec = _replay_edge_loop(name, horizon, "disturbed_1e-07", index)
    assert rec["completed"] and not rec["stuck"], rec["errors"]
    assert rec["neighbourhood"] <= 1e-2, rec["neighbourhood"]


def test_a_robot_on_a_wall_under_offsets_of_1e_5_drives_off() -> None:
    # the edges-study loop that stood on a wall of polygon p3 for 79 of its 80 steps (largest
    # error over the last 20 steps 1.82): every warm SQP crawled to its cap on the blockwise
    # PSD projection of an indefinite Hessian and the candidate, a guess (24), waits; with the
    # inertia correction after INERTIA_CORRECTION_AFTER augmentation failures it arrives
    rec = _replay_edge_loop("polygon_vertex:p3:t1", 3, "disturbed_1e-05", 4)
    assert rec["completed"] and not rec["stuck"], rec["errors"]
    assert rec["fallbacks"] <= 5, rec["fallbacks"]
    assert rec["neighbourhood"] <= 5e-2, rec["neighbourhood"]


def test_a_robot_waiting_beside_a_corner_under_offsets_of_1e_5_drives_on() -> None:
    # the edges-study loop that stood still inside C for 29 steps (43 ... 71) and ended 2.42
    # from x*: a warm SQP stopped at its cap 2e-6 short of converging (its iterate missed the
    # terminal equality), the candidate was a guess (24), which waits, and every later SQP
    # started again from the guess's shift (KKT 0.23 at the cap each time); where the robot
    # waits, the SQP now goes on from the iterate it stopped at: 5 fallbacks, 1.1e-3 (the
    # terminal repair of a capped iterate alone: 11 fallbacks, 1.0e-2)
    rec = _replay_edge_loop("box_corner:ne:along_wall_b", 1, "disturbed_1e-05", 0)
    assert rec["completed"] and not rec["stuck"], rec["errors"]
    assert rec["fallbacks"] <= 8, rec["fallbacks"]
    assert rec["neighbourhood"] <= 5e-3, rec["neighbourhood"]
