"""The Navigator from Python: maps, cells, closed loops on the study's three maps with a dense
footprint check independent of the controller (numpy geometry on the map's polygons), the
switch rule (a cold solve only at the first step and at switches), and a small run of the
rooms study."""

from __future__ import annotations

import copy
import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import tmpc
from tmpc_studies import rooms

SQ = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]


def test_map_is_validated_and_oriented() -> None:
    m = tmpc.Map(SQ[::-1], [[[1, 1], [1, 2], [2, 2], [2, 1]]])
    r = np.asarray(m.room)
    area2 = np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1])
    assert area2 > 0  # counter-clockwise
    assert len(m.obstacles) == 1 and m.obstacles[0].shape == (4, 2)
    assert m.is_free([0.5, 0.5]) and not m.is_free([1.5, 1.5]) and not m.is_free([5.0, 0.0])
    with pytest.raises(tmpc.TmpcError, match="`obstacles`"):
        tmpc.Map(SQ, [[[3, 1], [5, 1], [5, 2]]])


def test_geo_and_numpy_clearances_agree() -> None:
    # two independent implementations: geo (in the core) and numpy (the study's dense check)
    spec = rooms.MAPS["room with 4 obstacles"]
    m = tmpc.Map(spec["room"], spec["obstacles"])
    rng = np.random.default_rng(3)
    p = rng.uniform([0, 0], [5, 4], size=(500, 2))
    ours = np.array([m.clearance(q) for q in p])
    theirs = rooms.clearance(p, np.asarray(m.room), [np.asarray(o) for o in m.obstacles])
    assert np.allclose(ours, np.maximum(theirs, 0.0), atol=1e-12)


@pytest.mark.parametrize("name", list(rooms.MAPS))
def test_closed_loops_park_without_collision(name: str) -> None:
    nav = rooms.make_navigator(name)
    room = np.asarray(nav.map.room)
    obstacles = [np.asarray(o) for o in nav.map.obstacles]
    target = np.asarray(nav.target)
    starts, coverage = rooms.sample_starts(nav, 4, np.random.default_rng(1))
    assert coverage > 0.98
    for x0 in starts:
        nl = tmpc.simulate(nav, x0, 300)
        assert isinstance(nl, tmpc.NavigationLoop)
        x, u = np.asarray(nl.x), np.asarray(nl.u)
        # dense check of the footprint along the continuous path, independent of the cells
        pts = np.array(
            [tmpc.xi(t, x[k], u[k])[:2] for k in range(len(u)) for t in np.linspace(0, nav.dt, 33)]
        )
        clear = rooms.clearance(pts, room, obstacles)
        assert clear.min() >= rooms.RADIUS - rooms.COLLISION_TOL, (x0, clear.min())
        # parked at x* (heading modulo 2 pi)
        assert np.linalg.norm(x[-1, :2] - target[:2]) <= 1e-6
        assert abs((x[-1, 2] - target[2] + math.pi) % (2 * math.pi) - math.pi) <= 1e-6
        # a cold solve only at the first step and at the switches, one per switch
        paths = nl.closed_loop.paths
        cold = [k for k, p in enumerate(paths) if p == "cold"]
        assert cold == [0] + [s for s in nl.switch_steps if s < len(paths)]
        assert len(nl.switch_time) == len(nl.switch_steps)
        # phases never go back, and the last is the target's
        assert all(b >= a for a, b in zip(nl.phase, nl.phase[1:]))
        assert nl.phase[-1] == len(nl.route_cells) - 1
        assert np.allclose(nl.goals[-1], target[:2])
    route = nav.route
    assert route is not None and route["targets"].shape == (len(route["cells"]), 3)


def test_step_reports_the_phase_and_switches() -> None:
    nav = rooms.make_navigator("corridor with a parking bay")
    assert nav.route is None and nav.last_step is None
    x = np.array([0.5, 0.5, 0.0])
    infos: list[tmpc.NavigatorStepInfo] = []
    f = tmpc.discretize
    for _ in range(120):
        u = nav.step(x)
        info = nav.last_step
        assert info is not None and np.array_equal(info.u, u)
        infos.append(info)
        x = f(x, u, nav.dt)
    assert infos[0].plan_time > 0 and infos[0].step.path == "cold"
    switched = [i for i in infos if i.switched]
    assert switched and all(i.step.path == "cold" and i.switch_time > 0 for i in switched)
    assert all(i.switch_time == 0 for i in infos if not i.switched)
    assert infos[-1].phase == infos[-1].phases - 1
    nav.reset()
    assert nav.route is None


def test_the_study_runs_small(tmp_path: Path) -> None:
    summary = rooms.run(tmp_path, quick=True, progress=False)
    assert summary["runs"] == 3 * 8
    assert summary["reached"] == summary["runs"] and summary["collisions"] == 0
    data = json.loads((tmp_path / "rooms.json").read_text())
    assert len(data["rows"]) == summary["runs"]
    assert all(r["min_clearance"] >= rooms.RADIUS - rooms.COLLISION_TOL for r in data["rows"])
    assert (tmp_path / "rooms.png").stat().st_size > 10_000
    assert summary["switch_time"]["max_ms"] is not None
    assert "total: 24/24 parked, 0 collisions" in rooms.format_table(summary)


def test_navigator_pickles_and_copies() -> None:
    nav = rooms.make_navigator("L-shaped room")
    x0 = [3.5, 0.5, 0.0]
    a = tmpc.simulate(nav, x0, 80)
    for other in [pickle.loads(pickle.dumps(nav)), copy.deepcopy(nav)]:
        assert isinstance(other, tmpc.Navigator) and other.route is None
        assert other.radius == nav.radius and np.array_equal(other.target, nav.target)
        assert len(other.cells) == len(nav.cells)
        b = tmpc.simulate(other, x0, 80)
        # deterministic: the same loop (step times aside)
        assert np.array_equal(a.x, b.x) and a.switch_steps == b.switch_steps
    m = pickle.loads(pickle.dumps(nav.map))
    assert np.array_equal(m.room, nav.map.room)


def test_ctrl_c_interrupts_a_long_navigation() -> None:
    import signal
    import subprocess
    import sys

    if not hasattr(signal, "setitimer"):
        pytest.skip("needs setitimer()")
    code = (
        "import signal, time, tmpc\n"
        "from tmpc_studies import rooms\n"
        "def handler(signum, frame):\n"
        "    raise KeyboardInterrupt\n"
        "signal.signal(signal.SIGALRM, handler)\n"
        "nav = rooms.make_navigator('L-shaped room')\n"
        "signal.setitimer(signal.ITIMER_REAL, 0.5)\n"
        "t = time.monotonic()\n"
        "try:\n"
        "    tmpc.simulate(nav, [3.5, 0.5, 0.0], 5_000_000)\n"
        "    print('finished')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', time.monotonic() - t)\n"
        "nav.reset()\n"
        "nav.step([3.5, 0.5, 0.0])\n"  # still usable
        "print('usable')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    lines = r.stdout.split("\n")
    assert r.returncode == 0, r.stderr
    assert lines[0].startswith("interrupted") and float(lines[0].split()[1]) < 5.0, r.stdout
    assert lines[1] == "usable"


def test_navigation_results_pickle_and_copy() -> None:
    import copy
    import pickle

    import numpy as np
    import tmpc

    room = [(0, 0), (5, 0), (5, 4), (0, 4)]
    obstacles = [[(1, 1), (1.6, 1), (1.6, 1.6), (1, 1.6)]]
    nav = tmpc.Navigator(
        tmpc.Robot(0.1, 0.1, 5.0, radius=0.1), tmpc.Map(room, obstacles), (4.4, 3.5, 0.0),
        dt=0.5, horizon=1, eta=0.75, Q=np.diag([1, 1, 0.2]), R=np.diag([1.5, 0.5]), beta=10.0,
    )
    loop = tmpc.simulate(nav, [0.5, 0.5, 0.0], 80)
    info = nav.last_step
    assert info is not None
    for proto in range(pickle.HIGHEST_PROTOCOL + 1):
        lp = pickle.loads(pickle.dumps(loop, protocol=proto))
        assert np.array_equal(lp.x, loop.x) and np.array_equal(lp.u, loop.u)
        assert lp.phase == loop.phase and lp.switch_steps == loop.switch_steps
        assert np.array_equal(lp.switch_time, loop.switch_time)
        assert np.array_equal(lp.goals, loop.goals) and lp.route_cells == loop.route_cells
        assert lp.plan_time == loop.plan_time and lp.route_length == loop.route_length
        assert not lp.goals.flags.writeable and not lp.switch_time.flags.writeable
        ip = pickle.loads(pickle.dumps(info, protocol=proto))
        assert (ip.phase, ip.phases, ip.switched) == (info.phase, info.phases, info.switched)
        assert (ip.switch_time, ip.plan_time, ip.total_time) == (
            info.switch_time, info.plan_time, info.total_time,
        )
        assert np.array_equal(ip.u, info.u)
    assert np.array_equal(copy.deepcopy(loop).x, loop.x)
    assert copy.copy(info).phase == info.phase
