"""tmpc against the independent CasADi formulation of OCP (18) (``tmpc_studies.peers``).

Needs tmpc's Rust extension (``tmpc._core``) and casadi. The CasADi reference value of each
cold problem is the best of a multistart (structured Lemma 2 guesses plus random
perturbations) with IPOPT at tol 1e-10; tmpc's cold multistart ``Controller.solve`` must
agree with it to 1e-8 relative (the accuracy issue 3 asks of the default tolerances) and must not
be worse.
"""

from __future__ import annotations

import math

import casadi  # noqa: F401  (the bench extra; a missing install must fail, not skip)
import numpy as np
import pytest
import tmpc
from tmpc_studies import peers

PAPER = peers.paper_setup()
SECOND = peers.second_setup()
CASES = [(N, i) for N in (1, 5) for i in range(3)]


@pytest.fixture(scope="module")
def casadi_best():
    """Best CasADi value of each of the six paper cold problems."""
    out = {}
    for N in (1, 5):
        ocp = peers.CasadiOCP(PAPER, N, "ipopt")
        for i, x0 in enumerate(peers.paper_starts()):
            ms = peers.best_cold(PAPER, N, x0, n_random=12, seed=7, ocp=ocp)
            assert ms.best is not None, f"CasADi failed on N={N} start {i}"
            out[(N, i)] = ms.best
    return out


@pytest.fixture(scope="module")
def tmpc_controllers():
    return {N: peers.tmpc_controller(PAPER, N) for N in (1, 5)}


@pytest.mark.parametrize("N,i", CASES, ids=[f"N{N}-x0{i}" for N, i in CASES])
def test_paper_cold_values_agree(casadi_best, tmpc_controllers, N, i):
    x0 = peers.paper_starts()[i]
    ctrl = tmpc_controllers[N]
    ctrl.reset()
    sol = ctrl.solve(x0)
    ref = casadi_best[(N, i)].cost
    assert math.isfinite(sol.cost)
    rel = abs(sol.cost - ref) / abs(ref)
    assert rel <= 1e-8, f"tmpc {sol.cost!r} vs CasADi {ref!r} (rel {rel:.2e})"
    assert sol.cost <= ref * (1 + 1e-9), f"tmpc {sol.cost!r} worse than CasADi {ref!r}"


@pytest.mark.parametrize("N,i", CASES, ids=[f"N{N}-x0{i}" for N, i in CASES])
def test_paper_tmpc_solution_is_feasible_and_consistent(tmpc_controllers, N, i):
    x0 = peers.paper_starts()[i]
    ctrl = tmpc_controllers[N]
    ctrl.reset()
    sol = ctrl.solve(x0)
    u = np.asarray(sol.u, dtype=float)
    x = np.asarray(sol.x, dtype=float)
    assert u.shape == (N + 4, 2) and x.shape == (N + 5, 3)
    viol = peers.constraint_violation(PAPER, N, x0, u, x)
    assert viol["max"] <= 1e-7, viol
    # the reported cost is the objective of (18) at the reported trajectory
    assert abs(peers.total_cost(PAPER, N, x, u) - sol.cost) <= 1e-8 * abs(sol.cost)


def test_second_setup_cold_values_agree():
    N = peers.SECOND_HORIZON
    ctrl = peers.tmpc_controller(SECOND, N)
    ocp = peers.CasadiOCP(SECOND, N, "ipopt")
    for x0 in peers.random_starts(SECOND, 6, seed=3):
        ms = peers.best_cold(SECOND, N, x0, n_random=8, seed=1, ocp=ocp)
        assert ms.best is not None
        ctrl.reset()
        sol = ctrl.solve(x0)
        ref = ms.best.cost
        assert abs(sol.cost - ref) <= 1e-8 * abs(ref), (x0, sol.cost, ref)
        assert sol.cost <= ref * (1 + 1e-9), (x0, sol.cost, ref)


def test_closed_loop_first_inputs_agree():
    """tmpc's feedback mu(x0) equals the first input of the CasADi optimum (unique minimiser)."""
    N = 1
    x0 = peers.paper_starts()[0]
    ctrl = peers.tmpc_controller(PAPER, N)
    ctrl.reset()
    u0 = np.asarray(ctrl.step(x0), dtype=float)
    ref = peers.best_cold(PAPER, N, x0, n_random=8, seed=2).best
    assert np.max(np.abs(u0 - ref.u[0])) <= 1e-3, (u0, ref.u[0])
    assert isinstance(tmpc.Controller, type)
