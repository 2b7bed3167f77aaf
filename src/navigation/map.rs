//! The map: a room (simple polygon) with convex obstacles strictly inside it.

use crate::error::{check_all_finite, Error, Result};
use crate::sets::{Workspace, MAX_COORDINATE, MAX_SIDES};
use geo::{
    Contains, Coord, Distance, Euclidean, Intersects, LineString, Point, Polygon, Validation,
};
use nalgebra::Vector2;

/// Largest number of obstacles of a [`Map`] (each adds a hole to the free space, and the cover
/// grows with them; a map with more is almost surely a sampled scene that should be simplified).
pub const MAX_OBSTACLES: usize = 64;

/// A room with static obstacles: the room is a simple polygon (not necessarily convex), the
/// obstacles are convex polygons strictly inside it, pairwise disjoint and not touching its
/// walls. The *free space* is the room minus the obstacles (a closed polygon with holes).
///
/// Validated with the [`geo`] crate (simplicity of the room: `Validation`; obstacles inside
/// the room and apart: `Contains`/`Intersects`, which use exact orientation predicates), the
/// convexity of the obstacles with [`Workspace::polygon`].
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// Room vertices, counter-clockwise.
    room: Vec<Vector2<f64>>,
    /// Obstacles as convex polygons.
    obstacles: Vec<Workspace>,
}

/// A `geo` polygon from vertices (closed by geo).
pub(crate) fn to_geo(vertices: &[Vector2<f64>]) -> Polygon<f64> {
    Polygon::new(
        LineString::from(
            vertices
                .iter()
                .map(|v| Coord { x: v[0], y: v[1] })
                .collect::<Vec<_>>(),
        ),
        vec![],
    )
}

/// Twice the signed area of a vertex list (positive: counter-clockwise).
pub(crate) fn signed_area2(v: &[Vector2<f64>]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum()
}

impl Map {
    /// Validate a map.
    ///
    /// # Errors
    /// Naming `room`: fewer than 3 or more than [`MAX_SIDES`] vertices, non-finite
    /// coordinates or coordinates above [`MAX_COORDINATE`] in magnitude, repeated or collinear
    /// consecutive vertices (degenerate), a self-intersecting vertex list or zero area.
    /// Naming `obstacles`: more than [`MAX_OBSTACLES`], an obstacle that is not a valid convex
    /// polygon (see [`Workspace::polygon`]), one not strictly inside the room (outside it,
    /// crossing or touching a wall), or two obstacles that overlap or touch.
    pub fn new(room: &[Vector2<f64>], obstacles: &[Vec<Vector2<f64>>]) -> Result<Self> {
        let bad_room = |reason: String| Error::InvalidArgument {
            name: "room",
            reason,
        };
        let n = room.len();
        if n < 3 {
            return Err(bad_room(format!(
                "a polygon needs at least 3 vertices, got {n}"
            )));
        }
        if n > MAX_SIDES {
            return Err(bad_room(format!(
                "at most {MAX_SIDES} vertices are supported, got {n}"
            )));
        }
        for v in room {
            check_all_finite("room", v.as_slice())?;
            if v.amax() > MAX_COORDINATE {
                return Err(bad_room(format!(
                    "coordinate {:e} exceeds {MAX_COORDINATE:e} m in magnitude",
                    v.amax()
                )));
            }
        }
        let scale = room.iter().map(|v| v.amax()).fold(1.0_f64, f64::max);
        for i in 0..n {
            let (a, b, c) = (room[i], room[(i + 1) % n], room[(i + 2) % n]);
            if (b - a).norm() <= GEOMETRY_REL_TOL * scale {
                return Err(bad_room(format!(
                    "vertices {i} and {} coincide (degenerate polygon)",
                    (i + 1) % n
                )));
            }
            let (e1, e2) = (b - a, c - b);
            let cross = e1[0] * e2[1] - e1[1] * e2[0];
            if cross.abs() <= GEOMETRY_REL_TOL * e1.norm() * e2.norm() {
                return Err(bad_room(format!(
                    "vertices {i}, {}, {} are collinear (degenerate polygon)",
                    (i + 1) % n,
                    (i + 2) % n
                )));
            }
        }
        let g = to_geo(room);
        if let Err(e) = g.check_validation() {
            return Err(bad_room(format!("not a simple polygon: {e}")));
        }
        let mut verts = room.to_vec();
        let a2 = signed_area2(&verts);
        if a2.abs() <= GEOMETRY_REL_TOL * scale * scale {
            return Err(bad_room("the polygon has zero area".into()));
        }
        if a2 < 0.0 {
            verts.reverse();
        }
        let room_geo = to_geo(&verts);
        if obstacles.len() > MAX_OBSTACLES {
            return Err(Error::InvalidArgument {
                name: "obstacles",
                reason: format!(
                    "at most {MAX_OBSTACLES} obstacles are supported, got {}",
                    obstacles.len()
                ),
            });
        }
        let mut obs = Vec::with_capacity(obstacles.len());
        let mut obs_geo: Vec<Polygon<f64>> = Vec::with_capacity(obstacles.len());
        for (i, o) in obstacles.iter().enumerate() {
            let bad = |reason: String| Error::InvalidArgument {
                name: "obstacles",
                reason: format!("obstacle {i}: {reason}"),
            };
            let w = Workspace::polygon(o).map_err(|e| match e {
                Error::InvalidArgument { reason, .. } => bad(reason),
                other => other,
            })?;
            let og = to_geo(w.vertices());
            if og.intersects(room_geo.exterior()) {
                return Err(bad(
                    "crosses or touches a wall of the room (obstacles must lie strictly inside)"
                        .into(),
                ));
            }
            if !room_geo.contains(&og) {
                return Err(bad("lies outside the room".into()));
            }
            for (j, p) in obs_geo.iter().enumerate() {
                if og.intersects(p) {
                    return Err(bad(format!(
                        "overlaps or touches obstacle {j} (obstacles must be disjoint)"
                    )));
                }
            }
            obs_geo.push(og);
            obs.push(w);
        }
        Ok(Self {
            room: verts,
            obstacles: obs,
        })
    }

    /// Room vertices, counter-clockwise.
    pub fn room(&self) -> &[Vector2<f64>] {
        &self.room
    }

    /// The obstacles (convex polygons, vertices counter-clockwise).
    pub fn obstacles(&self) -> &[Workspace] {
        &self.obstacles
    }

    /// Whether `p` lies in the free space (closed: in the room, not in the interior of an
    /// obstacle). Uses `geo` point-in-polygon tests.
    pub fn is_free(&self, p: &Vector2<f64>) -> bool {
        let pt = Point::new(p[0], p[1]);
        let room = to_geo(&self.room);
        (room.contains(&pt) || room.exterior().intersects(&pt))
            && self
                .obstacles
                .iter()
                .all(|o| !to_geo(o.vertices()).contains(&pt))
    }

    /// Clearance of `p`: its Euclidean distance to the nearest wall of the room or obstacle
    /// (`geo`'s `Euclidean` point-to-line-string and point-to-polygon distances), and 0 for a
    /// point outside the free space. A disk of radius `r` centred at `p` lies in the free space
    /// iff `clearance(p) >= r`. Independent of the cells' half-space tests (the dense footprint
    /// checks of the tests and studies use it).
    pub fn clearance(&self, p: &Vector2<f64>) -> f64 {
        if !self.is_free(p) {
            return 0.0;
        }
        let pt = Point::new(p[0], p[1]);
        let room = to_geo(&self.room);
        let mut d: f64 = Euclidean.distance(&pt, room.exterior());
        for o in &self.obstacles {
            d = d.min(Euclidean.distance(&pt, &to_geo(o.vertices())));
        }
        d
    }

    /// The free space as a `geo` polygon with holes (room exterior, obstacle holes).
    pub(crate) fn free_space(&self) -> Polygon<f64> {
        let ext = to_geo(&self.room).exterior().clone();
        let holes = self
            .obstacles
            .iter()
            .map(|o| to_geo(o.vertices()).exterior().clone())
            .collect();
        Polygon::new(ext, holes)
    }
}

/// Relative size below which an edge or a turn of the room counts as degenerate (as for
/// [`Workspace::polygon`]).
const GEOMETRY_REL_TOL: f64 = 1e-12;
