"""``python -m tmpc_studies bench peers --out DIR [--quick]``: tmpc against CasADi peers.

For each solver (tmpc, IPOPT, FATROP, CasADi sqpmethod; see :mod:`tmpc_studies.peers` for their
configurations) and each problem group

* ``paper-N1``, ``paper-N5``: the three starts (26) of Section VI, horizons 1 and 5;
* ``pentagon-N3``: random starts of :func:`tmpc_studies.peers.second_setup` (horizon 3);

it runs warm-started MPC closed loops (feedback (19), plant ``x+ = f(x, u0)``) and measures
the wall time of each Python ``step`` call. Caches are warmed by a short untimed loop first,
and the solvers are interleaved step by step (the order rotates every step), so slow drifts
of the machine hit all of them alike. The first step of every loop is a cold multistart for
every solver; it is reported apart from the warm steps. It also solves every start cold
(``V_N(x0)``; CasADi: best of a multistart) and compares the values with tmpc's, and runs a
scaling study of the warm step time over horizons ``N in {1, 2, 5, 10, 20, 50}``.

Writes ``DIR/peers.md`` (tables), ``DIR/peers.json`` (everything, raw step times included),
``DIR/peers.png`` (step-time distributions per solver and group, log axis) and
``DIR/scaling.png`` (median warm step time over N, log-log, with fitted slopes). Progress
goes to stderr. ``--quick`` runs fewer starts, steps and horizons (for tests).

If tmpc's extension cannot be imported, tmpc is left out (with a warning) and values are
compared with IPOPT instead.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass

import numpy as np

from tmpc_studies import peers

ALL_SOLVERS = ("tmpc", "ipopt", "fatrop", "sqpmethod")

# tmpc status strings counted as converged (lower case, prefix match).
_TMPC_OK = ("converged",)


def _log(msg: str) -> None:
    print(f"[bench peers] {msg}", file=sys.stderr, flush=True)


def _tmpc_ok(status) -> bool:
    s = str(status).strip().lower()
    if any(bad in s for bad in ("not", "fail", "infeas", "max", "error", "numerical")):
        return False
    return s.startswith(_TMPC_OK)


# --------------------------------------------------------------------------------------
# Uniform runners
# --------------------------------------------------------------------------------------


class _PeerRunner:
    """A CasADi solver behind the interface the benchmark uses."""

    def __init__(
        self, solver: str, setup: peers.Setup, horizon: int, multistart_random: int
    ):
        self.name = solver
        self.setup = setup
        self.horizon = horizon
        self.multistart_random = multistart_random
        self.ctrl = peers.CasadiController(setup, horizon, solver)

    def reset(self) -> None:
        self.ctrl.reset()

    def step(self, x: np.ndarray) -> np.ndarray:
        return self.ctrl.step(x)

    def step_info(self) -> dict:
        h = self.ctrl.history[-1]
        return {
            "iterations": h["iterations"],
            "success": h["success"],
            "feasible": h["feasible"],
            "cold": h["cold"],
            "fallback": h["status"].startswith("fallback"),
            "cost": h["cost"],
        }

    def cold(self, x0: np.ndarray) -> dict:
        t0 = time.perf_counter()
        ms = peers.best_cold(
            self.setup,
            self.horizon,
            x0,
            n_random=self.multistart_random,
            seed=0,
            ocp=self.ctrl.ocp,
        )
        dt = time.perf_counter() - t0
        if ms.best is None:
            return {
                "cost": None,
                "success": False,
                "seconds": dt,
                "iterations": None,
                "starts": len(ms.values),
            }
        return {
            "cost": ms.best.cost,
            "success": True,
            "seconds": dt,
            "iterations": int(sum(r.iterations for r in ms.results)),
            "starts": len(ms.values),
            "label": ms.label,
        }


class _TmpcRunner:
    """tmpc's ``Controller`` behind the interface the benchmark uses."""

    name = "tmpc"

    def __init__(self, setup: peers.Setup, horizon: int):
        self.ctrl = peers.tmpc_controller(setup, horizon)

    def reset(self) -> None:
        self.ctrl.reset()

    def step(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(
            self.ctrl.step(np.ascontiguousarray(x, dtype=float)), dtype=float
        )

    def step_info(self) -> dict:
        # tmpc's Controller.last_step is a StepInfo (value, path "sqp" / "fallback" /
        # "cold", status, iterations, max_violation); tolerate its absence.
        v = getattr(self.ctrl, "last_step", None)
        if callable(v):
            v = v()
        if v is None or not hasattr(v, "iterations"):
            return {
                "iterations": None,
                "success": None,
                "feasible": None,
                "cold": None,
                "fallback": None,
                "cost": None,
            }
        path = str(getattr(v, "path", ""))
        viol = getattr(v, "max_violation", None)
        return {
            "iterations": int(v.iterations),
            "success": _tmpc_ok(getattr(v, "status", "")),
            "feasible": None if viol is None else bool(viol <= 1e-6),
            "cold": path == "cold",
            "fallback": path == "fallback",
            "cost": float(v.value) if hasattr(v, "value") else None,
            "status": str(getattr(v, "status", "")),
        }

    def cold(self, x0: np.ndarray) -> dict:
        self.ctrl.reset()
        t0 = time.perf_counter()
        sol = self.ctrl.solve(np.ascontiguousarray(x0, dtype=float))
        dt = time.perf_counter() - t0
        self.ctrl.reset()
        return {
            "cost": float(sol.cost),
            "success": _tmpc_ok(sol.status),
            "seconds": dt,
            "iterations": int(sol.iterations),
            "status": str(sol.status),
        }


def _tmpc_available() -> str | None:
    """``None`` if tmpc's extension works, else the reason."""
    try:
        import tmpc

        if not hasattr(tmpc, "Controller"):
            return "tmpc has no Controller (extension not built?)"
        return None
    except Exception as e:  # noqa: BLE001
        return f"{type(e).__name__}: {e}"


def _make_runners(solvers, setup, horizon, multistart_random):
    out = []
    for s in solvers:
        if s == "tmpc":
            out.append(_TmpcRunner(setup, horizon))
        else:
            out.append(_PeerRunner(s, setup, horizon, multistart_random))
    return out


# --------------------------------------------------------------------------------------
# Experiments
# --------------------------------------------------------------------------------------


@dataclass
class Group:
    """A set of closed loops sharing setup and horizon."""

    name: str
    setup: peers.Setup
    horizon: int
    starts: list


def _warm_up(runners, setup, x0, steps=3) -> None:
    for r in runners:
        r.reset()
        x = np.array(x0, dtype=float)
        for _ in range(steps):
            u = r.step(x)
            x = peers.f(setup, x, u)
        r.reset()


def _closed_loops(group: Group, runners, steps: int, tag: str) -> dict:
    """Interleaved closed loops from every start of ``group``; raw per-step records."""
    setup = group.setup
    names = [r.name for r in runners]
    rec = {
        n: {
            "warm_times": [],
            "first_times": [],
            "iterations": [],
            "success": [],
            "feasible": [],
            "cold_fallbacks": 0,
            "plan_fallbacks": 0,
            "errors": [],
            "loops": [],
        }
        for n in names
    }
    _warm_up(runners, setup, group.starts[0][1])
    for si, (label, x0) in enumerate(group.starts):
        _log(f"{tag}: closed loop {si + 1}/{len(group.starts)} ({label})")
        for r in runners:
            r.reset()
        xs = {n: np.array(x0, dtype=float) for n in names}
        traj = {n: {"x": [xs[n].tolist()], "u": [], "cost": []} for n in names}
        gc.collect()
        for k in range(steps):
            order = runners[k % len(runners) :] + runners[: k % len(runners)]
            for r in order:
                x = xs[r.name]
                d = rec[r.name]
                t0 = time.perf_counter()
                try:
                    u = r.step(x)
                except Exception as e:  # noqa: BLE001  (a solver error must not end the run)
                    dt = time.perf_counter() - t0
                    d["errors"].append(f"{label} step {k}: {type(e).__name__}: {e}")
                    _log(f"{tag}: {r.name} raised {type(e).__name__}: {e}")
                    u = np.zeros(2)
                    info = {
                        "iterations": None,
                        "success": False,
                        "feasible": False,
                        "cold": None,
                        "fallback": None,
                        "cost": None,
                    }
                else:
                    dt = time.perf_counter() - t0
                    info = r.step_info()
                if k == 0:
                    d["first_times"].append(dt)
                else:
                    d["warm_times"].append(dt)
                    d["iterations"].append(info["iterations"])
                    d["success"].append(info["success"])
                    d["feasible"].append(info["feasible"])
                    if info.get("cold"):
                        d["cold_fallbacks"] += 1
                    if info.get("fallback"):
                        d["plan_fallbacks"] += 1
                xn = peers.f(setup, x, u)
                traj[r.name]["u"].append(np.asarray(u, dtype=float).tolist())
                traj[r.name]["x"].append(xn.tolist())
                traj[r.name]["cost"].append(info["cost"])
                xs[r.name] = xn
        for n in names:
            X = np.array(traj[n]["x"])
            U = np.array(traj[n]["u"])
            closed_cost = float(
                sum(peers.stage_cost(setup, X[k], U[k]) for k in range(len(U)))
            )
            err = float(np.linalg.norm(X[-1] - setup.target))
            in_x = bool(all(setup.in_workspace(p, 1e-7) for p in X[:, :2]))
            in_e = bool(np.all(np.abs(X[:, 2] - setup.target[2]) <= math.pi + 1e-7))
            u_ok = bool(
                all(
                    2 * abs(u[0]) + setup.robot.track_width * abs(u[1])
                    <= setup.robot.speed_bound * (1 + 1e-7) + 1e-9
                    for u in U
                )
            )
            vals = [c for c in traj[n]["cost"] if c is not None]
            decrease = None
            if len(vals) == len(U):
                # (25): V(x_{k+1}) <= V(x_k) - l(x_k, u_k)
                decrease = bool(
                    all(
                        vals[k + 1]
                        <= vals[k]
                        - peers.stage_cost(setup, X[k], U[k])
                        + 1e-6 * max(1.0, abs(vals[k]))
                        for k in range(len(vals) - 1)
                    )
                )
            rec[n]["loops"].append(
                {
                    "start": label,
                    "x0": list(map(float, x0)),
                    "closed_loop_cost": closed_cost,
                    "final_error": err,
                    "in_X": in_x,
                    "in_E": in_e,
                    "inputs_in_U": u_ok,
                    "value_decrease_25": decrease,
                    "values": traj[n]["cost"],
                }
            )
    return rec


def _cold_values(group: Group, runners, tag: str) -> dict:
    out = {r.name: [] for r in runners}
    for si, (label, x0) in enumerate(group.starts):
        _log(f"{tag}: cold V_N(x0) {si + 1}/{len(group.starts)} ({label})")
        order = runners[si % len(runners) :] + runners[: si % len(runners)]
        for r in order:
            try:
                res = r.cold(np.array(x0, dtype=float))
            except Exception as e:  # noqa: BLE001
                _log(f"{tag}: {r.name} cold solve raised {type(e).__name__}: {e}")
                res = {
                    "cost": None,
                    "success": False,
                    "seconds": float("nan"),
                    "iterations": None,
                    "error": f"{type(e).__name__}: {e}",
                }
            res["start"] = label
            out[r.name].append(res)
    return out


def _pct(v, q):
    return float(np.percentile(v, q)) if len(v) else float("nan")


def _summarize(group: Group, loops: dict, cold: dict, ref: str) -> dict:
    summary = {}
    ref_costs = [c["cost"] for c in cold[ref]] if ref in cold else None
    for name, d in loops.items():
        t = np.array(d["warm_times"]) * 1e3
        its = [i for i in d["iterations"] if i is not None]
        succ = [s for s in d["success"] if s is not None]
        feas = [s for s in d["feasible"] if s is not None]
        entry = {
            "warm_steps": len(t),
            "median_ms": float(np.median(t)) if len(t) else float("nan"),
            "p95_ms": _pct(t, 95),
            "max_ms": float(np.max(t)) if len(t) else float("nan"),
            "first_step_median_ms": float(np.median(d["first_times"]) * 1e3),
            "iterations_median": float(np.median(its)) if its else None,
            "iterations_max": int(max(its)) if its else None,
            "not_converged": int(sum(1 for s in succ if not s)) if succ else None,
            "infeasible": int(sum(1 for s in feas if not s)) if feas else None,
            "cold_fallbacks": int(d["cold_fallbacks"]),
            "plan_fallbacks": int(d["plan_fallbacks"]),
            "errors": len(d["errors"]),
            "reached_target": int(
                sum(1 for lp in d["loops"] if lp["final_error"] < 1e-3)
            ),
            "loops": len(d["loops"]),
            "constraint_ok_loops": int(
                sum(
                    1
                    for lp in d["loops"]
                    if lp["in_X"] and lp["in_E"] and lp["inputs_in_U"]
                )
            ),
            "value_decrease_ok_loops": int(
                sum(1 for lp in d["loops"] if lp["value_decrease_25"])
            ),
            "value_decrease_checked_loops": int(
                sum(1 for lp in d["loops"] if lp["value_decrease_25"] is not None)
            ),
        }
        cv = cold.get(name, [])
        entry["cold_failures"] = int(sum(1 for c in cv if not c["success"]))
        entry["cold_median_s"] = (
            float(np.median([c["seconds"] for c in cv])) if cv else None
        )
        if ref_costs is not None and name != ref:
            rel = [
                abs(c["cost"] - r0) / abs(r0)
                for c, r0 in zip(cv, ref_costs)
                if c["cost"] is not None and r0 is not None
            ]
            worse = [
                (c["cost"] - r0) / abs(r0)
                for c, r0 in zip(cv, ref_costs)
                if c["cost"] is not None and r0 is not None
            ]
            entry["cold_max_rel_diff_to_ref"] = float(max(rel)) if rel else None
            entry["cold_max_rel_excess_over_ref"] = float(max(worse)) if worse else None
        summary[name] = entry
    if ref in summary:
        m_ref = summary[ref]["median_ms"]
        for name, e in summary.items():
            e["median_ratio_to_ref"] = e["median_ms"] / m_ref if m_ref > 0 else None
    return summary


def _fit_slope(ns, ts):
    ns = np.asarray(ns, dtype=float)
    ts = np.asarray(ts, dtype=float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def _scaling(solvers, horizons, starts, steps, multistart_random) -> dict:
    setup = peers.paper_setup()
    out = {
        s: {"N": [], "median_ms": [], "p95_ms": [], "iterations_median": []}
        for s in solvers
    }
    for N in horizons:
        tag = f"scaling N={N}"
        _log(f"{tag}: building solvers")
        runners = _make_runners(solvers, setup, N, multistart_random)
        g = Group(f"scaling-N{N}", setup, N, starts)
        loops = _closed_loops(g, runners, steps, tag)
        for s in solvers:
            t = np.array(loops[s]["warm_times"]) * 1e3
            its = [i for i in loops[s]["iterations"] if i is not None]
            out[s]["N"].append(N)
            out[s]["median_ms"].append(float(np.median(t)))
            out[s]["p95_ms"].append(_pct(t, 95))
            out[s]["iterations_median"].append(float(np.median(its)) if its else None)
    for s in solvers:
        out[s]["slope_all"] = _fit_slope(out[s]["N"], out[s]["median_ms"])
        big = [i for i, n in enumerate(out[s]["N"]) if n >= 5]
        out[s]["slope_N_ge_5"] = _fit_slope(
            [out[s]["N"][i] for i in big], [out[s]["median_ms"][i] for i in big]
        )
    return out


# --------------------------------------------------------------------------------------
# Reporting
# --------------------------------------------------------------------------------------


def _fmt(v, spec=".3g"):
    if v is None:
        return "n/a"
    if isinstance(v, float) and not math.isfinite(v):
        return "n/a"
    return format(v, spec)


def _markdown(result: dict) -> str:
    ref = result["reference"]
    lines = ["# tmpc against CasADi peers", ""]
    cfg = result["config"]
    lines += [
        (
            f"Solvers: {', '.join(cfg['solvers'])}. Reference for value comparisons and "
            f"time ratios: **{ref}**. Closed loops of {cfg['steps']} steps; times are wall "
            f"times of one Python `step` call (warm steps, i.e. all but the first), caches "
            f"warmed, solvers interleaved step by step. CasADi cold values are the best of a "
            f"multistart ({cfg['multistart_random']} random perturbations on top of the "
            f"structured guesses)."
        ),
        "",
    ]
    if result.get("tmpc_unavailable"):
        lines += [f"> tmpc was not benchmarked: {result['tmpc_unavailable']}", ""]
    lines += [
        "## Warm MPC step time",
        "",
        (
            "| group | solver | steps | median ms | p95 ms | max ms | median / "
            f"{ref} | iters median | iters max | not converged | infeasible | cold "
            "re-solves | fallbacks | first step ms | reached x* | loops |"
        ),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for gname, g in result["groups"].items():
        for s, e in g["summary"].items():
            lines.append(
                f"| {gname} | {s} | {e['warm_steps']} | {_fmt(e['median_ms'])} | "
                f"{_fmt(e['p95_ms'])} | {_fmt(e['max_ms'])} | "
                f"{_fmt(e.get('median_ratio_to_ref'))} | {_fmt(e['iterations_median'])} | "
                f"{_fmt(e['iterations_max'])} | {_fmt(e['not_converged'])} | "
                f"{_fmt(e['infeasible'])} | {e['cold_fallbacks']} | "
                f"{e['plan_fallbacks']} | {_fmt(e['first_step_median_ms'])} | {e['reached_target']} | {e['loops']} |"
            )
    lines += [
        "",
        "## Cold values V_N(x0)",
        "",
        (
            f"| group | solver | cold failures | max rel. diff to {ref} | max rel. excess "
            f"over {ref} | median cold solve s | (25) holds / checked loops | constraints "
            "ok loops | step errors |"
        ),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for gname, g in result["groups"].items():
        for s, e in g["summary"].items():
            lines.append(
                f"| {gname} | {s} | {e['cold_failures']} | "
                f"{_fmt(e.get('cold_max_rel_diff_to_ref'), '.2e')} | "
                f"{_fmt(e.get('cold_max_rel_excess_over_ref'), '.2e')} | "
                f"{_fmt(e['cold_median_s'])} | {e['value_decrease_ok_loops']} / "
                f"{e['value_decrease_checked_loops']} | {e['constraint_ok_loops']} | "
                f"{e['errors']} |"
            )
    lines += [
        "",
        "### Paper cases (10 digits)",
        "",
        "| case | " + " | ".join(cfg["solvers"]) + " |",
        "|---|" + "---:|" * len(cfg["solvers"]),
    ]
    for gname, g in result["groups"].items():
        if not gname.startswith("paper"):
            continue
        for i, st in enumerate(g["starts"]):
            row = [f"{gname} {st}"]
            for s in cfg["solvers"]:
                c = g["cold"][s][i]["cost"] if s in g["cold"] else None
                row.append("n/a" if c is None else f"{c:.10f}")
            lines.append("| " + " | ".join(row) + " |")
    sc = result.get("scaling")
    if sc:
        solvers = list(sc.keys())
        ns = sc[solvers[0]]["N"]
        lines += [
            "",
            "## Scaling of the warm step time (paper setup)",
            "",
            "| N | " + " | ".join(f"{s} median ms" for s in solvers) + " |",
            "|---:|" + "---:|" * len(solvers),
        ]
        for j, n in enumerate(ns):
            lines.append(
                f"| {n} | "
                + " | ".join(_fmt(sc[s]["median_ms"][j]) for s in solvers)
                + " |"
            )
        lines.append(
            "| slope (all N) | "
            + " | ".join(_fmt(sc[s]["slope_all"], ".2f") for s in solvers)
            + " |"
        )
        lines.append(
            "| slope (N >= 5) | "
            + " | ".join(_fmt(sc[s]["slope_N_ge_5"], ".2f") for s in solvers)
            + " |"
        )
    m = result["machine"]
    lines += [
        "",
        (
            f"Machine: {m['platform']}, Python {m['python']}, CasADi {m['casadi']}, "
            f"{m['cpus']} CPUs. Total wall time {result['wall_seconds']:.0f} s."
        ),
        "",
    ]
    return "\n".join(lines)


def _plots(result: dict, out_dir: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = result["groups"]
    fig, axes = plt.subplots(
        1, len(groups), figsize=(4.5 * len(groups), 4.2), squeeze=False
    )
    for ax, (gname, g) in zip(axes[0], groups.items()):
        names = list(g["raw"].keys())
        data = [
            np.maximum(np.array(g["raw"][n]["warm_times"]) * 1e3, 1e-3) for n in names
        ]
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20)
        ax.set_yscale("log")
        ax.set_title(gname)
        ax.set_ylabel("warm MPC step [ms]")
        ax.grid(True, which="both", axis="y", alpha=0.3)
    fig.suptitle("Step-time distributions (box: quartiles, whiskers: 5-95 %)")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "peers.png"), dpi=120)
    plt.close(fig)

    sc = result.get("scaling")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    if sc:
        for s, d in sc.items():
            ns = np.array(d["N"], dtype=float)
            med = np.array(d["median_ms"], dtype=float)
            slope = d["slope_all"]
            ax.loglog(ns, med, "o-", label=f"{s} (slope {_fmt(slope, '.2f')})")
            ax.fill_between(ns, med, np.array(d["p95_ms"], dtype=float), alpha=0.15)
    ax.set_xlabel("horizon N")
    ax.set_ylabel("warm MPC step [ms] (median, band to p95)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("Warm step time over the horizon (paper setup)")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "scaling.png"), dpi=120)
    plt.close(fig)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    return o


def main(argv=None, prog: str = "python -m tmpc_studies bench peers") -> int:
    """Entry point of ``python -m tmpc_studies bench peers``; returns the process exit code."""
    from tmpc_studies import cliutil

    ap = cliutil.parser(
        prog,
        "Benchmark tmpc against CasADi solvers (IPOPT, FATROP, sqpmethod) on OCP (18); "
        "writes DIR/peers.md, DIR/peers.json, DIR/peers.png, DIR/scaling.png. About 6 "
        "minutes for the defaults on 2 cores; progress on stderr.",
    )
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="12 steps, 3 random starts, 1 multistart perturbation, horizons 1 2 5",
    )
    cliutil.add_list_argument(
        ap, "--solvers", allowed=tuple(ALL_SOLVERS), default=list(ALL_SOLVERS),
        metavar="SOLVER", help="solvers",
    )
    ap.add_argument(
        "--steps", type=int, default=None, help="closed-loop steps (default 60)"
    )
    ap.add_argument(
        "--random-starts",
        type=int,
        default=None,
        help="random starts of the second setup (default 50)",
    )
    ap.add_argument(
        "--multistart-random",
        type=int,
        default=None,
        help="random perturbations per CasADi cold multistart (default 8)",
    )
    cliutil.add_list_argument(
        ap, "--horizons", item=cliutil.positive_int, metavar="N",
        help="scaling-study horizons (default 1 2 5 10 20 50; --quick: 1 2 5)",
    )
    ap.add_argument(
        "--seed", type=int, default=20240611, help="seed of the random starts"
    )
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2

    quick = args.quick
    steps = args.steps if args.steps is not None else (12 if quick else 60)
    n_rand = (
        args.random_starts if args.random_starts is not None else (3 if quick else 50)
    )
    ms_rand = (
        args.multistart_random
        if args.multistart_random is not None
        else (1 if quick else 8)
    )
    horizons = (
        list(args.horizons) if args.horizons else ([1, 2, 5] if quick else [1, 2, 5, 10, 20, 50])
    )
    solvers = list(dict.fromkeys(args.solvers))
    tmpc_reason = None
    if "tmpc" in solvers:
        tmpc_reason = _tmpc_available()
        if tmpc_reason:
            _log(f"WARNING: tmpc left out: {tmpc_reason}")
            solvers.remove("tmpc")
    if not solvers:
        ap.error("no solver left to benchmark")
    ref = "tmpc" if "tmpc" in solvers else solvers[0]
    os.makedirs(args.out, exist_ok=True)

    t_start = time.perf_counter()
    paper = peers.paper_setup()
    second = peers.second_setup()
    pstarts = [(f"x0={i + 1}", x0) for i, x0 in enumerate(peers.paper_starts())]
    rstarts = [
        (f"r{i}", x0)
        for i, x0 in enumerate(peers.random_starts(second, n_rand, seed=args.seed))
    ]
    groups = [
        Group("paper-N1", paper, 1, pstarts),
        Group("paper-N5", paper, 5, pstarts),
        Group(
            f"pentagon-N{peers.SECOND_HORIZON}", second, peers.SECOND_HORIZON, rstarts
        ),
    ]

    result = {
        "config": {
            "solvers": solvers,
            "steps": steps,
            "random_starts": n_rand,
            "multistart_random": ms_rand,
            "horizons": horizons,
            "seed": args.seed,
            "quick": quick,
        },
        "reference": ref,
        "tmpc_unavailable": tmpc_reason,
        "groups": {},
    }
    for g in groups:
        _log(f"{g.name}: building solvers ({', '.join(solvers)})")
        runners = _make_runners(solvers, g.setup, g.horizon, ms_rand)
        loops = _closed_loops(g, runners, steps, g.name)
        cold = _cold_values(g, runners, g.name)
        summary = _summarize(g, loops, cold, ref)
        result["groups"][g.name] = {
            "horizon": g.horizon,
            "setup": g.setup.name,
            "starts": [lab for lab, _ in g.starts],
            "summary": summary,
            "cold": cold,
            "raw": loops,
        }
        for s, e in summary.items():
            _log(
                f"{g.name}: {s:9s} median {e['median_ms']:.3f} ms, p95 {e['p95_ms']:.3f} ms, "
                f"cold max rel diff {_fmt(e.get('cold_max_rel_diff_to_ref'), '.1e')}"
            )

    scale_starts = pstarts[:1] if quick else pstarts
    result["scaling"] = _scaling(solvers, horizons, scale_starts, steps, ms_rand)

    import casadi

    result["machine"] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
    }
    result["wall_seconds"] = time.perf_counter() - t_start
    with open(os.path.join(args.out, "peers.json"), "w") as fh:
        json.dump(_jsonable(result), fh, indent=1)
    with open(os.path.join(args.out, "peers.md"), "w") as fh:
        fh.write(_markdown(result))
    _plots(result, args.out)
    _log(
        f"wrote {args.out}/peers.md, peers.json, peers.png, scaling.png "
        f"in {result['wall_seconds']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m tmpc_studies.bench_peers"))
