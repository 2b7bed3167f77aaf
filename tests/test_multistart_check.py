"""Quick run of the issue 3 acceptance check ``python -m tmpc_studies bench multistart``.

Needs tmpc's Rust extension and casadi (the bench extra; a missing install must fail, not
skip). The full check (200 states per configuration) is run by hand; see
``tmpc/multistart_check.py``.
"""

from __future__ import annotations

import json
import math

import casadi  # noqa: F401  (the bench extra)
import numpy as np
from tmpc_studies import cli, multistart_check, peers

SUMMARY_KEYS = {
    "cases",
    "scored",
    "successes",
    "success_fraction",
    "meets_99pct",
    "worst_gap",
    "failures",
    "median_tmpc_ms",
    "median_ipopt_s",
    "tmpc_max_violation",
}
CASE_KEYS = {
    "case",
    "x0",
    "tmpc",
    "best",
    "gap",
    "success",
    "tmpc_ms",
    "ipopt_s",
    "ipopt_starts",
    "ipopt_structured_starts",
    "ipopt_accepted",
    "objective_check_rel",
}


def test_quick_run_via_cli(tmp_path):
    out = tmp_path / "ms"
    rc = cli.main(
        ["bench", "multistart", "--out", str(out), "--quick", "--workers", "1"]
    )
    assert rc == 0
    assert (out / "multistart.md").read_text().startswith("# tmpc cold multistart")
    res = json.loads((out / "multistart.json").read_text())
    cfg = res["config"]
    assert (
        cfg["states"] == 4 and cfg["random_starts"] == 4 and cfg["setups"] == ["paper"]
    )
    assert list(res["groups"]) == ["paper-N1"]
    g = res["groups"]["paper-N1"]
    assert g["horizon"] == 1 and g["problem_identity"]["ok"] is True
    s = g["summary"]
    assert SUMMARY_KEYS <= set(s)
    assert s["cases"] == s["scored"] == 4
    assert len(g["cases"]) == 4
    states = peers.random_starts(peers.paper_setup(), 4, seed=1)
    for rec, x0 in zip(g["cases"], states):
        assert CASE_KEYS <= set(rec)
        np.testing.assert_allclose(rec["x0"], x0, rtol=0, atol=0)
        # structured starts plus the 4 random ones, all of which count here
        assert rec["ipopt_starts"] == rec["ipopt_structured_starts"] + 4
        assert rec["ipopt_accepted"] >= 1
        assert rec["objective_check_rel"] <= 1e-12
        assert math.isfinite(rec["tmpc"]) and math.isfinite(rec["best"])
        assert rec["success"] is True, rec
        assert rec["tmpc"] <= rec["best"] * (1 + multistart_check.REL_TOL)
    assert s["successes"] == 4 and s["success_fraction"] == 1.0 and s["failures"] == []
    assert s["meets_99pct"] is True and res["meets_99pct_everywhere"] is True


def test_same_problem_second_setup():
    setup = peers.second_setup()
    ctrl = peers.tmpc_controller(setup, peers.SECOND_HORIZON)
    pi = multistart_check.problem_identity(setup, peers.SECOND_HORIZON, ctrl)
    assert pi["ok"], pi
    # a mismatch is detected
    other = peers.tmpc_controller(peers.paper_setup(), peers.SECOND_HORIZON)
    assert not multistart_check.problem_identity(setup, peers.SECOND_HORIZON, other)[
        "ok"
    ]


def test_random_guesses_shapes_and_bounds():
    setup = peers.paper_setup()
    N = 2
    x0 = np.array([-1.0, 0.5, 2.0])
    rng = np.random.default_rng(0)
    gs = multistart_check.random_guesses(setup, N, x0, 6, rng)
    assert [lab.split("[")[0] for lab, _, _ in gs] == ["uniform", "perturbed"] * 3
    rob = setup.robot
    for lab, u, x in gs:
        assert u.shape == (N + 4, 2) and x.shape == (N + 5, 3)
        np.testing.assert_allclose(x, peers.simulate(setup, x0, u))
        assert np.all(np.abs(u[:, 1]) <= setup.u2_max + 1e-12)
        if lab.startswith("uniform"):
            assert np.all(
                2 * np.abs(u[:N, 0]) + rob.track_width * np.abs(u[:N, 1])
                <= rob.speed_bound + 1e-12
            )
