//! The constants `r`, `q` of (21) and the bound `β ≥ q/r` of Lemma 5 / Theorem 6.
//!
//! - `r = min_{u ∈ ∂U} ‖u‖_R²`. U of (4) is the diamond `2|u1| + b|u2| ≤ d ω_max` with vertices
//!   `(±d ω_max / 2, 0)` and `(0, ±d ω_max / b)`; on each of its four edges the minimum of the
//!   convex quadratic is at the projection of the unconstrained minimizer of the line, clipped to
//!   the segment. This is exact for every SPD `R` (for diagonal `R` it reduces to
//!   `(d ω_max)² / (aᵀ R⁻¹ a)`, `a = (2, b)`).
//! - `q = max_{x ∈ X∩E} ‖x − x*‖_Q²` with `X∩E = C × [x3* − π, x3* + π]`. A convex function
//!   attains its maximum over a polytope at a vertex, so `q` is the maximum over the vertices of
//!   C combined with `x3 − x3* = ±π`.
//! - `q_any_target`: the same maximum taken over all targets with position in C as well (pairs
//!   of vertices of C), the largest `q` any target can have. This is the value Section VI prints
//!   (`q ≈ 33.9739` for its data, while the definition (21) for its target gives `≈ 26.4739`;
//!   see docs/errata.md).

use crate::cost::check_spd;
use crate::error::{check_all_finite, Error, Result};
use crate::model::{Robot, State};
use crate::sets::{InputSet, Workspace, SET_TOL};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::PI;

/// The constants of (21) and the resulting lower bounds on `β` (Lemma 5, Theorem 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constants {
    /// (21): `r = min_{u ∈ ∂U} ‖u‖_R²`.
    pub r: f64,
    /// (21): `q = max_{x ∈ X∩E} ‖x − x*‖_Q²` for the given target.
    pub q: f64,
    /// Lemma 5: `q / r`; Theorem 6 holds for every `β ≥ beta_min`.
    pub beta_min: f64,
    /// `max` of `q` over all targets with position in C (the value printed in Section VI).
    pub q_any_target: f64,
    /// `q_any_target / r`: a `β` that satisfies Theorem 6 for every target in C.
    pub beta_min_any_target: f64,
}

impl Constants {
    /// Whether `β ≥ q/r`, the condition of Lemma 5 and Theorem 6 for this target. `false` for
    /// NaN. (The value decrease (25) may still hold numerically for smaller `β`; Section VI uses
    /// `β = 10` far below the bound.)
    pub fn beta_satisfies_theorem(&self, beta: f64) -> bool {
        beta >= self.beta_min
    }
}

/// `r`, `q`, `β_min = q/r` of (21) and Lemma 5, plus the worst case over all targets in C.
///
/// # Arguments
/// - `robot`: defines U of (4) through `d`, `b`, `ω_max`.
/// - `workspace`: C; X∩E is `C' × [x3* − π, x3* + π]` with `C' = C ⊖ disk`, C shrunk by the
///   robot's footprint radius ([`crate::Workspace::shrink`]; `C' = C` for radius 0), the
///   set the controller works on.
/// - `target`: `x*`; its position must lie in C (up to [`SET_TOL`]).
/// - `q`, `r`: the weights `Q` (3x3) and `R` (2x2) of (5), symmetric positive definite.
///
/// # Errors
/// - [`crate::Error::InvalidArgument`] for non-finite `target`, or `q`/`r` not symmetric
///   positive definite (named `"Q"`, `"R"`).
/// - [`crate::Error::OutsideSet`] if the target position is outside `C'`.
/// - [`crate::Error::InvalidArgument`] named `"radius"` if the footprint does not fit in C.
///
/// # Example
/// ```
/// use nalgebra::{Matrix2, Matrix3};
/// use tmpc::{constants, Robot, State, Workspace};
/// let robot = Robot::new(0.1, 0.1, 5.0).unwrap();
/// let c = Workspace::rectangle(-2.0, 2.0, -2.0, 2.0).unwrap();
/// let q = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, 0.2));
/// let r = Matrix2::from_diagonal(&nalgebra::Vector2::new(1.5, 0.5));
/// let k = constants(&robot, &c, &State::new(1.5, 1.5, 0.0), &q, &r).unwrap();
/// assert!((k.r - 0.0931).abs() < 1e-4);
/// assert!((k.q - 26.4739).abs() < 1e-4);
/// assert!((k.q_any_target - 33.9739).abs() < 1e-4);
/// assert!(!k.beta_satisfies_theorem(10.0));
/// ```
pub fn constants(
    robot: &Robot,
    workspace: &Workspace,
    target: &State,
    q: &Matrix3<f64>,
    r: &Matrix2<f64>,
) -> Result<Constants> {
    check_all_finite("target", target.as_slice())?;
    check_spd("Q", q)?;
    check_spd("R", r)?;
    let p_star = Vector2::new(target[0], target[1]);
    // X of (3) for a robot with a footprint: C ⊖ disk (C itself for radius 0)
    let shrunk = crate::ocp::reference_workspace(robot, workspace)?;
    let workspace = &shrunk;
    workspace.check_point("target", &p_star, SET_TOL)?;

    let r_min = min_on_input_boundary(&InputSet::new(robot), r);

    // (21): q at the vertices of C x {x3* - pi, x3* + pi}
    let qform = |dp: Vector2<f64>, dh: f64| {
        let e = Vector3::new(dp[0], dp[1], dh);
        e.dot(&(q * e))
    };
    let mut q_max = 0.0_f64;
    let mut q_any = 0.0_f64;
    for v in workspace.vertices() {
        for s in [-PI, PI] {
            q_max = q_max.max(qform(v - p_star, s));
            for w in workspace.vertices() {
                q_any = q_any.max(qform(v - w, s));
            }
        }
    }
    // weights near the f64 range overflow the quadratic forms: an error, not a NaN or inf
    if !(q_max.is_finite() && q_any.is_finite()) {
        return Err(Error::InvalidArgument {
            name: "Q",
            reason: format!("too large: q of (21) overflows ({q_max})"),
        });
    }
    if !(r_min.is_finite() && r_min > 0.0 && (q_any / r_min).is_finite()) {
        return Err(Error::InvalidArgument {
            name: "R",
            reason: format!("out of range: r of (21) is {r_min}, q/r is not finite"),
        });
    }
    Ok(Constants {
        r: r_min,
        q: q_max,
        beta_min: q_max / r_min,
        q_any_target: q_any,
        beta_min_any_target: q_any / r_min,
    })
}

/// The factor of [`auto_beta`]: `β = AUTO_BETA_FACTOR · q/r`.
///
/// Theorem 6 covers every `β ≥ q/r`; the 1% margin keeps `β` above the bound when `q`, `r` are
/// recomputed in another order or by another implementation (they agree to rounding, ~1e-15
/// relative), at a cost increase of 1% over the smallest covered value.
pub const AUTO_BETA_FACTOR: f64 = 1.01;

/// `β = 1.01 q/r` ([`AUTO_BETA_FACTOR`]): a terminal weight that Theorem 6 covers (it needs
/// `β ≥ q/r` of (21), Lemma 5), 1% above the smallest such value, for the robot (with its
/// footprint), workspace, target and weights of `spec` (`spec.beta` is ignored).
///
/// # Errors
/// As [`constants`] (target outside `C ⊖ disk`, `Q`/`R` not SPD, a footprint that does not fit).
///
/// # Example
/// ```
/// let spec = tmpc::OcpSpec::paper(1);
/// let beta = tmpc::auto_beta(&spec)?;
/// let k = tmpc::constants(&spec.robot, &spec.workspace, &spec.target, &spec.q, &spec.r)?;
/// assert_eq!(beta, 1.01 * (k.q / k.r));
/// assert!(k.beta_satisfies_theorem(beta));
/// # Ok::<(), tmpc::Error>(())
/// ```
pub fn auto_beta(spec: &crate::ocp::OcpSpec) -> Result<f64> {
    let k = constants(&spec.robot, &spec.workspace, &spec.target, &spec.q, &spec.r)?;
    Ok(AUTO_BETA_FACTOR * k.beta_min)
}

/// (21): `min_{u ∈ ∂U} uᵀ R u`, exactly, edge by edge.
fn min_on_input_boundary(u_set: &InputSet, r: &Matrix2<f64>) -> f64 {
    let l = u_set.limit();
    let b = u_set.track_width();
    // vertices of the diamond 2|u1| + b|u2| = d omega_max, counter-clockwise
    let v = [
        Vector2::new(0.5 * l, 0.0),
        Vector2::new(0.0, l / b),
        Vector2::new(-0.5 * l, 0.0),
        Vector2::new(0.0, -l / b),
    ];
    let mut best = f64::INFINITY;
    for i in 0..4 {
        let a = v[i];
        let e = v[(i + 1) % 4] - a;
        // minimize (a + t e)^T R (a + t e) over t in [0, 1]
        let re = r * e;
        let t = (-a.dot(&re) / e.dot(&re)).clamp(0.0, 1.0);
        let u = a + e * t;
        best = best.min(u.dot(&(r * u)));
    }
    best
}
