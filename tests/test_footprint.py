"""The robot's footprint and ``beta="auto"`` in Python: ``Workspace.shrink`` against brute force,
closed loops whose footprint disk is checked densely against C by this file's own geometry, and
``beta="auto"`` against an independent computation of q / r of (21)."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import tmpc

PENTAGON = [(-3.0, -1.0), (1.0, -1.0), (1.5, 0.8), (0.0, 2.0), (-3.0, 1.5)]
Q5 = np.diag([1.0, 2.0, 0.3])
R5 = np.diag([1.0, 0.2])


def robot(radius: float = 0.0) -> tmpc.Robot:
    return tmpc.Robot(wheel_diameter=0.15, track_width=0.3, omega_max=8.0, radius=radius)


def controller(radius: float, target: tuple[float, float, float], **kw: object) -> tmpc.Controller:
    args: dict[str, object] = {"dt": 0.3, "horizon": 3, "eta": 0.6, "Q": Q5, "R": R5, "beta": 20.0}
    args.update(kw)
    return tmpc.Controller(robot(radius), tmpc.Workspace.polygon(PENTAGON), target, **args)  # type: ignore[arg-type]


def clearance(vertices: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed distance of the points ``p`` (m, 2) to the boundary of the convex polygon with
    counter-clockwise ``vertices``: positive inside, from point-to-segment distances."""
    p = np.atleast_2d(p)
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    e = b - a  # (n, 2)
    w = p[:, None, :] - a[None, :, :]  # (m, n, 2)
    t = np.clip((w * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
    d = np.linalg.norm(w - t[..., None] * e[None], axis=-1).min(axis=1)
    cross = e[None, :, 0] * w[..., 1] - e[None, :, 1] * w[..., 0]
    inside = (cross >= 0.0).all(axis=1)
    return np.where(inside, d, -d)


def test_robot_radius_is_kept_by_pickle_and_copy() -> None:
    r = robot(0.25)
    assert r.radius == 0.25 and robot().radius == 0.0
    assert "radius=0.25" in repr(r)
    for c in (pickle.loads(pickle.dumps(r)), copy.copy(r), copy.deepcopy(r)):
        assert c.radius == 0.25 and c.track_width == 0.3
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(tmpc.TmpcError, match="`radius`"):
            robot(bad)


def test_shrink_matches_sampled_circles() -> None:
    rng = np.random.default_rng(5)
    ws = tmpc.Workspace.polygon(PENTAGON)
    v = ws.vertices
    angles = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    circle = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    checked = 0
    for r in (0.05, 0.3, 0.8, 1.2):
        s = ws.shrink(r)
        margin = r * (1.0 - np.cos(np.pi / 720)) + 1e-9
        pts = rng.uniform([-3.2, -1.2], [1.7, 2.2], size=(400, 2))
        m = (pts @ s.normals.T - s.offsets).max(axis=1)
        for p, mi in zip(pts, m):
            if abs(mi) <= 2 * margin:
                continue
            fits = bool(clearance(v, p)[0] >= 0.0) and bool(
                (clearance(v, p + r * circle) >= 0.0).all()
            )
            assert fits == (mi < 0.0), (r, p)
            assert s.contains(p, tol=0.0) == fits
            checked += 1
        # vertices of C ⊖ disk are at distance r from the boundary of C
        assert np.allclose(clearance(v, s.vertices), r, atol=1e-12)
        # same normals (a subset, bit for bit), offsets moved in by r
        for a, b in zip(s.normals, s.offsets):
            i = int(np.flatnonzero((ws.normals == a).all(axis=1))[0])
            assert b == ws.offsets[i] - r
    assert checked > 1200


def test_shrink_errors_and_pickling() -> None:
    box = tmpc.Workspace.box(xmin=-2.0, xmax=3.0, ymin=-1.0, ymax=1.0)
    s = box.shrink(0.5)
    np.testing.assert_array_equal(s.vertices, [[-1.5, -0.5], [2.5, -0.5], [2.5, 0.5], [-1.5, 0.5]])
    for c in (pickle.loads(pickle.dumps(s)), copy.copy(s), copy.deepcopy(s)):
        np.testing.assert_array_equal(c.vertices, s.vertices)
        np.testing.assert_array_equal(c.normals, s.normals)
        np.testing.assert_array_equal(c.offsets, s.offsets)
    s2 = s.shrink(0.25)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(s2)).offsets, s2.offsets)
    np.testing.assert_array_equal(box.shrink(0.0).vertices, box.vertices)
    for bad in (-0.1, math.nan, math.inf, 1.0, 7.0):
        with pytest.raises(tmpc.TmpcError, match="`distance`"):
            box.shrink(bad)


def test_controller_works_on_the_shrunk_set() -> None:
    ws = tmpc.Workspace.polygon(PENTAGON)
    ctrl = controller(0.25, (0.5, 0.5, np.pi / 4))
    np.testing.assert_array_equal(ctrl.workspace.vertices, ws.vertices)
    ref = ctrl.reference_workspace
    np.testing.assert_array_equal(ref.offsets, ws.shrink(0.25).offsets)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(ref)).vertices, ref.vertices)
    assert controller(0.0, (0.5, 0.5, 0.0)).reference_workspace.offsets.tolist() == ws.offsets.tolist()
    c2 = pickle.loads(pickle.dumps(ctrl))
    assert c2.robot.radius == 0.25
    np.testing.assert_array_equal(c2.reference_workspace.vertices, ref.vertices)
    # the start's disk leaves C; the point robot accepts the same state
    with pytest.raises(tmpc.TmpcError, match="`x`"):
        ctrl.step([-2.9, 0.0, 0.0])
    controller(0.0, (0.5, 0.5, 0.0)).step([-2.9, 0.0, 0.0])
    with pytest.raises(tmpc.TmpcError, match="`target`"):
        controller(0.25, (-2.9, 0.0, 0.0))
    with pytest.raises(tmpc.TmpcError, match="`radius`"):
        controller(1.6, (-1.0, 0.5, 0.0))


def dense_disk_reach(cl: tmpc.ClosedLoop, vertices: np.ndarray, radius: float, dt: float) -> float:
    """Largest reach of the disk out of C, 200 samples per step of the exact arc (xi of (6))."""
    worst = -np.inf
    for x, u in zip(cl.x[:-1], cl.u):
        pts = np.array([tmpc.xi(t, x, u)[:2] for t in np.linspace(0.0, dt, 201)])
        worst = max(worst, float((radius - clearance(vertices, pts)).max()))
    return worst


def test_closed_loops_keep_the_disk_in_c() -> None:
    radius = 0.25
    ws = tmpc.Workspace.polygon(PENTAGON)
    sv = ws.shrink(radius).vertices
    edge = (sv[-1] + sv[0]) / 2  # on the shrunk edge x1 = -3 + r: the disk touches x1 = -3
    assert abs(edge[0] + 3.0 - radius) <= 1e-12
    targets = [(edge[0], edge[1], 0.5), (sv[1][0], sv[1][1], 1.0)]  # an edge and a vertex case
    for target in targets:
        ctrl = controller(radius, target)
        for x0 in ([0.0, -1.0 + radius, -np.pi / 2], [0.9, 0.6, 2.0]):
            cl = tmpc.simulate(ctrl, x0, steps=60)
            reach = dense_disk_reach(cl, ws.vertices, radius, 0.3)
            assert reach <= 1e-8, (target, x0, reach)
            assert cl.max_violation <= 1e-8
            assert np.abs(cl.x[-1] - target).max() <= 1e-3
            # the disk at the target touches C
            assert abs(clearance(ws.vertices, cl.x[-1][:2])[0] - radius) <= 1e-6
    # the point robot parked on the edge: its own check passes, a 0.25 m disk would not
    cl0 = tmpc.simulate(controller(0.0, (-3.0, 0.0, 0.0)), [0.5, 0.5, 0.0], steps=40)
    assert cl0.max_violation <= 1e-8
    assert dense_disk_reach(cl0, ws.vertices, radius, 0.3) >= 0.24


def independent_q_over_r(
    rob: tmpc.Robot, vertices: np.ndarray, target: np.ndarray, q: np.ndarray, r: np.ndarray
) -> float:
    """q / r of (21): r by dense sampling of the boundary of U, q over the polygon's vertices
    with heading errors +-pi (a convex function's maximum over a polytope), both in NumPy."""
    lim = rob.wheel_diameter * rob.omega_max
    corners = np.array([[lim / 2, 0.0], [0.0, lim / rob.track_width], [-lim / 2, 0.0],
                        [0.0, -lim / rob.track_width]])  # fmt: skip
    t = np.linspace(0.0, 1.0, 400_001)[:, None]
    us = np.concatenate([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
    assert np.allclose(np.abs(2 * us[:, 0]) + rob.track_width * np.abs(us[:, 1]), lim)
    r_min = float(np.einsum("ij,jk,ik->i", us, r, us).min())
    errs = np.array([[*(v - target[:2]), s] for v in vertices for s in (-np.pi, np.pi)])
    q_max = float(np.einsum("ij,jk,ik->i", errs, q, errs).max())
    return q_max / r_min


@pytest.mark.parametrize("radius", [0.0, 0.3])
def test_beta_auto_is_just_above_q_over_r(radius: float) -> None:
    target = np.array([0.5, 0.5, np.pi / 4])
    ctrl = controller(radius, tuple(target), beta="auto")  # type: ignore[arg-type]
    ws = tmpc.Workspace.polygon(PENTAGON)
    verts = ws.shrink(radius).vertices if radius > 0 else ws.vertices
    qr = independent_q_over_r(robot(radius), verts, target, Q5, R5)
    assert ctrl.beta == pytest.approx(1.01 * qr, rel=1e-8)
    k = ctrl.constants()
    assert k["beta_satisfies_theorem"] is True
    assert k["beta_min"] == pytest.approx(qr, rel=1e-8)
    # 0.99 q / r is not covered
    below = controller(radius, tuple(target), beta=0.99 * qr)  # type: ignore[arg-type]
    assert below.constants()["beta_satisfies_theorem"] is False
    # pickling keeps the computed beta
    assert pickle.loads(pickle.dumps(ctrl)).beta == ctrl.beta
    # the footprint shrinks X, so q and with it the automatic beta
    if radius > 0:
        assert ctrl.beta < controller(0.0, tuple(target), beta="auto").beta  # type: ignore[arg-type]
    with pytest.raises(tmpc.TmpcError, match="`beta`"):
        controller(radius, tuple(target), beta="autom")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="beta"):
        controller(radius, tuple(target), beta=None)  # type: ignore[arg-type]
