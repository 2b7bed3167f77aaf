//! Constraint sets of the paper: the workspace C and X (3), the input set U (4), the turn-rate
//! set D (11), the heading set E (14), and the auxiliary point g of Lemma 1 (12).
//!
//! Membership tests take an explicit tolerance; [`SET_TOL`] is the default used by the solver
//! and the controller.

use crate::error::{check_all_finite, check_finite, check_positive, Error, Result};
use crate::model::{polar_offset, Input, Profile, Robot, State};
use nalgebra::{Matrix2x5, Matrix5, Vector2};
use std::f64::consts::PI;

/// Default tolerance (in metres for C, in the units of the constraint otherwise) for membership
/// tests of converged solutions: constraint values up to this are accepted as satisfied.
pub const SET_TOL: f64 = 1e-9;

/// Tolerance of the target's position in C (m): half of [`SET_TOL`]. An admissible plan ends in
/// X∩E to [`SET_TOL`] (its last state is checked like every other; a continuation's only to
/// `accept_tolerance`, see [`crate::Controller`]), and the guess (24) ends at x* up to
/// rounding; the other half is left for that rounding, so that guess (24) is always admissible.
pub const TARGET_TOL: f64 = 0.5 * SET_TOL;

/// Largest admissible magnitude of a workspace coordinate (m). Beyond it the geometry tests
/// lose precision (and overflow near 1e154), and position rounding (ulp ~ 1e-10 m at 1e6 m)
/// would approach the controller's absolute feasibility tolerances (1e-7).
pub const MAX_COORDINATE: f64 = 1e6;

/// Largest number of vertices of [`Workspace::polygon`] and of half-spaces of
/// [`Workspace::from_halfspaces`]. Every side adds a constraint row per step and per point of
/// (18) (the QP grows with it); a workspace with more sides is almost surely a sampled curve that
/// should be simplified first.
pub const MAX_SIDES: usize = 256;

/// Relative size below which a polygon edge or turn counts as degenerate.
const GEOMETRY_REL_TOL: f64 = 1e-12;

/// Convex, compact workspace `C ⊂ R^2` in half-space form `{p : a_i . p <= b_i}` with unit
/// normals `a_i` (so constraint values are signed distances), together with its vertices
/// (counter-clockwise).
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    normals: Vec<Vector2<f64>>,
    offsets: Vec<f64>,
    vertices: Vec<Vector2<f64>>,
}

impl Workspace {
    /// Axis-aligned rectangle `[xmin, xmax] x [ymin, ymax]`.
    ///
    /// # Errors
    /// Non-finite bounds, bounds above [`MAX_COORDINATE`] in magnitude, or `xmin >= xmax`,
    /// `ymin >= ymax`.
    ///
    /// # Example
    /// ```
    /// let c = tmpc::Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    /// assert!(c.contains(&nalgebra::Vector2::new(1.5, -2.0), 1e-12));
    /// ```
    pub fn rectangle(xmin: f64, xmax: f64, ymin: f64, ymax: f64) -> Result<Self> {
        for (name, v) in [
            ("xmin", xmin),
            ("xmax", xmax),
            ("ymin", ymin),
            ("ymax", ymax),
        ] {
            check_finite(name, v)?;
            check_coordinate(name, v)?;
        }
        if xmin >= xmax {
            return Err(Error::InvalidArgument {
                name: "xmax",
                reason: format!("must exceed xmin ({xmin}), got {xmax}"),
            });
        }
        if ymin >= ymax {
            return Err(Error::InvalidArgument {
                name: "ymax",
                reason: format!("must exceed ymin ({ymin}), got {ymax}"),
            });
        }
        Self::polygon(&[
            Vector2::new(xmin, ymin),
            Vector2::new(xmax, ymin),
            Vector2::new(xmax, ymax),
            Vector2::new(xmin, ymax),
        ])
    }

    /// Convex polygon from its vertices in order (either orientation).
    ///
    /// # Errors
    /// Fewer than 3 vertices, non-finite coordinates or coordinates above [`MAX_COORDINATE`] in
    /// magnitude, repeated or collinear consecutive vertices (degenerate), a non-convex or
    /// self-intersecting vertex list.
    pub fn polygon(vertices: &[Vector2<f64>]) -> Result<Self> {
        let n = vertices.len();
        if n < 3 {
            return Err(Error::InvalidArgument {
                name: "vertices",
                reason: format!("a polygon needs at least 3 vertices, got {n}"),
            });
        }
        if n > MAX_SIDES {
            return Err(Error::InvalidArgument {
                name: "vertices",
                reason: format!("at most {MAX_SIDES} vertices are supported, got {n}"),
            });
        }
        for v in vertices {
            check_all_finite("vertices", v.as_slice())?;
            for &c in v.iter() {
                check_coordinate("vertices", c)?;
            }
        }
        let scale = vertices
            .iter()
            .map(|v| v.amax())
            .fold(0.0_f64, f64::max)
            .max(1.0);
        // the diagonal of the bounding box: within a factor sqrt(2) of the diameter, in O(n)
        let diam = {
            let (mut lo, mut hi) = (vertices[0], vertices[0]);
            for v in vertices {
                lo = lo.inf(v);
                hi = hi.sup(v);
            }
            (hi - lo).norm()
        };
        if diam <= GEOMETRY_REL_TOL * scale {
            return Err(Error::InvalidArgument {
                name: "vertices",
                reason: "all vertices coincide".into(),
            });
        }
        // turn direction at every vertex must be strictly the same
        let mut sign = 0.0;
        let mut turning = 0.0;
        for i in 0..n {
            let a = vertices[i];
            let b = vertices[(i + 1) % n];
            let c = vertices[(i + 2) % n];
            let e1 = b - a;
            let e2 = c - b;
            if e1.norm() <= GEOMETRY_REL_TOL * diam {
                return Err(Error::InvalidArgument {
                    name: "vertices",
                    reason: format!("vertices {i} and {} coincide (degenerate)", (i + 1) % n),
                });
            }
            let cross = e1[0] * e2[1] - e1[1] * e2[0];
            if cross.abs() <= GEOMETRY_REL_TOL * e1.norm() * e2.norm().max(GEOMETRY_REL_TOL) {
                return Err(Error::InvalidArgument {
                    name: "vertices",
                    reason: format!(
                        "vertices {i}, {}, {} are collinear (degenerate polygon)",
                        (i + 1) % n,
                        (i + 2) % n
                    ),
                });
            }
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                return Err(Error::InvalidArgument {
                    name: "vertices",
                    reason: format!(
                        "polygon is not convex (turn changes sign at vertex {})",
                        (i + 1) % n
                    ),
                });
            }
            turning += f64::atan2(cross, e1.dot(&e2));
        }
        if (turning.abs() - 2.0 * PI).abs() > 1e-6 {
            return Err(Error::InvalidArgument {
                name: "vertices",
                reason: "polygon is self-intersecting (winds more than once)".into(),
            });
        }
        let mut verts: Vec<Vector2<f64>> = vertices.to_vec();
        if sign < 0.0 {
            verts.reverse();
        }
        let mut normals = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        for i in 0..n {
            let e = verts[(i + 1) % n] - verts[i];
            // counter-clockwise: the interior is on the left, outward normal is (e_y, -e_x)
            let a = Vector2::new(e[1], -e[0]).normalize();
            offsets.push(a.dot(&verts[i]));
            normals.push(a);
        }
        Ok(Self {
            normals,
            offsets,
            vertices: verts,
        })
    }

    /// Polygon `{p : a_i . p <= b_i}` from half-spaces (rows of `a` with offsets `b`).
    ///
    /// # Errors
    /// Non-finite data, a zero normal, an empty, unbounded or degenerate (zero-area) set.
    pub fn from_halfspaces(a: &[Vector2<f64>], b: &[f64]) -> Result<Self> {
        if a.len() != b.len() {
            return Err(Error::InvalidArgument {
                name: "b",
                reason: format!("has {} entries but there are {} normals", b.len(), a.len()),
            });
        }
        if a.len() < 3 {
            return Err(Error::InvalidArgument {
                name: "a",
                reason: format!(
                    "a bounded polygon needs at least 3 half-spaces, got {}",
                    a.len()
                ),
            });
        }
        if a.len() > MAX_SIDES {
            return Err(Error::InvalidArgument {
                name: "a",
                reason: format!(
                    "at most {MAX_SIDES} half-spaces are supported, got {}",
                    a.len()
                ),
            });
        }
        check_all_finite("b", b)?;
        let mut normals = Vec::with_capacity(a.len());
        let mut offsets = Vec::with_capacity(a.len());
        for (ai, &bi) in a.iter().zip(b) {
            check_all_finite("a", ai.as_slice())?;
            let nrm = ai.norm();
            if nrm == 0.0 {
                return Err(Error::InvalidArgument {
                    name: "a",
                    reason: "a half-space normal is zero".into(),
                });
            }
            normals.push(ai / nrm);
            offsets.push(bi / nrm);
        }
        // boundedness: the normals must positively span the plane, i.e. every direction has a
        // normal with positive component; equivalently the largest angular gap is < pi.
        let mut angles: Vec<f64> = normals.iter().map(|n| n[1].atan2(n[0])).collect();
        angles.sort_by(f64::total_cmp);
        let mut gap = angles[0] + 2.0 * PI - angles[angles.len() - 1];
        for w in angles.windows(2) {
            gap = gap.max(w[1] - w[0]);
        }
        if gap >= PI - 1e-12 {
            return Err(Error::InvalidArgument {
                name: "a",
                reason: "the half-spaces do not bound a compact set (unbounded workspace)".into(),
            });
        }
        // vertices: pairwise intersections that satisfy all constraints
        let scale = offsets.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        let tol = 1e-10 * scale;
        let mut pts: Vec<Vector2<f64>> = Vec::new();
        for i in 0..normals.len() {
            for j in (i + 1)..normals.len() {
                let (n1, n2) = (normals[i], normals[j]);
                let det = n1[0] * n2[1] - n1[1] * n2[0];
                if det.abs() < 1e-14 {
                    continue;
                }
                let p = Vector2::new(
                    (offsets[i] * n2[1] - n1[1] * offsets[j]) / det,
                    (n1[0] * offsets[j] - offsets[i] * n2[0]) / det,
                );
                if normals
                    .iter()
                    .zip(&offsets)
                    .all(|(n, o)| n.dot(&p) - o <= tol)
                    && !pts.iter().any(|q| (q - p).norm() <= tol)
                {
                    pts.push(p);
                }
            }
        }
        if pts.len() < 3 {
            return Err(Error::InvalidArgument {
                name: "b",
                reason: "the half-spaces describe an empty or degenerate (zero-area) set".into(),
            });
        }
        // order counter-clockwise around the centroid
        let cen = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
        pts.sort_by(|p, q| {
            let ap = (p[1] - cen[1]).atan2(p[0] - cen[0]);
            let aq = (q[1] - cen[1]).atan2(q[0] - cen[0]);
            ap.total_cmp(&aq)
        });
        // the vertices come from `b`: a vertex the polygon rejects (too far out) names `b`
        Self::polygon(&pts).map_err(|e| match e {
            Error::InvalidArgument {
                name: "vertices",
                reason,
            } => Error::InvalidArgument {
                name: "b",
                reason: format!("a vertex of the half-spaces is out of range: {reason}"),
            },
            other => other,
        })
    }

    /// The Minkowski difference `C ⊖ B(distance) = {p : p + B(distance) ⊂ C}` of this convex
    /// polygon C with the closed disk of radius `distance` (m): the positions where a disk of
    /// that radius fits in C. For the half-plane form `a_i . p <= b_i` with unit `a_i`, a disk
    /// around `p` lies in half-plane `i` iff `a_i . p <= b_i - distance`, so
    /// `C ⊖ B = {p : a_i . p <= b_i - distance for all i}`: the same normals with the offsets
    /// moved in, exactly. Sides that this makes redundant (their edge shrinks to nothing) are
    /// removed and the vertices are the intersections of consecutive remaining sides; the result
    /// is again a convex polygon (counter-clockwise), with the normals of C (bit for bit) and
    /// offsets `b_i - distance`. `distance = 0` returns C itself (equal bit for bit).
    ///
    /// A side counts as redundant when the vertex of its two neighbours lies inside it or
    /// beyond it by at most `1e-12 max(1, |coordinates|)` m (relative geometry tolerance):
    /// dropping it enlarges the set by at most that distance.
    ///
    /// # Errors
    /// `distance` not finite or negative, or so large that the result is empty or degenerate (a
    /// segment or a point: `distance` at or above the inradius of C, up to the relative geometry
    /// tolerance 1e-12); all named `"distance"`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector2;
    /// let c = tmpc::Workspace::rectangle(-2.0, 2.0, -1.0, 1.0)?;
    /// let s = c.shrink(0.25)?;
    /// assert_eq!(s.vertices()[0], Vector2::new(-1.75, -0.75));
    /// assert!(c.shrink(1.0).is_err()); // only a segment is left
    /// # Ok::<(), tmpc::Error>(())
    /// ```
    pub fn shrink(&self, distance: f64) -> Result<Self> {
        check_finite("distance", distance)?;
        if distance < 0.0 {
            return Err(Error::InvalidArgument {
                name: "distance",
                reason: format!("must be >= 0 (metres), got {distance}"),
            });
        }
        if distance == 0.0 {
            return Ok(self.clone());
        }
        let too_big = |why: &str| Error::InvalidArgument {
            name: "distance",
            reason: format!(
                "{distance} m leaves no room in the workspace: {why} (the largest disk that \
                 fits has a radius below this)"
            ),
        };
        let n = self.normals.len();
        let offsets: Vec<f64> = self.offsets.iter().map(|b| b - distance).collect();
        let scale = self
            .vertices
            .iter()
            .map(|v| v.amax())
            .fold(1.0_f64, f64::max);
        let drop_tol = GEOMETRY_REL_TOL * scale;
        // The normals of a convex polygon are in strictly increasing angle order, each turn in
        // (0, pi). Remove side j while the corner of its neighbours i, k lies in half-plane j:
        // with n_j = alpha n_i + beta n_k (alpha, beta > 0, which holds when the turn from n_i
        // to n_k is below pi), the wedge of i and k lies in half-plane j, so j is redundant.
        // Every turn stays below pi, so the loop ends with >= 3 sides.
        let mut active: Vec<usize> = (0..n).collect();
        let meet = |i: usize, k: usize| -> Option<Vector2<f64>> {
            let (n1, n2) = (self.normals[i], self.normals[k]);
            let det = n1[0] * n2[1] - n1[1] * n2[0];
            if det <= 0.0 {
                return None; // turn of pi or more: no corner
            }
            Some(Vector2::new(
                (offsets[i] * n2[1] - n1[1] * offsets[k]) / det,
                (n1[0] * offsets[k] - offsets[i] * n2[0]) / det,
            ))
        };
        let mut changed = true;
        while changed && active.len() > 3 {
            changed = false;
            let mut j = 0;
            while j < active.len() && active.len() > 3 {
                let m = active.len();
                let (i, jj, k) = (active[(j + m - 1) % m], active[j], active[(j + 1) % m]);
                match meet(i, k) {
                    Some(p) if self.normals[jj].dot(&p) - offsets[jj] <= drop_tol => {
                        active.remove(j);
                        changed = true;
                    }
                    _ => j += 1,
                }
            }
        }
        // vertex j: the corner of sides active[j - 1] and active[j]; edge j runs from vertex j to
        // vertex j + 1 along side active[j] and must have positive length in its direction
        let m = active.len();
        let mut verts = Vec::with_capacity(m);
        for j in 0..m {
            match meet(active[(j + m - 1) % m], active[j]) {
                Some(p) if p.iter().all(|c| c.is_finite()) => verts.push(p),
                _ => return Err(too_big("the shrunk sides do not close")),
            }
        }
        for j in 0..m {
            let nj = self.normals[active[j]];
            let along = Vector2::new(-nj[1], nj[0]);
            if (verts[(j + 1) % m] - verts[j]).dot(&along) <= drop_tol {
                return Err(too_big("the shrunk set is empty, a segment or a point"));
            }
        }
        // belt and braces: every vertex satisfies every shrunk constraint
        for p in &verts {
            let worst = self
                .normals
                .iter()
                .zip(&offsets)
                .map(|(a, b)| a.dot(p) - b)
                .fold(f64::NEG_INFINITY, f64::max);
            if worst > drop_tol {
                return Err(too_big("the shrunk set is empty"));
            }
        }
        // the degeneracy checks of a polygon (coincident or collinear vertices, zero area)
        Self::polygon(&verts).map_err(|e| match e {
            Error::InvalidArgument { reason, .. } => too_big(&format!("degenerate ({reason})")),
            other => other,
        })?;
        Ok(Self {
            normals: active.iter().map(|&i| self.normals[i]).collect(),
            offsets: active.iter().map(|&i| offsets[i]).collect(),
            vertices: verts,
        })
    }

    /// Outward unit normals `a_i`.
    pub fn normals(&self) -> &[Vector2<f64>] {
        &self.normals
    }
    /// Offsets `b_i` (with unit normals).
    pub fn offsets(&self) -> &[f64] {
        &self.offsets
    }
    /// Vertices, counter-clockwise.
    pub fn vertices(&self) -> &[Vector2<f64>] {
        &self.vertices
    }
    /// Number of half-spaces.
    pub fn len(&self) -> usize {
        self.normals.len()
    }
    /// Always false (a workspace has at least three sides); provided for API symmetry.
    pub fn is_empty(&self) -> bool {
        self.normals.is_empty()
    }

    /// Largest constraint value `max_i (a_i . p - b_i)`: the signed distance outside the nearest
    /// violated edge (negative inside).
    pub fn max_constraint(&self, p: &Vector2<f64>) -> f64 {
        self.normals
            .iter()
            .zip(&self.offsets)
            .map(|(a, b)| a.dot(p) - b)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Violation `max(0, max_i (a_i . p - b_i))`.
    pub fn violation(&self, p: &Vector2<f64>) -> f64 {
        self.max_constraint(p).max(0.0)
    }

    /// `p ∈ C` up to `tol`.
    pub fn contains(&self, p: &Vector2<f64>, tol: f64) -> bool {
        self.max_constraint(p) <= tol
    }

    /// The point of C nearest to `p` (Euclidean projection): `p` itself if it lies in C,
    /// otherwise the nearest point of the boundary (on an edge or at a vertex). The result lies
    /// in C up to rounding (`max_constraint` of a few ulps of the coordinates).
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector2;
    /// let c = tmpc::Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
    /// assert_eq!(c.nearest_point(&Vector2::new(0.5, 2.1)), Vector2::new(0.5, 2.0));
    /// assert_eq!(c.nearest_point(&Vector2::new(3.0, 3.0)), Vector2::new(2.0, 2.0));
    /// ```
    pub fn nearest_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        if self.max_constraint(p) <= 0.0 {
            return *p;
        }
        let n = self.vertices.len();
        let mut best = self.vertices[0];
        let mut best_d = f64::INFINITY;
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            let e = b - a;
            let t = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            // the vertices themselves exactly at the ends of the edge
            let q = if t == 0.0 {
                a
            } else if t == 1.0 {
                b
            } else {
                a + e * t
            };
            let d = (p - q).norm_squared();
            if d < best_d {
                best_d = d;
                best = q;
            }
        }
        best
    }

    /// Check a point for membership, with an error naming the argument.
    pub(crate) fn check_point(&self, name: &'static str, p: &Vector2<f64>, tol: f64) -> Result<()> {
        self.check_point_in(name, p, tol, "the workspace C")
    }

    /// [`Workspace::check_point`] with the set named `set` in the error.
    pub(crate) fn check_point_in(
        &self,
        name: &'static str,
        p: &Vector2<f64>,
        tol: f64,
        set: &'static str,
    ) -> Result<()> {
        let v = self.max_constraint(p);
        if v <= tol {
            Ok(())
        } else {
            Err(Error::OutsideSet {
                name,
                set,
                reason: format!("position ({}, {}) is {v:.3e} outside", p[0], p[1]),
            })
        }
    }
}

/// Reject a coordinate above [`MAX_COORDINATE`] in magnitude.
fn check_coordinate(name: &'static str, v: f64) -> Result<()> {
    if v.abs() <= MAX_COORDINATE {
        Ok(())
    } else {
        Err(Error::InvalidArgument {
            name,
            reason: format!(
                "coordinate {v:e} exceeds {MAX_COORDINATE:e} m in magnitude (the workspace is \
                 too large for the tolerances of tmpc; change the unit of length)"
            ),
        })
    }
}

/// The input set U of (4): `2|u1| + b|u2| <= d omega_max` (wheel-speed limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputSet {
    limit: f64,
    track_width: f64,
}

impl InputSet {
    /// U for a robot.
    pub fn new(robot: &Robot) -> Self {
        Self {
            limit: robot.wheel_diameter() * robot.omega_max(),
            track_width: robot.track_width(),
        }
    }

    /// `d omega_max`, the right-hand side of (4).
    pub fn limit(&self) -> f64 {
        self.limit
    }
    /// Track width `b`.
    pub fn track_width(&self) -> f64 {
        self.track_width
    }

    /// The four half-spaces `s1 2 u1 + s2 b u2 <= d omega_max` (s1, s2 = ±1) describing U.
    pub fn halfspaces(&self) -> [(Vector2<f64>, f64); 4] {
        let b = self.track_width;
        [
            (Vector2::new(2.0, b), self.limit),
            (Vector2::new(2.0, -b), self.limit),
            (Vector2::new(-2.0, b), self.limit),
            (Vector2::new(-2.0, -b), self.limit),
        ]
    }

    /// The values `h_i . u - d omega_max` of the four half-spaces of [`InputSet::halfspaces`]
    /// (`<= 0` inside U): the constraint rows of U in OCP (18).
    #[inline]
    pub fn constraint_values(&self, u: &Input) -> [f64; 4] {
        self.halfspaces()
            .map(|(h, lim)| h[0] * u[0] + h[1] * u[1] - lim)
    }

    /// `(2|u1| + b|u2|) / (d omega_max)`: below 1 inside U, 1 on its boundary.
    pub fn load(&self, u: &Input) -> f64 {
        (2.0 * u[0].abs() + self.track_width * u[1].abs()) / self.limit
    }

    /// `u ∈ U` up to `tol` (in units of `d omega_max`, i.e. m/s).
    pub fn contains(&self, u: &Input, tol: f64) -> bool {
        2.0 * u[0].abs() + self.track_width * u[1].abs() - self.limit <= tol
    }

    /// Violation `max(0, 2|u1| + b|u2| - d omega_max)`.
    pub fn violation(&self, u: &Input) -> f64 {
        (2.0 * u[0].abs() + self.track_width * u[1].abs() - self.limit).max(0.0)
    }

    /// The scaling `alpha` with `alpha u ∈ ∂U` (Lemma 5, Theorem 6); `alpha < 1` iff `u ∉ U`.
    /// Returns `None` for `u = 0`, which no scaling puts on the boundary.
    pub fn boundary_scaling(&self, u: &Input) -> Option<f64> {
        let s = 2.0 * u[0].abs() + self.track_width * u[1].abs();
        if s > 0.0 {
            Some(self.limit / s)
        } else {
            None
        }
    }
}

/// The turn-rate set D of (11): `|u2| <= eta pi / dt`, with `eta ∈ [0.5, 1)` (Lemma 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnRateSet {
    eta: f64,
    dt: f64,
}

impl TurnRateSet {
    /// D for `eta ∈ [0.5, 1)` and `dt > 0`.
    ///
    /// # Errors
    /// `eta` outside `[0.5, 1)` (Lemma 2 needs `eta >= 0.5`; Lemma 1 needs `eta < 1`) or `dt`
    /// not finite and positive.
    pub fn new(eta: f64, dt: f64) -> Result<Self> {
        check_finite("eta", eta)?;
        if !(0.5..1.0).contains(&eta) {
            return Err(Error::InvalidArgument {
                name: "eta",
                reason: format!("must lie in [0.5, 1), got {eta}"),
            });
        }
        check_positive("dt", dt)?;
        Ok(Self { eta, dt })
    }

    /// `eta`.
    pub fn eta(&self) -> f64 {
        self.eta
    }

    /// The sampling period `dt` the set was built for.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The bound `eta pi / dt` on `|u2|`.
    pub fn max_turn_rate(&self) -> f64 {
        self.eta * PI / self.dt
    }

    /// Coefficients of `u2` in the two rows of D: `+u2 <= eta pi/dt`, `-u2 <= eta pi/dt`.
    pub const ROW_SIGNS: [f64; 2] = [1.0, -1.0];

    /// The values of the two rows of D, `(u2 - eta pi/dt, -u2 - eta pi/dt)` (`<= 0` inside D).
    #[inline]
    pub fn constraint_values(&self, u: &Input) -> [f64; 2] {
        let m = self.max_turn_rate();
        [u[1] - m, -u[1] - m]
    }

    /// `u ∈ D` up to `tol` (rad/s).
    pub fn contains(&self, u: &Input, tol: f64) -> bool {
        u[1].abs() - self.max_turn_rate() <= tol
    }

    /// Violation `max(0, |u2| - eta pi / dt)`.
    pub fn violation(&self, u: &Input) -> f64 {
        (u[1].abs() - self.max_turn_rate()).max(0.0)
    }
}

/// The heading set E of (14): `|x3 - x3*| <= pi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingSet {
    center: f64,
}

impl HeadingSet {
    /// E around the target heading `x3*`.
    pub fn new(target_heading: f64) -> Result<Self> {
        check_finite("target heading", target_heading)?;
        Ok(Self {
            center: target_heading,
        })
    }
    /// `x3*`.
    pub fn center(&self) -> f64 {
        self.center
    }
    /// Coefficients of `x3` in the two rows of E: `+(x3 - x3*) <= pi`, `-(x3 - x3*) <= pi`.
    pub const ROW_SIGNS: [f64; 2] = [1.0, -1.0];

    /// The values of the two rows of E, `(x3 - x3* - pi, -(x3 - x3*) - pi)` (`<= 0` inside E).
    #[inline]
    pub fn constraint_values(&self, x: &State) -> [f64; 2] {
        let d = x[2] - self.center;
        [d - PI, -d - PI]
    }

    /// `x ∈ E` up to `tol` (rad).
    pub fn contains(&self, x: &State, tol: f64) -> bool {
        (x[2] - self.center).abs() - PI <= tol
    }
    /// Violation `max(0, |x3 - x3*| - pi)`.
    pub fn violation(&self, x: &State) -> f64 {
        ((x[2] - self.center).abs() - PI).max(0.0)
    }
}

/// (12): the auxiliary point `g(x, u) = (x1, x2) + (dt u1 / 2) tanc(dt u2 / 2) (cos x3, sin x3)`
/// of Lemma 1: the apex of the triangle that contains the arc of one sampling period.
///
/// # Errors
/// Non-finite arguments, `dt <= 0`, or `|dt u2 / 2| >= pi/2` (outside the domain of tanc; every
/// `u ∈ D` is inside it).
///
/// # Example
/// ```
/// use tmpc::{aux_point, Input, State};
/// // straight segment: g is its midpoint
/// let g = aux_point(0.5, &State::new(0.0, 0.0, 0.0), &Input::new(1.0, 0.0)).unwrap();
/// assert!((g[0] - 0.25).abs() < 1e-15 && g[1].abs() < 1e-15);
/// ```
pub fn aux_point(dt: f64, x: &State, u: &Input) -> Result<Vector2<f64>> {
    check_positive("dt", dt)?;
    crate::model::check_state("x", x)?;
    crate::model::check_input("u", u)?;
    if !aux_point_defined(dt, u) {
        return Err(Error::InvalidArgument {
            name: "u",
            reason: format!(
                "|dt u2 / 2| = {} must be < pi/2 for g of (12)",
                (0.5 * dt * u[1]).abs()
            ),
        });
    }
    Ok(aux_point_unchecked(dt, x, u))
}

/// Whether g of (12) is defined at `u`: `|dt u2 / 2| < pi/2`, the domain of tanc (every
/// `u ∈ D` is inside it).
#[inline]
pub(crate) fn aux_point_defined(dt: f64, u: &Input) -> bool {
    (0.5 * dt * u[1]).abs() < 0.5 * PI
}

/// g of (12) without argument checks (hot path; requires `|dt u2/2| < pi/2`).
#[inline]
pub(crate) fn aux_point_unchecked(dt: f64, x: &State, u: &Input) -> Vector2<f64> {
    polar_offset(x, u, 0.5 * dt, 0.5 * dt, 0.0, Profile::Tanc, false).value
}

/// Value, 2x5 Jacobian and the two 5x5 component Hessians of g of (12) with respect to
/// `z = (x1, x2, x3, u1, u2)` (Hessians zero unless `with_hessian`).
///
/// No argument checks (hot path): the caller guarantees finite data and `|dt u2 / 2| < pi/2`
/// (true for every `u ∈ D`); outside that domain the values are meaningless. See
/// [`aux_point`] for the checked version.
pub(crate) fn aux_point_derivatives(
    dt: f64,
    x: &State,
    u: &Input,
    with_hessian: bool,
) -> (Vector2<f64>, Matrix2x5<f64>, [Matrix5<f64>; 2]) {
    let p = polar_offset(x, u, 0.5 * dt, 0.5 * dt, 0.0, Profile::Tanc, with_hessian);
    (p.value, p.jac, p.hess)
}
