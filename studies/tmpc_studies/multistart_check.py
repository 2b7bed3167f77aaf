"""``python -m tmpc_studies bench multistart``: is tmpc's cold multistart globally best?

The acceptance check of the cold solve: *a cold solve must start from every Lemma 2 variant of guess (24)
and from further structured or perturbed guesses, and return the best converged solution. On
random states, compare with an independent NLP solver run from many random starts; the cold
solve must find the best value found by that solver (to 1e-7 relative) in at least 99 % of
cases.*

For every configuration (setup, horizon N) and every start state ``x0`` (seeded, uniform in
``X ∩ E`` by :func:`tmpc_studies.peers.random_starts`; the same states for every horizon of a setup):

* **tmpc**: ``ctrl.solve(x0).cost`` of a fresh ``tmpc.Controller`` (``reset()`` before every
  solve) built by :func:`tmpc_studies.peers.tmpc_controller` from the same :class:`tmpc_studies.peers.Setup`
  as the CasADi problem. Before any case runs, the two formulations are checked to be the same
  problem (:func:`problem_identity`): robot, workspace, target, ``dt``, ``eta``, ``Q``, ``R``,
  ``beta`` and horizon read back from the controller, and the model ``f``, the auxiliary point
  ``g``, ``l`` and ``l_phi`` of both evaluated at random points. On every case the objective of
  both formulations is also compared on IPOPT's best sequence (``Controller.evaluate``), and
  tmpc's own solution is re-checked with the independent :func:`tmpc_studies.peers.constraint_violation`
  and :func:`tmpc_studies.peers.total_cost`.
* **IPOPT** (:class:`tmpc_studies.peers.CasadiOCP` ``"ipopt"``: exact Hessian, tol 1e-10,
  ``bound_relax_factor = 0``) from

  (a) every structured guess of :func:`tmpc_studies.peers.initial_guesses` (``N`` zeros + each Lemma 2
      maneuver, and each maneuver's path spread over all ``N + 4`` steps);
  (b) ``--random-starts`` random guesses, two kinds alternating (``uniform`` first):

      * ``uniform[i]``: inputs drawn uniformly, independently per step, from ``U ∩ D`` for
        ``k < N`` (rejection sampling) and, for the terminal steps ``k >= N``, ``u2`` uniform
        in ``D`` and ``u1`` uniform in ``[-L/dt, L/dt]`` with ``L`` the diameter of ``C``
        (one step can cross the workspace); states by rollout of the exact model from
        ``x0``. These guesses ignore every structure of the problem (they are generally
        infeasible: outside ``C``, terminal equality violated);
      * ``perturbed[i]``: a structured guess (cycled) with Gaussian noise on the inputs
        (``sigma = (0.5 d omega_max, 0.3 eta pi/dt)``, ``u2`` clipped to 0.95 of ``D``),
        states by rollout; the random part of :func:`tmpc_studies.peers.initial_guesses`.

  seeded by ``(--seed, setup, N, case)``. An IPOPT result counts only if IPOPT reports
  success **and** its largest violation of (18) (:func:`tmpc_studies.peers.constraint_violation`,
  evaluated independently in numpy) is ``<= 1e-8``. ``best`` is the lowest such value.

A case is a **success** if ``tmpc <= best * (1 + 1e-7)``; the gap is ``(tmpc - best) / best``
(negative when tmpc is lower). For every failure IPOPT is also run from tmpc's own solution
(``ipopt_from_tmpc``): if that reproduces tmpc's value, tmpc sits at a different local
minimum (a search failure); if it drops to ``best``, tmpc stopped short of convergence.

Writes ``DIR/multistart.json`` (config, problem checks, per-configuration summary, every case)
and ``DIR/multistart.md`` (tables). Progress on stderr. Cases run in a process pool
(``--workers``, default 2, ``spawn``); with ``--workers 1`` everything runs in-process. Times:
``tmpc_ms`` is ``ctrl.solve`` wall time, ``ipopt_s`` the summed wall time of the IPOPT calls
of the case (both measured inside the workers, which run side by side on separate cores).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

# One thread per worker process (the pool already uses the cores); set before numpy/casadi.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from tmpc_studies import peers

__all__ = [
    "ACCEPT_VIOLATION",
    "REL_TOL",
    "SETUPS",
    "main",
    "problem_identity",
    "random_guesses",
    "run_case",
]

#: Relative tolerance of the success test ``tmpc <= best * (1 + REL_TOL)``.
REL_TOL = 1e-7
#: Largest violation of (18) of an IPOPT solution that is kept.
ACCEPT_VIOLATION = 1e-8
#: tmpc's own acceptance tolerance (``ControllerSettings::accept_tolerance``); tmpc solutions
#: whose independently evaluated violation exceeds it are flagged.
TMPC_VIOLATION = 1e-7
#: Required success fraction.
REQUIRED_FRACTION = 0.99

#: Setups by command-line name.
SETUPS = {"paper": peers.paper_setup, "second": peers.second_setup}


def _log(msg: str) -> None:
    print(f"[bench multistart] {msg}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------
# Same problem?
# --------------------------------------------------------------------------------------


def _same_polygon(v1: np.ndarray, v2: np.ndarray, tol: float = 1e-12) -> float:
    """Largest vertex mismatch of two CCW polygons (up to a cyclic shift); inf if sizes differ."""
    v1 = np.asarray(v1, dtype=float)
    v2 = np.asarray(v2, dtype=float)
    if v1.shape != v2.shape:
        return math.inf
    return min(
        float(np.max(np.abs(np.roll(v1, s, axis=0) - v2))) for s in range(len(v1))
    )


def problem_identity(setup: peers.Setup, horizon: int, ctrl, seed: int = 0) -> dict:
    """Check that ``ctrl`` (a ``tmpc.Controller``) and the CasADi OCP are the same problem.

    Compares the data read back from the controller with ``setup`` and evaluates the model,
    the auxiliary point and both stage costs of the two implementations at 200 random
    ``(x, u)`` (``u2`` within ``D``, ``u1`` up to twice the ``U`` bound).

    Returns:
        A dict of the largest absolute differences per item plus ``ok`` (all <= 1e-9
        relative) and ``horizon_equal``.
    """
    import tmpc

    rob = ctrl.robot
    out: dict = {
        "horizon_equal": int(ctrl.horizon) == int(horizon),
        "robot": max(
            abs(rob.wheel_diameter - setup.robot.wheel_diameter),
            abs(rob.track_width - setup.robot.track_width),
            abs(rob.omega_max - setup.robot.omega_max),
        ),
        "workspace_vertices": _same_polygon(ctrl.workspace.vertices, setup.vertices),
        "target": float(np.max(np.abs(np.asarray(ctrl.target) - setup.target))),
        "dt": abs(ctrl.dt - setup.dt),
        "eta": abs(ctrl.eta - setup.eta),
        "beta": abs(ctrl.beta - setup.beta),
        "Q": float(np.max(np.abs(np.asarray(ctrl.Q) - setup.Q))),
        "R": float(np.max(np.abs(np.asarray(ctrl.R) - setup.R))),
    }
    rng = np.random.default_rng(seed)
    lo = setup.vertices.min(axis=0)
    hi = setup.vertices.max(axis=0)
    d_f = d_g = d_l = d_lphi = 0.0
    for _ in range(200):
        x = np.array(
            [*rng.uniform(lo, hi), setup.target[2] + rng.uniform(-math.pi, math.pi)]
        )
        u = np.array(
            [
                rng.uniform(-1, 1) * setup.robot.speed_bound,
                rng.uniform(-1, 1) * setup.u2_max,
            ]
        )
        d_f = max(
            d_f,
            float(
                np.max(np.abs(tmpc.discretize(x, u, setup.dt) - peers.f(setup, x, u)))
            ),
        )
        d_g = max(
            d_g,
            float(
                np.max(
                    np.abs(tmpc.aux_point(x, u, setup.dt) - peers.g_point(setup, x, u))
                )
            ),
        )
        lp = peers.stage_cost(setup, x, u)
        lt = ctrl.stage_cost(x, u)
        d_l = max(d_l, abs(lt - lp) / max(1.0, abs(lp)))
        lp = peers.stage_cost_phi(setup, x, u)
        lt = ctrl.stage_cost(x, u, terminal=True)
        d_lphi = max(d_lphi, abs(lt - lp) / max(1.0, abs(lp)))
    out.update(
        {
            "model_f": d_f,
            "aux_point_g": d_g,
            "stage_cost_rel": d_l,
            "stage_cost_phi_rel": d_lphi,
        }
    )
    numeric = [v for k, v in out.items() if k != "horizon_equal"]
    out["ok"] = bool(out["horizon_equal"] and all(v <= 1e-9 for v in numeric))
    return out


# --------------------------------------------------------------------------------------
# Guesses
# --------------------------------------------------------------------------------------


def _uniform_inputs(
    setup: peers.Setup, horizon: int, rng: np.random.Generator
) -> np.ndarray:
    """Inputs (M, 2): uniform in ``U ∩ D`` for ``k < N``; terminal steps see module docstring."""
    rob = setup.robot
    M = horizon + 4
    sb = rob.speed_bound
    u2_box = min(sb / rob.track_width, setup.u2_max)
    v = setup.vertices
    diam = float(np.max(np.linalg.norm(v[:, None, :] - v[None, :, :], axis=2)))
    u = np.empty((M, 2))
    for k in range(M):
        if k < horizon:
            while (
                True
            ):  # rejection sampling in the box around U ∩ D (acceptance >= 1/2)
                c = np.array(
                    [rng.uniform(-sb / 2, sb / 2), rng.uniform(-u2_box, u2_box)]
                )
                if 2 * abs(c[0]) + rob.track_width * abs(c[1]) <= sb:
                    break
            u[k] = c
        else:
            u[k] = [
                rng.uniform(-diam, diam) / setup.dt,
                rng.uniform(-1, 1) * setup.u2_max,
            ]
    return u


def random_guesses(
    setup: peers.Setup,
    horizon: int,
    x0,
    n: int,
    rng: np.random.Generator,
    structured=None,
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``n`` random guesses ``(label, u, x)``: ``uniform[i]`` and ``perturbed[i]`` alternating.

    ``structured`` is the list of :func:`tmpc_studies.peers.initial_guesses` to perturb (computed if
    ``None``). States are rollouts of the exact model from ``x0``.
    """
    x0 = np.asarray(x0, dtype=float)
    if structured is None:
        structured = peers.initial_guesses(setup, horizon, x0)
    scale = np.array([0.5 * setup.robot.speed_bound, 0.3 * setup.u2_max])
    out = []
    n_unif = n_pert = 0
    for i in range(n):
        if i % 2 == 0 or not structured:
            u = _uniform_inputs(setup, horizon, rng)
            lab = f"uniform[{n_unif}]"
            n_unif += 1
        else:
            _, ub, _ = structured[n_pert % len(structured)]
            u = ub + rng.normal(size=ub.shape) * scale
            u[:, 1] = np.clip(u[:, 1], -0.95 * setup.u2_max, 0.95 * setup.u2_max)
            lab = f"perturbed[{n_pert}]"
            n_pert += 1
        out.append((lab, u, peers.simulate(setup, x0, u)))
    return out


# --------------------------------------------------------------------------------------
# One case (runs in a worker)
# --------------------------------------------------------------------------------------

_CACHE: dict = {}


def _problem(setup_key: str, horizon: int):
    """``(setup, CasadiOCP, tmpc.Controller)``, built once per worker process."""
    key = (setup_key, horizon)
    if key not in _CACHE:
        setup = SETUPS[setup_key]()
        ocp = peers.CasadiOCP(setup, horizon, "ipopt")
        ctrl = peers.tmpc_controller(setup, horizon)
        _CACHE[key] = (setup, ocp, ctrl)
    return _CACHE[key]


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def run_case(
    setup_key: str,
    setup_index: int,
    horizon: int,
    case: int,
    x0,
    n_random: int,
    seed: int,
) -> dict:
    """Run one case: tmpc's cold solve and the IPOPT multistart from ``x0``; return a record."""
    setup, ocp, ctrl = _problem(setup_key, horizon)
    x0 = np.asarray(x0, dtype=float)
    rec: dict = {
        "setup": setup_key,
        "horizon": horizon,
        "case": case,
        "x0": x0.tolist(),
    }

    # --- tmpc cold solve
    ctrl.reset()
    t0 = time.perf_counter()
    try:
        sol = ctrl.solve(x0)
        err = None
    except Exception as e:  # noqa: BLE001 - recorded as a failed case
        sol, err = None, f"{type(e).__name__}: {e}"
    rec["tmpc_ms"] = 1e3 * (time.perf_counter() - t0)
    ctrl.reset()
    if sol is None:
        rec.update(tmpc=math.inf, tmpc_error=err)
        tu = None
    else:
        tu = np.asarray(sol.u, dtype=float)
        tx = np.asarray(sol.x, dtype=float)
        rec.update(
            tmpc=float(sol.cost),
            tmpc_status=str(sol.status),
            tmpc_starts=int(sol.starts),
            tmpc_converged_starts=int(sol.converged_starts),
            tmpc_violation=float(
                peers.constraint_violation(setup, horizon, x0, tu, tx)["max"]
            ),
            tmpc_cost_check_rel=abs(peers.total_cost(setup, horizon, tx, tu) - sol.cost)
            / max(1.0, abs(sol.cost)),
        )

    # --- IPOPT multistart
    structured = peers.initial_guesses(setup, horizon, x0)
    rng = np.random.default_rng([seed, setup_index, horizon, case])
    guesses = [("s:" + lab, u, x) for lab, u, x in structured] + random_guesses(
        setup, horizon, x0, n_random, rng, structured
    )
    ipopt_s = 0.0
    best = None
    best_label = ""
    best_struct = math.inf
    best_rand = math.inf
    accepted = 0
    starts = []
    for lab, u, x in guesses:
        r = ocp.solve(x0, (u, x))
        ipopt_s += r.solve_time
        ok = bool(r.success and r.violation <= ACCEPT_VIOLATION)
        starts.append((lab, _finite(r.cost), ok, r.status))
        if not ok:
            continue
        accepted += 1
        if lab.startswith("s:"):
            best_struct = min(best_struct, r.cost)
        else:
            best_rand = min(best_rand, r.cost)
        if best is None or r.cost < best.cost:
            best, best_label = r, lab
    rec.update(
        ipopt_s=ipopt_s,
        ipopt_starts=len(guesses),
        ipopt_structured_starts=len(structured),
        ipopt_accepted=accepted,
        best_structured=_finite(best_struct),
        best_random=_finite(best_rand),
    )
    if best is None:
        rec.update(best=None, gap=None, success=None, starts=starts)
        return rec
    rec.update(
        best=float(best.cost), best_label=best_label, best_violation=best.violation
    )
    # the objective of tmpc's formulation on IPOPT's best sequence
    c_t, v_t = ctrl.evaluate(x0, best.u)
    rec["objective_check_rel"] = abs(c_t - best.cost) / max(1.0, abs(best.cost))
    rec["tmpc_violation_of_best"] = float(v_t)
    gap = (rec["tmpc"] - best.cost) / abs(best.cost)
    rec["gap"] = gap if math.isfinite(gap) else None
    rec["success"] = bool(rec["tmpc"] <= best.cost * (1 + REL_TOL))
    if not rec["success"]:
        rec["starts"] = starts
        rec["best_u"] = best.u.tolist()
        if tu is not None:
            rec["tmpc_u"] = tu.tolist()
            r = ocp.solve(x0, (tu, tx))
            rec["ipopt_from_tmpc"] = _finite(r.cost) if r.success else None
            rec["ipopt_from_tmpc_status"] = r.status
    return rec


# --------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------


def _summary(recs: list[dict]) -> dict:
    scored = [r for r in recs if r.get("success") is not None]
    fails = [r for r in scored if not r["success"]]
    gaps = [r["gap"] for r in scored if r["gap"] is not None]
    n = len(scored)
    tm = [r["tmpc_ms"] for r in recs]
    ip = [r["ipopt_s"] for r in recs]
    rand_better = [
        r
        for r in scored
        if r["best_random"] is not None
        and (
            r["best_structured"] is None
            or r["best_random"] < r["best_structured"] * (1 - REL_TOL)
        )
    ]
    tv = [r.get("tmpc_violation", math.inf) for r in recs]
    return {
        "cases": len(recs),
        "scored": n,
        "no_ipopt_reference": len(recs) - n,
        "successes": n - len(fails),
        "success_fraction": (n - len(fails)) / n if n else None,
        "meets_99pct": bool(n and (n - len(fails)) / n >= REQUIRED_FRACTION),
        "worst_gap": max(gaps) if gaps else None,
        "most_negative_gap": min(gaps) if gaps else None,
        "median_abs_gap": float(np.median(np.abs(gaps))) if gaps else None,
        "tmpc_strictly_lower": sum(1 for g in gaps if g < -REL_TOL),
        "random_beat_structured": len(rand_better),
        "tmpc_max_violation": max(tv) if tv else None,
        "tmpc_infeasible_cases": sum(1 for v in tv if not v <= TMPC_VIOLATION),
        "max_objective_check_rel": max(
            (r.get("objective_check_rel", 0.0) for r in scored), default=None
        ),
        "max_tmpc_cost_check_rel": max(
            (r.get("tmpc_cost_check_rel", 0.0) for r in recs), default=None
        ),
        "median_tmpc_ms": float(np.median(tm)) if tm else None,
        "max_tmpc_ms": float(np.max(tm)) if tm else None,
        "median_ipopt_s": float(np.median(ip)) if ip else None,
        "median_ipopt_starts": float(np.median([r["ipopt_starts"] for r in recs])),
        "median_ipopt_accepted": float(np.median([r["ipopt_accepted"] for r in recs])),
        "failures": [
            {
                k: r.get(k)
                for k in (
                    "case",
                    "x0",
                    "tmpc",
                    "best",
                    "gap",
                    "best_label",
                    "tmpc_status",
                    "ipopt_from_tmpc",
                )
            }
            for r in fails
        ],
    }


def _fmt(v, spec=".3g") -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return format(v, spec)


def _markdown(result: dict) -> str:
    cfg = result["config"]
    lines = [
        "# tmpc cold multistart vs IPOPT multistart (acceptance check of the cold solve)",
        "",
        f"Command: `{cfg['command']}`",
        "",
        (
            f"States per setup: {cfg['states']} (uniform in X∩E, seed {cfg['seed']}); IPOPT starts "
            f"per case: the structured guesses of `peers.initial_guesses` plus {cfg['random_starts']} "
            "random ones (`uniform` rollouts in U∩D/D and `perturbed` structured guesses, "
            f"alternating). IPOPT results kept: success and violation of (18) <= {ACCEPT_VIOLATION:g}. "
            f"Success: tmpc <= best IPOPT * (1 + {REL_TOL:g}). Required: >= {REQUIRED_FRACTION:.0%}."
        ),
        "",
        (
            "| setup | N | cases | successes | fraction | >= 99% | worst gap | tmpc lower (< -1e-7) "
            "| random beat structured | tmpc max viol | median tmpc cold ms | max tmpc ms "
            "| median IPOPT total s | IPOPT starts (accepted) |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, g in result["groups"].items():
        s = g["summary"]
        lines.append(
            f"| {g['setup']} | {g['horizon']} | {s['scored']} | {s['successes']} "
            f"| {_fmt(s['success_fraction'], '.4f')} | {'yes' if s['meets_99pct'] else 'NO'} "
            f"| {_fmt(s['worst_gap'], '.2e')} | {s['tmpc_strictly_lower']} "
            f"| {s['random_beat_structured']} | {_fmt(s['tmpc_max_violation'], '.1e')} "
            f"| {_fmt(s['median_tmpc_ms'], '.1f')} | {_fmt(s['max_tmpc_ms'], '.1f')} "
            f"| {_fmt(s['median_ipopt_s'], '.2f')} "
            f"| {_fmt(s['median_ipopt_starts'], '.0f')} ({_fmt(s['median_ipopt_accepted'], '.0f')}) |"
        )
    lines += [
        "",
        (
            "Gap = (tmpc - best) / best; worst gap is the largest (positive = tmpc worse). "
            "'random beat structured': cases where a random IPOPT start found a value lower (by > "
            "1e-7 relative) than every structured IPOPT start. tmpc max viol: largest violation "
            "of (18) of tmpc's solutions, evaluated independently (peers.constraint_violation)."
        ),
        "",
    ]
    nref = {k: g["summary"]["no_ipopt_reference"] for k, g in result["groups"].items()}
    if any(nref.values()):
        lines += [f"Cases without any accepted IPOPT solution (not scored): {nref}", ""]
    lines += ["## Failures", ""]
    any_fail = False
    for key, g in result["groups"].items():
        for f in g["summary"]["failures"]:
            any_fail = True
            x0 = ", ".join(f"{v:.6f}" for v in f["x0"])
            lines.append(
                f"- {key} case {f['case']}: x0 = ({x0}); tmpc {f['tmpc']!r} "
                f"({f['tmpc_status']}), best IPOPT {f['best']!r} from {f['best_label']}, "
                f"gap {_fmt(f['gap'], '.3e')}; IPOPT from tmpc's solution: "
                f"{f['ipopt_from_tmpc']!r}"
            )
    if not any_fail:
        lines.append("None.")
    lines += ["", "## Same problem", ""]
    lines.append(
        "Largest differences between the tmpc controller and the CasADi setup (data read back "
        "from the controller; f, g, l, l_phi of both at 200 random points; objective of tmpc's "
        "formulation on IPOPT's best sequence of every case):"
    )
    lines.append("")
    for key, g in result["groups"].items():
        pi = g["problem_identity"]
        items = ", ".join(
            f"{k} {_fmt(v, '.1e')}"
            for k, v in pi.items()
            if k not in ("ok", "horizon_equal")
        )
        lines.append(
            f"- {key}: ok={pi['ok']}, horizon equal={pi['horizon_equal']}; {items}; objective "
            f"on IPOPT's best {_fmt(g['summary']['max_objective_check_rel'], '.1e')} rel, "
            f"tmpc cost vs independent objective "
            f"{_fmt(g['summary']['max_tmpc_cost_check_rel'], '.1e')} rel"
        )
    m = result["machine"]
    lines += [
        "",
        (
            f"Wall time {result['wall_seconds']:.0f} s with {cfg['workers']} worker(s) on "
            f"{m['cpus']} CPUs ({m['platform']}, Python {m['python']}, CasADi {m['casadi']}). "
            "Times are measured inside the workers, which run side by side."
        ),
        "",
    ]
    return "\n".join(lines)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    return o


# --------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------


def _parser(prog: str = "python -m tmpc_studies bench multistart") -> argparse.ArgumentParser:
    from tmpc_studies import cliutil

    ap = cliutil.parser(
        prog,
        "tmpc's cold multistart value vs the best of an IPOPT multistart (structured + random "
        "starts) on random states; writes DIR/multistart.json and DIR/multistart.md. About "
        "150 s for the defaults on 2 cores; progress on stderr.",
    )
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument(
        "--states", type=int, default=None, help="states per setup (default 200)"
    )
    ap.add_argument(
        "--random-starts",
        type=int,
        default=None,
        help="random IPOPT starts per case, besides the structured ones (default 30)",
    )
    ap.add_argument(
        "--seed", type=int, default=1, help="seed of states and random starts"
    )
    cliutil.add_list_argument(
        ap, "--setups", allowed=tuple(SETUPS), metavar="SETUP",
        help="subset of paper second (default both; --quick: paper)",
    )
    cliutil.add_list_argument(
        ap, "--horizons", item=cliutil.positive_int, metavar="N",
        help="horizons of the paper setup (default 1 5; --quick: 1)",
    )
    cliutil.add_list_argument(
        ap, "--second-horizons", item=cliutil.positive_int, metavar="N",
        help=f"horizons of the second setup (default {peers.SECOND_HORIZON})",
    )
    ap.add_argument(
        "--workers", type=cliutil.positive_int, default=2, help="worker processes"
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="4 states, 4 random starts, paper setup, N = 1 (unless given explicitly)",
    )
    ap.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 if a configuration is below 99%% success",
    )
    return ap


def main(argv=None, prog: str = "python -m tmpc_studies bench multistart") -> int:
    """Entry point of ``python -m tmpc_studies bench multistart``; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = _parser(prog)
    try:
        a = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    q = a.quick
    n_states = a.states if a.states is not None else (4 if q else 200)
    n_random = a.random_starts if a.random_starts is not None else (4 if q else 30)
    setups = list(dict.fromkeys(a.setups)) if a.setups else (["paper"] if q else ["paper", "second"])
    horizons = a.horizons if a.horizons is not None else ([1] if q else [1, 5])
    second_h = (
        a.second_horizons if a.second_horizons is not None else [peers.SECOND_HORIZON]
    )
    for s in setups:
        if s not in SETUPS:
            ap.error(f"unknown setup {s!r} (expected paper or second)")
    if n_states < 1 or n_random < 0 or a.workers < 1 or min(horizons + second_h) < 1:
        ap.error("--states, --workers and horizons must be >= 1, --random-starts >= 0")
    os.makedirs(a.out, exist_ok=True)
    t_start = time.perf_counter()

    configs = []  # (key, setup_key, setup_index, N)
    for si, sk in enumerate(setups):
        for N in horizons if sk == "paper" else second_h:
            configs.append((f"{sk}-N{N}", sk, list(SETUPS).index(sk), N))

    result: dict = {
        "config": {
            "command": "python -m tmpc_studies bench multistart " + " ".join(argv),
            "states": n_states,
            "random_starts": n_random,
            "seed": a.seed,
            "setups": setups,
            "horizons": horizons,
            "second_horizons": second_h,
            "workers": a.workers,
            "quick": q,
            "rel_tol": REL_TOL,
            "accept_violation": ACCEPT_VIOLATION,
            "required_fraction": REQUIRED_FRACTION,
        },
        "groups": {},
    }
    states = {
        sk: peers.random_starts(SETUPS[sk](), n_states, seed=a.seed) for sk in setups
    }
    for key, sk, _, N in configs:
        setup = SETUPS[sk]()
        ctrl = peers.tmpc_controller(setup, N)
        pi = problem_identity(setup, N, ctrl, seed=a.seed)
        if not pi["ok"]:
            _log(f"{key}: the tmpc controller and the CasADi OCP differ: {pi}")
            return 1
        result["groups"][key] = {
            "setup": setup.name,
            "setup_key": sk,
            "horizon": N,
            "problem_identity": pi,
        }
        _log(
            f"{key}: same problem checked (f {pi['model_f']:.1e}, l {pi['stage_cost_rel']:.1e})"
        )

    tasks = [
        (key, (sk, si, N, i, x.tolist(), n_random, a.seed))
        for key, sk, si, N in configs
        for i, x in enumerate(states[sk])
    ]
    recs: dict[str, list] = {key: [] for key, *_ in configs}
    total = len(tasks)
    _log(
        f"{total} cases ({len(configs)} configurations x {n_states} states), {a.workers} worker(s)"
    )

    def _record(key, rec, done):
        recs[key].append(rec)
        if not rec.get("success", True):
            _log(
                f"{key} case {rec['case']}: FAIL tmpc {rec['tmpc']!r} vs IPOPT {rec['best']!r} "
                f"(gap {rec['gap']:.2e}, x0 {rec['x0']})"
            )
        if done % max(1, total // 20) == 0 or done == total:
            el = time.perf_counter() - t_start
            _log(
                f"{done}/{total} cases, {el:.0f} s, ETA {el / done * (total - done):.0f} s"
            )

    if a.workers == 1:
        for done, (key, args) in enumerate(tasks, 1):
            _record(key, run_case(*args), done)
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(run_case, *args): key for key, args in tasks}
            for done, fut in enumerate(as_completed(futs), 1):
                _record(futs[fut], fut.result(), done)

    ok_all = True
    for key, g in result["groups"].items():
        rs = sorted(recs[key], key=lambda r: r["case"])
        g["summary"] = _summary(rs)
        g["cases"] = rs
        s = g["summary"]
        ok_all &= s["meets_99pct"]
        _log(
            f"{key}: {s['successes']}/{s['scored']} = {_fmt(s['success_fraction'], '.4f')} "
            f"worst gap {_fmt(s['worst_gap'], '.2e')}, median tmpc {s['median_tmpc_ms']:.1f} ms, "
            f"median IPOPT {s['median_ipopt_s']:.2f} s"
        )

    import casadi

    result["machine"] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "casadi": getattr(casadi, "__version__", "?"),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
    }
    result["wall_seconds"] = time.perf_counter() - t_start
    result["meets_99pct_everywhere"] = bool(ok_all)
    with open(os.path.join(a.out, "multistart.json"), "w") as fh:
        json.dump(_jsonable(result), fh, indent=1)
    with open(os.path.join(a.out, "multistart.md"), "w") as fh:
        fh.write(_markdown(result))
    _log(
        f"wrote {a.out}/multistart.json, multistart.md in {result['wall_seconds']:.0f} s"
    )
    return 1 if (a.strict and not ok_all) else 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m tmpc_studies.multistart_check"))
