//! The cover of the free space by overlapping convex cells, their footprint-shrunk versions and
//! the graph of their overlaps, and the route (cell sequence and waypoints) between two points.
//!
//! # Construction
//! 1. The free space (room minus obstacles, a polygon with holes) is triangulated by `geo`'s
//!    `TriangulateEarcut` (indices into the vertex list, so shared edges are exact).
//! 2. Hertel–Mehlhorn: adjacent triangles are merged across their shared diagonals, longest
//!    first, while the union stays convex. The resulting convex *pieces* partition the free
//!    space (at most four times the minimum number of convex pieces).
//! 3. *Bridges*: for two pieces `P`, `Q` that share an edge `e` on the line `L`, the bridge is
//!    the intersection of the half-planes of `P` and of `Q` except those on `L`. It is convex,
//!    contains the relative interior of `e` in its interior, and lies in `P ∪ Q` (a point of it
//!    on `P`'s side of `L` satisfies every half-plane of `P`, so it is in `P`; likewise for
//!    `Q`), hence in the free space. Likewise for a *chain* of three pieces `P`, `Q`, `R`
//!    (`Q` adjacent to both): the half-planes of all three except those on the two shared
//!    lines. A point of it not in `P` is on `Q`'s side of `P|Q`; not in `R`, on `Q`'s side of
//!    `Q|R`; then it satisfies every half-plane of `Q`. Chains carry the overlap through small
//!    pieces, whose bridges alone may not overlap once shrunk.
//! 4. *Seeded cells* reach around the corners, where the pieces' own sides (the extended
//!    edges of the obstacles) cut the free space needlessly: for a seed point, the
//!    intersection of the half-planes that separate it from every wall segment and every
//!    obstacle at their nearest points (the first step of IRIS-type region inflation). It is
//!    convex and in the free space (see `seeded_halfspaces`). Seeds: the Chebyshev centres of
//!    the pieces, the points at 1/4, 1/2, 3/4 of their shared edges, and two points on the
//!    bisector of every corner that sticks into the free space (every obstacle vertex, the
//!    reflex vertices of the room), at `2r + min_overlap` and twice that; seeds with
//!    clearance `<= r` are skipped. Pieces, bridges, chains and seeded cells are the *cells*.
//! 5. *Footprint*: a disk of radius `r` lies in a convex cell `{p : a_i.p <= b_i}` (unit
//!    normals) iff its centre lies in the *shrunk cell* `{p : a_i.p <= b_i - r}` (the
//!    Minkowski difference `cell ⊖ disk`); redundant sides are dropped (the shrunk cell is
//!    computed as a clipped polygon and stored by its vertices). Cells whose shrunk version has
//!    no interior are dropped.
//! 6. *Overlaps*: two cells are joined when their shrunk cells intersect with depth at least
//!    `min_overlap` (m): the Chebyshev centre of the intersection (the point farthest from its
//!    sides, found by enumerating the vertices of the linear program `max t` s.t.
//!    `a_i.p + t <= b_i`) is the overlap's *waypoint*, and its distance to the sides is the
//!    *depth*: the disk of that radius about the waypoint lies in both shrunk cells.
//!
//! Half-plane intersections of convex polygons are computed in f64 by clipping
//! (Sutherland–Hodgman against one half-plane at a time; rounding of the order of 1e-16 of the
//! map's size, far below [`crate::SET_TOL`]); vertices closer than [`VERTEX_TOL`] (relative to
//! the map's size) to the line through their neighbours are removed, which only shrinks a
//! convex polygon. The Hertel–Mehlhorn merge accepts no right turn at all, so every cell lies
//! in the free space up to that rounding.
//!
//! # Route
//! The route from a start point to the target is the shortest path of the polyline start →
//! waypoint → ... → waypoint → target in which consecutive points lie in a common shrunk cell
//! (so every segment is in that convex cell), by the metric *Euclidean length plus
//! `min_overlap` per leg* (the per-leg term makes the route prefer fewer phases, each of
//! which costs a cold solve, when waypoints coincide): Dijkstra on the graph whose nodes are
//! the start, the target and each overlap's waypoint entered from either side.

use super::map::{signed_area2, Map};
use crate::error::{Error, Result};
use crate::sets::Workspace;
use geo::TriangulateEarcut;
use nalgebra::Vector2;
use std::collections::{BinaryHeap, HashMap};

/// Relative tolerance (times the map's size) of the vertex clean-up: a vertex this close to
/// the line through its neighbours, or to a neighbour, is removed (which only shrinks a convex
/// polygon, by at most this times the map's size).
pub const VERTEX_TOL: f64 = 1e-10;

type V2 = Vector2<f64>;

/// Whether a cell is a convex piece of the partition or a bridge across a shared edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellKind {
    /// A convex piece of the Hertel–Mehlhorn partition (index among the pieces).
    Piece(usize),
    /// The bridge across the shared edge of two pieces (their indices).
    Bridge(usize, usize),
    /// The chain of three pieces `(p, q, r)`, `q` adjacent to both (see the module docs).
    Chain(usize, usize, usize),
    /// A seeded cell (see the module docs).
    Seeded,
}

/// One cell of the cover: a convex polygon in the free space and its shrunk version.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// The convex cell (a subset of the free space).
    pub polygon: Workspace,
    /// `polygon ⊖ disk(radius)`: the positions of the robot's reference point whose footprint
    /// lies in the cell (non-redundant sides).
    pub shrunk: Workspace,
    /// Piece or bridge.
    pub kind: CellKind,
}

/// Two cells whose shrunk cells overlap with depth at least `min_overlap`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overlap {
    /// The two cells (indices into [`Cover::cells`], `a < b`).
    pub cells: (usize, usize),
    /// Chebyshev centre of the intersection of the two shrunk cells.
    pub waypoint: V2,
    /// Its distance to the nearest side of either shrunk cell (m).
    pub depth: f64,
}

/// The cover of a map's free space by overlapping convex cells, for a footprint radius.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover {
    radius: f64,
    min_overlap: f64,
    pieces: usize,
    cells: Vec<Cell>,
    overlaps: Vec<Overlap>,
}

/// The route of a navigation: the cells to follow and the point to reach in each.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Cell of each phase (indices into [`Cover::cells`]).
    pub cells: Vec<usize>,
    /// The goal of each phase: the waypoint in the overlap of its cell and the next one, the
    /// target for the last phase (positions).
    pub goals: Vec<V2>,
    /// The route's metric: length of the polyline start → goals (m) plus `min_overlap` per
    /// leg (one leg per phase).
    pub length: f64,
}

/// Clip a convex polygon (counter-clockwise) by the half-plane `a.p <= b`.
fn clip(poly: &[V2], a: &V2, b: f64) -> Vec<V2> {
    let n = poly.len();
    let mut out = Vec::with_capacity(n + 1);
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let (dp, dq) = (a.dot(&p) - b, a.dot(&q) - b);
        if dp <= 0.0 {
            out.push(p);
        }
        if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
            let t = dp / (dp - dq);
            out.push(p + (q - p) * t);
        }
    }
    out
}

/// Remove vertices within `tol` of a neighbour or of the line through their neighbours (a
/// convex polygon only shrinks). `None` if fewer than 3 vertices remain.
fn clean(poly: Vec<V2>, tol: f64) -> Option<Vec<V2>> {
    let mut v = poly;
    loop {
        let n = v.len();
        if n < 3 {
            return None;
        }
        let mut removed = false;
        for i in 0..n {
            let (u, p, w) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
            let e = w - u;
            let l = e.norm();
            let dist_line = if l > 0.0 {
                ((p - u)[0] * e[1] - (p - u)[1] * e[0]).abs() / l
            } else {
                0.0
            };
            if (p - u).norm() <= tol || dist_line <= tol {
                v.remove(i);
                removed = true;
                break;
            }
        }
        if !removed {
            return Some(v);
        }
    }
}

/// The convex polygon `{p in box : a_i.p <= b_i}` as a [`Workspace`], `None` if it has no
/// interior (after the clean-up with `tol`).
fn halfspace_polygon(bbox: (V2, V2), hs: &[(V2, f64)], tol: f64) -> Option<Workspace> {
    let (lo, hi) = bbox;
    let mut poly = vec![lo, V2::new(hi[0], lo[1]), hi, V2::new(lo[0], hi[1])];
    for (a, b) in hs {
        poly = clip(&poly, a, *b);
        if poly.len() < 3 {
            return None;
        }
    }
    let poly = clean(poly, tol)?;
    if signed_area2(&poly) <= tol * tol {
        return None;
    }
    Workspace::polygon(&poly).ok()
}

/// Half-planes of a workspace as `(unit normal, offset)`.
fn halfspaces(w: &Workspace) -> Vec<(V2, f64)> {
    w.normals()
        .iter()
        .copied()
        .zip(w.offsets().iter().copied())
        .collect()
}

/// Bounding box of some points.
fn bbox(points: &[V2]) -> (V2, V2) {
    let mut lo = points[0];
    let mut hi = points[0];
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

/// Chebyshev centre and radius of `{p : a_i.p <= b_i}` (unit normals, bounded): the LP
/// `max t s.t. a_i.p + t <= b_i` solved by enumerating its vertices (three active rows). `None`
/// for an empty set.
pub(crate) fn chebyshev(hs: &[(V2, f64)]) -> Option<(V2, f64)> {
    let m = hs.len();
    let scale = hs.iter().fold(1.0_f64, |s, (_, b)| s.max(b.abs()));
    let tol = 1e-12 * scale;
    let mut best: Option<(V2, f64)> = None;
    for i in 0..m {
        for j in (i + 1)..m {
            for k in (j + 1)..m {
                // rows (a_x, a_y, 1) . (p, t) = b
                let r = [hs[i], hs[j], hs[k]];
                let mat = nalgebra::Matrix3::new(
                    r[0].0[0], r[0].0[1], 1.0, r[1].0[0], r[1].0[1], 1.0, r[2].0[0], r[2].0[1], 1.0,
                );
                let Some(inv) = mat.try_inverse() else {
                    continue;
                };
                let s = inv * nalgebra::Vector3::new(r[0].1, r[1].1, r[2].1);
                if !s.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let (p, t) = (V2::new(s[0], s[1]), s[2]);
                if best.is_some_and(|(_, bt)| t <= bt) {
                    continue;
                }
                if hs.iter().all(|(a, b)| a.dot(&p) + t <= b + tol) {
                    best = Some((p, t));
                }
            }
        }
    }
    best.filter(|&(_, t)| t >= 0.0)
}

/// 2-D cross product.
fn cross2(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// The nearest point of the segment `a`-`b` to `p`.
fn nearest_on_segment(p: &V2, a: &V2, b: &V2) -> V2 {
    let e = b - a;
    let t = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    a + e * t
}

/// The half-planes of the seeded cell of `seed` (a point of the free space off its boundary):
/// for every wall segment of the room and every obstacle, the half-plane through its point
/// nearest to the seed, normal to the direction from the seed to that point. Their
/// intersection is convex, contains the seed and meets no wall and no obstacle except at
/// those nearest points (each is separated by its half-plane), so it lies in the free space
/// (a convex set that contains a point of the room and does not cross its boundary stays in
/// it). `None` for a seed on a wall or an obstacle.
pub(crate) fn seeded_halfspaces(map: &Map, seed: &V2) -> Option<Vec<(V2, f64)>> {
    let mut hs = Vec::new();
    let mut push = |q: V2| {
        let d = q - seed;
        let l = d.norm();
        if l > 0.0 {
            let n = d / l;
            hs.push((n, n.dot(&q)));
            true
        } else {
            false
        }
    };
    let room = map.room();
    for i in 0..room.len() {
        if !push(nearest_on_segment(
            seed,
            &room[i],
            &room[(i + 1) % room.len()],
        )) {
            return None;
        }
    }
    for o in map.obstacles() {
        let v = o.vertices();
        let q = (0..v.len())
            .map(|i| nearest_on_segment(seed, &v[i], &v[(i + 1) % v.len()]))
            .min_by(|a, b| (a - seed).norm().total_cmp(&(b - seed).norm()))
            .expect("an obstacle has vertices");
        if !push(q) {
            return None;
        }
    }
    Some(hs)
}

impl Cover {
    /// Build the cover of `map` for the footprint `radius` (m, `>= 0`), joining cells whose
    /// shrunk cells overlap with depth at least `min_overlap` (m, `> 0`).
    ///
    /// # Errors
    /// `radius` negative or not finite, `min_overlap` not finite and positive, or a map whose
    /// free space has no cell wide enough for the footprint (naming `radius`).
    pub fn new(map: &Map, radius: f64, min_overlap: f64) -> Result<Self> {
        crate::error::check_finite("radius", radius)?;
        if radius < 0.0 {
            return Err(Error::InvalidArgument {
                name: "radius",
                reason: format!("must be >= 0, got {radius}"),
            });
        }
        crate::error::check_positive("min_overlap", min_overlap)?;
        let all: Vec<V2> = map
            .room()
            .iter()
            .chain(map.obstacles().iter().flat_map(|o| o.vertices().iter()))
            .copied()
            .collect();
        let (lo, hi) = bbox(&all);
        let size = (hi - lo).amax().max(1.0);
        let tol = VERTEX_TOL * size;
        let pieces = hertel_mehlhorn(map, tol)?;
        let mut polys: Vec<(Workspace, CellKind)> = Vec::new();
        let mut piece_ws: Vec<Option<Workspace>> = Vec::new();
        for (k, p) in pieces.iter().enumerate() {
            let w = clean(p.clone(), tol).and_then(|v| Workspace::polygon(&v).ok());
            if let Some(w) = &w {
                polys.push((w.clone(), CellKind::Piece(k)));
            }
            piece_ws.push(w);
        }
        // bridges across the shared edges of pieces
        let mut edge_owner: HashMap<(u64, u64, u64, u64), usize> = HashMap::new();
        let key = |a: &V2, b: &V2| {
            (
                a[0].to_bits(),
                a[1].to_bits(),
                b[0].to_bits(),
                b[1].to_bits(),
            )
        };
        for (k, p) in pieces.iter().enumerate() {
            for i in 0..p.len() {
                edge_owner.insert(key(&p[i], &p[(i + 1) % p.len()]), k);
            }
        }
        // adjacency of the pieces: (neighbour, outward normal and offset of the shared edge)
        let mut adj: Vec<Vec<(usize, V2, f64)>> = vec![Vec::new(); pieces.len()];
        for (k, p) in pieces.iter().enumerate() {
            for i in 0..p.len() {
                let (a, b) = (p[i], p[(i + 1) % p.len()]);
                let Some(&l) = edge_owner.get(&key(&b, &a)) else {
                    continue;
                };
                if l == k || piece_ws[k].is_none() || piece_ws[l].is_none() {
                    continue;
                }
                // outward normal of piece k on the shared edge (counter-clockwise: interior left)
                let e = b - a;
                let n = V2::new(e[1], -e[0]).normalize();
                adj[k].push((l, n, n.dot(&a)));
            }
        }
        // bridges (chains of two pieces) and chains of three pieces through a middle one
        let mut chains: Vec<Vec<usize>> = Vec::new();
        for (k, nb) in adj.iter().enumerate() {
            for (i, &(l, _, _)) in nb.iter().enumerate() {
                if l > k {
                    chains.push(vec![k, l]);
                }
                for &(m, _, _) in &nb[i + 1..] {
                    if m != l {
                        chains.push(vec![l, k, m]);
                    }
                }
            }
        }
        for chain in chains {
            let mut hs: Vec<(V2, f64)> = Vec::new();
            let mut pts: Vec<V2> = Vec::new();
            for (j, &c) in chain.iter().enumerate() {
                let w = piece_ws[c].as_ref().expect("adjacent pieces are valid");
                // the lines of the shared edges with the chain's neighbours are dropped
                let shared: Vec<(V2, f64)> = [j.checked_sub(1), Some(j + 1)]
                    .into_iter()
                    .flatten()
                    .filter_map(|i| chain.get(i))
                    .filter_map(|&d| adj[c].iter().find(|e| e.0 == d).map(|e| (e.1, e.2)))
                    .collect();
                hs.extend(halfspaces(w).into_iter().filter(|(na, nb)| {
                    !shared
                        .iter()
                        .any(|(n, o)| (na - n).norm() <= 1e-9 && (nb - o).abs() <= 10.0 * tol)
                }));
                pts.extend(w.vertices());
            }
            let kind = if chain.len() == 2 {
                CellKind::Bridge(chain[0], chain[1])
            } else {
                CellKind::Chain(chain[0], chain[1], chain[2])
            };
            if let Some(w) = halfspace_polygon(bbox(&pts), &hs, tol) {
                polys.push((w, kind));
            }
        }
        // seeded cells: about seeds in the pieces, on their shared edges and beside the
        // corners of the obstacles and of the room
        let mut seeds: Vec<V2> = Vec::new();
        for w in piece_ws.iter().flatten() {
            if let Some((c, _)) = chebyshev(&halfspaces(w)) {
                seeds.push(c);
            }
        }
        for (k, nb) in adj.iter().enumerate() {
            for &(l, n, off) in nb {
                if l < k {
                    continue;
                }
                // the shared edge: the part of piece k's boundary on the line (n, off)
                let w = piece_ws[k].as_ref().expect("valid");
                let on: Vec<V2> = w
                    .vertices()
                    .iter()
                    .copied()
                    .filter(|v| (n.dot(v) - off).abs() <= 10.0 * tol)
                    .collect();
                if on.len() == 2 {
                    for t in [0.25, 0.5, 0.75] {
                        seeds.push(on[0] + (on[1] - on[0]) * t);
                    }
                }
            }
        }
        let step = 2.0 * radius + min_overlap;
        for (poly, sign) in std::iter::once((map.room(), -1.0))
            .chain(map.obstacles().iter().map(|o| (o.vertices(), 1.0)))
        {
            let n = poly.len();
            for i in 0..n {
                let (a, v, b) = (poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]);
                let out = |e: V2| V2::new(e[1], -e[0]).normalize();
                // outward normals of the two edges at v (polygons counter-clockwise)
                let bis = out(v - a) + out(b - v);
                let turn = cross2(v - a, b - v);
                // corners that stick into the free space: every obstacle vertex, the room's
                // reflex vertices
                if bis.norm() == 0.0 || (sign < 0.0 && turn >= 0.0) {
                    continue;
                }
                let dir = bis.normalize() * sign;
                for d in [step, 2.0 * step] {
                    seeds.push(v + dir * d);
                }
            }
        }
        for seed in seeds {
            if map.clearance(&seed) <= radius {
                continue;
            }
            if let Some(hs) = seeded_halfspaces(map, &seed) {
                if let Some(w) = halfspace_polygon((lo, hi), &hs, tol) {
                    polys.push((w, CellKind::Seeded));
                }
            }
        }
        // shrink by the footprint radius
        let mut cells = Vec::new();
        for (w, kind) in polys {
            let hs: Vec<(V2, f64)> = halfspaces(&w)
                .into_iter()
                .map(|(a, b)| (a, b - radius))
                .collect();
            if let Some(s) = halfspace_polygon(bbox(w.vertices()), &hs, tol) {
                cells.push(Cell {
                    polygon: w,
                    shrunk: s,
                    kind,
                });
            }
        }
        if cells.is_empty() {
            return Err(Error::InvalidArgument {
                name: "radius",
                reason: format!(
                    "no cell of the free space is wide enough for a footprint of radius {radius}"
                ),
            });
        }
        // overlaps of the shrunk cells
        let mut overlaps = Vec::new();
        for a in 0..cells.len() {
            for b in (a + 1)..cells.len() {
                let (sa, sb) = (&cells[a].shrunk, &cells[b].shrunk);
                let (la, ha) = bbox(sa.vertices());
                let (lb, hb) = bbox(sb.vertices());
                if la[0] > hb[0] || lb[0] > ha[0] || la[1] > hb[1] || lb[1] > ha[1] {
                    continue;
                }
                let mut poly = sa.vertices().to_vec();
                for (n, o) in halfspaces(sb) {
                    poly = clip(&poly, &n, o);
                    if poly.len() < 3 {
                        break;
                    }
                }
                if poly.len() < 3 {
                    continue;
                }
                // the Chebyshev centre of the intersection, from its own (non-redundant) sides
                let Some(inter) = clean(poly, tol).and_then(|v| Workspace::polygon(&v).ok()) else {
                    continue;
                };
                if let Some((w, depth)) = chebyshev(&halfspaces(&inter)) {
                    if depth >= min_overlap {
                        overlaps.push(Overlap {
                            cells: (a, b),
                            waypoint: w,
                            depth,
                        });
                    }
                }
            }
        }
        Ok(Self {
            radius,
            min_overlap,
            pieces: pieces.len(),
            cells,
            overlaps,
        })
    }

    /// The footprint radius the cells are shrunk by (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }
    /// The smallest overlap depth that joins two cells (m).
    pub fn min_overlap(&self) -> f64 {
        self.min_overlap
    }
    /// Number of convex pieces of the Hertel–Mehlhorn partition (before dropping those too
    /// narrow for the footprint).
    pub fn pieces(&self) -> usize {
        self.pieces
    }
    /// The cells (pieces and bridges whose shrunk cell has an interior).
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }
    /// The overlaps (graph edges).
    pub fn overlaps(&self) -> &[Overlap] {
        &self.overlaps
    }

    /// Cells whose shrunk cell contains `p` (to `tol`).
    pub fn cells_containing(&self, p: &V2, tol: f64) -> Vec<usize> {
        (0..self.cells.len())
            .filter(|&c| self.cells[c].shrunk.contains(p, tol))
            .collect()
    }

    /// The shortest route from `start` to `target` (see the module docs).
    ///
    /// # Errors
    /// `start` (naming `start_name`) or `target` in no shrunk cell ([`Error::OutsideSet`]), or
    /// no route between them ([`Error::OutsideSet`] naming `start_name`: the target cannot be
    /// reached from there).
    pub fn route(&self, start_name: &'static str, start: &V2, target: &V2) -> Result<Route> {
        let starts = self.cells_containing(start, 0.0);
        if starts.is_empty() {
            return Err(Error::OutsideSet {
                name: start_name,
                set: "the shrunk cells of the cover",
                reason: format!(
                    "position ({}, {}) lies in no cell (too close to a wall or an obstacle for \
                     the footprint radius {}, or outside the room)",
                    start[0], start[1], self.radius
                ),
            });
        }
        let goals = self.cells_containing(target, 0.0);
        if goals.is_empty() {
            return Err(Error::OutsideSet {
                name: "target",
                set: "the shrunk cells of the cover",
                reason: format!(
                    "position ({}, {}) lies in no cell (too close to a wall or an obstacle for \
                     the footprint radius {})",
                    target[0], target[1], self.radius
                ),
            });
        }
        // nodes: 0 start, 1 target, 2 + 2k + s: overlap k entered into cell (s == 0 ? b : a)
        let no = self.overlaps.len();
        let nn = 2 + 2 * no;
        let entered = |node: usize| {
            let (k, s) = ((node - 2) / 2, (node - 2) % 2);
            let (a, b) = self.overlaps[k].cells;
            if s == 0 {
                (a, b)
            } else {
                (b, a)
            }
        };
        let pos = |node: usize| match node {
            0 => *start,
            1 => *target,
            _ => self.overlaps[(node - 2) / 2].waypoint,
        };
        // cells from which a node can be reached (its "from" cell), per cell
        let mut leaving: Vec<Vec<usize>> = vec![Vec::new(); self.cells.len()];
        for node in 2..nn {
            leaving[entered(node).0].push(node);
        }
        let mut dist = vec![f64::INFINITY; nn];
        let mut prev: Vec<Option<(usize, usize)>> = vec![None; nn]; // (node, cell of the leg)
        let mut heap = BinaryHeap::new();
        dist[0] = 0.0;
        heap.push(HeapItem(0.0, 0));
        while let Some(HeapItem(d, u)) = heap.pop() {
            if d > dist[u] || u == 1 {
                if u == 1 {
                    break;
                }
                continue;
            }
            let here: Vec<usize> = if u == 0 {
                starts.clone()
            } else {
                vec![entered(u).1]
            };
            for c in here {
                let mut next: Vec<usize> = leaving[c].clone();
                if goals.contains(&c) {
                    next.push(1);
                }
                for v in next {
                    let nd = d + (pos(v) - pos(u)).norm() + self.min_overlap;
                    if nd < dist[v] {
                        dist[v] = nd;
                        prev[v] = Some((u, c));
                        heap.push(HeapItem(nd, v));
                    }
                }
            }
        }
        if !dist[1].is_finite() {
            return Err(Error::OutsideSet {
                name: start_name,
                set: "the cells connected to the target",
                reason: format!(
                    "the target cannot be reached from ({}, {}): no chain of overlapping cells \
                     joins them for the footprint radius {}",
                    start[0], start[1], self.radius
                ),
            });
        }
        let mut cells = Vec::new();
        let mut goals_out = Vec::new();
        let mut node = 1;
        while let Some((u, c)) = prev[node] {
            cells.push(c);
            goals_out.push(pos(node));
            node = u;
        }
        cells.reverse();
        goals_out.reverse();
        Ok(Route {
            cells,
            goals: goals_out,
            length: dist[1],
        })
    }
}

/// Max-heap item ordered by smallest distance.
#[derive(PartialEq)]
struct HeapItem(f64, usize);
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Triangulate the free space (earcut) and merge the triangles into convex pieces
/// (Hertel–Mehlhorn); pieces as counter-clockwise vertex lists.
fn hertel_mehlhorn(map: &Map, tol: f64) -> Result<Vec<Vec<V2>>> {
    let raw = map.free_space().earcut_triangles_raw();
    let verts: Vec<V2> = raw.vertices.iter().map(|c| V2::new(c[0], c[1])).collect();
    let mut pieces: Vec<Option<Vec<usize>>> = Vec::new();
    for t in raw.triangle_indices.chunks(3) {
        let mut tri = vec![t[0], t[1], t[2]];
        let p: Vec<V2> = tri.iter().map(|&i| verts[i]).collect();
        let a2 = signed_area2(&p);
        if a2.abs() <= tol * tol {
            continue;
        }
        if a2 < 0.0 {
            tri.reverse();
        }
        pieces.push(Some(tri));
    }
    if pieces.is_empty() {
        return Err(Error::InvalidArgument {
            name: "room",
            reason: "the free space could not be triangulated".into(),
        });
    }
    // diagonals: edges shared by two pieces, longest first
    let mut owner: HashMap<(usize, usize), usize> = HashMap::new();
    for (k, p) in pieces.iter().enumerate() {
        let p = p.as_ref().expect("fresh");
        for i in 0..3 {
            owner.insert((p[i], p[(i + 1) % 3]), k);
        }
    }
    let mut diagonals: Vec<(usize, usize)> = owner
        .keys()
        .filter(|&&(i, j)| i < j && owner.contains_key(&(j, i)))
        .copied()
        .collect();
    diagonals.sort_by(|a, b| {
        let la = (verts[a.0] - verts[a.1]).norm();
        let lb = (verts[b.0] - verts[b.1]).norm();
        lb.total_cmp(&la).then(a.cmp(b))
    });
    for (i, j) in diagonals {
        let (Some(&ka), Some(&kb)) = (owner.get(&(i, j)), owner.get(&(j, i))) else {
            continue;
        };
        if ka == kb {
            continue;
        }
        let a = pieces[ka].as_ref().expect("live piece");
        let b = pieces[kb].as_ref().expect("live piece");
        // a has i -> j, b has j -> i: merged = a from j around to i, then b after i up to j
        let ia = a.iter().position(|&v| v == j).expect("edge in piece");
        let mut merged: Vec<usize> = (0..a.len()).map(|s| a[(ia + s) % a.len()]).collect();
        let ib = b.iter().position(|&v| v == i).expect("edge in piece");
        merged.extend((1..b.len() - 1).map(|s| b[(ib + s) % b.len()]));
        let pts: Vec<V2> = merged.iter().map(|&v| verts[v]).collect();
        if !is_convex(&pts) {
            continue;
        }
        for s in 0..merged.len() {
            owner.insert((merged[s], merged[(s + 1) % merged.len()]), ka);
        }
        owner.remove(&(i, j));
        owner.remove(&(j, i));
        pieces[ka] = Some(merged);
        pieces[kb] = None;
    }
    Ok(pieces
        .into_iter()
        .flatten()
        .map(|p| p.iter().map(|&v| verts[v]).collect())
        .collect())
}

/// Whether a counter-clockwise vertex list is convex: no turn to the right (straight turns,
/// `cross == 0`, allowed; the clean-up removes them, which for a convex polygon only shrinks
/// it, so a piece never reaches beyond the free space).
fn is_convex(p: &[V2]) -> bool {
    let n = p.len();
    (0..n).all(|i| {
        let (a, b, c) = (p[i], p[(i + 1) % n], p[(i + 2) % n]);
        let (e1, e2) = (b - a, c - b);
        e1[0] * e2[1] - e1[1] * e2[0] >= 0.0
    })
}
