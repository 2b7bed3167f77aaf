//! The robot and the exact zero-order-hold discretization of the unicycle (1), eqs. (2), (6), (7).
//!
//! Variables of one step are ordered `z = (x1, x2, x3, u1, u2)`; Jacobians are 3x5 (or split into
//! the 3x3 state part and the 3x2 input part) and Hessians are 5x5.
//!
//! The closed form (6) divides by `u2`; we use the equivalent form (see docs/errata.md)
//! `xi(t) = x + (t u1 sinc(t u2/2) cos(x3 + t u2/2), t u1 sinc(t u2/2) sin(x3 + t u2/2), t u2)`,
//! which is exact for every `u2` including 0 (limit (7)), and evaluate `sinc` by its Taylor series
//! near 0 so that values and derivatives stay exact and smooth there.

use crate::error::{check_all_finite, check_positive, Error, Result};
use nalgebra::{Matrix2x5, Matrix3, Matrix3x2, Matrix3x5, Matrix5, Vector2, Vector3, Vector5};

/// Robot state `x = (x1, x2, x3)`: position in the plane and heading (rad).
pub type State = Vector3<f64>;
/// Robot input `u = (u1, u2)`: forward speed (m/s) and turn rate (rad/s).
pub type Input = Vector2<f64>;

/// Below this |argument|, `sinc` and its derivatives are evaluated by their Taylor series
/// (truncation error < 1e-19 there); above it, by the closed forms, whose cancellation error
/// is then below 1e-14 relative.
const SINC_SERIES_BELOW: f64 = 0.5;

/// Differential-drive robot: wheel diameter `d` (m), track width `b` (m) and wheel-speed limit
/// `omega_max` (rad/s), as in (2) and (4), and a footprint radius (m).
///
/// The state `x = (x1, x2, x3)` is the pose of the *reference point*, the midpoint of the wheel
/// axle: `x1`, `x2` in metres, the heading `x3` in radians from the x1 axis, counter-clockwise.
/// The input `u = (u1, u2)` is the forward speed of the reference point (m/s) and the turn rate
/// (rad/s); the wheel speeds (2) are in rad/s.
///
/// **Footprint.** [`Robot::with_radius`] gives the robot a body: the closed disk of that radius
/// around the reference point, which must stay inside the workspace C at the samples and
/// between them. For a convex C, the disk lies in C exactly when its centre lies in the
/// Minkowski difference `C ⊖ disk` ([`crate::Workspace::shrink`]): C is the intersection of
/// the half-planes `a_i . p <= b_i` (unit `a_i`), and a disk of radius `rho` around `p` lies in
/// one of them iff `a_i . p + rho <= b_i`. So OCP (18) constrains the reference point to the
/// convex polygon `C ⊖ disk` instead of C, and everything the paper proves for a convex
/// polygonal C (Lemma 1's triangle through g of (12) is contained in any convex set holding its
/// three corners, Lemma 2, Theorem 6) holds for `C ⊖ disk`, hence for the disk in C. Radius 0
/// (the default of [`Robot::new`]) is the paper's point robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    wheel_diameter: f64,
    track_width: f64,
    omega_max: f64,
    radius: f64,
}

/// Smallest top speed (m/s) and top turn rate (rad/s) of a [`Robot`].
pub const MIN_ROBOT_RATE: f64 = 1e-9;
/// Largest top speed (m/s) and top turn rate (rad/s) of a [`Robot`].
pub const MAX_ROBOT_RATE: f64 = 1e9;

impl Robot {
    /// Create a robot.
    ///
    /// # Errors
    /// Any argument that is not finite and strictly positive, or a robot whose top speed
    /// `d omega_max / 2` (m/s) or top turn rate `d omega_max / b` (rad/s) lies outside
    /// [`MIN_ROBOT_RATE`, `MAX_ROBOT_RATE`] (named `"wheel_diameter, omega_max"` or
    /// `"track_width"`): the constants (21) and the costs would underflow or overflow.
    ///
    /// # Example
    /// ```
    /// let robot = tmpc::Robot::new(0.1, 0.1, 5.0).unwrap();
    /// let w = robot.wheel_speeds(&tmpc::Input::new(0.1, 0.0));
    /// assert!((w[0] - 2.0).abs() < 1e-15 && (w[1] - 2.0).abs() < 1e-15);
    /// ```
    pub fn new(wheel_diameter: f64, track_width: f64, omega_max: f64) -> Result<Self> {
        check_positive("wheel_diameter", wheel_diameter)?;
        check_positive("track_width", track_width)?;
        check_positive("omega_max", omega_max)?;
        let rates = MIN_ROBOT_RATE..=MAX_ROBOT_RATE;
        let speed = 0.5 * wheel_diameter * omega_max;
        if !rates.contains(&speed) {
            return Err(Error::InvalidArgument {
                name: "wheel_diameter, omega_max",
                reason: format!(
                    "the top speed d omega_max / 2 = {speed:e} m/s lies outside \
                     [{MIN_ROBOT_RATE:e}, {MAX_ROBOT_RATE:e}] (change the units)"
                ),
            });
        }
        let turn = wheel_diameter * omega_max / track_width;
        if !rates.contains(&turn) {
            return Err(Error::InvalidArgument {
                name: "track_width",
                reason: format!(
                    "the top turn rate d omega_max / b = {turn:e} rad/s lies outside \
                     [{MIN_ROBOT_RATE:e}, {MAX_ROBOT_RATE:e}]"
                ),
            });
        }
        Ok(Self {
            wheel_diameter,
            track_width,
            omega_max,
            radius: 0.0,
        })
    }

    /// The same robot with footprint radius `radius` (m): a disk around the reference point
    /// (the midpoint of the wheel axle) that must stay inside the workspace C (see [`Robot`]).
    ///
    /// # Errors
    /// `radius` not finite or negative (named `"radius"`). A radius that leaves no room in a
    /// given workspace is rejected where the workspace is known ([`crate::Ocp::new`]).
    ///
    /// # Example
    /// ```
    /// let robot = tmpc::Robot::new(0.15, 0.3, 8.0)?.with_radius(0.25)?;
    /// assert_eq!(robot.radius(), 0.25);
    /// # Ok::<(), tmpc::Error>(())
    /// ```
    pub fn with_radius(self, radius: f64) -> Result<Self> {
        crate::error::check_finite("radius", radius)?;
        if radius < 0.0 {
            return Err(Error::InvalidArgument {
                name: "radius",
                reason: format!("must be >= 0 (metres), got {radius}"),
            });
        }
        // -0.0 is stored as 0.0
        let radius = if radius == 0.0 { 0.0 } else { radius };
        Ok(Self { radius, ..self })
    }

    /// Footprint radius (m): the disk of this radius around the reference point must stay in
    /// C (0 for [`Robot::new`]).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Wheel diameter `d` (m).
    pub fn wheel_diameter(&self) -> f64 {
        self.wheel_diameter
    }
    /// Track width `b` (m).
    pub fn track_width(&self) -> f64 {
        self.track_width
    }
    /// Wheel angular speed limit `omega_max` (rad/s).
    pub fn omega_max(&self) -> f64 {
        self.omega_max
    }

    /// (2): wheel angular speeds `(omega_1, omega_2)` (left, right) of the input `u`.
    pub fn wheel_speeds(&self, u: &Input) -> Vector2<f64> {
        let (d, b) = (self.wheel_diameter, self.track_width);
        Vector2::new((2.0 * u[0] - b * u[1]) / d, (2.0 * u[0] + b * u[1]) / d)
    }

    /// Inverse of (2): the input `u` that produces the wheel speeds `omega = (omega_1, omega_2)`.
    pub fn input_from_wheel_speeds(&self, omega: &Vector2<f64>) -> Input {
        let (d, b) = (self.wheel_diameter, self.track_width);
        Input::new(
            d * (omega[0] + omega[1]) / 4.0,
            d * (omega[1] - omega[0]) / (2.0 * b),
        )
    }
}

/// `sinc(a) = sin(a)/a` (1 at 0) and its first two derivatives.
pub(crate) fn sinc_d2(a: f64) -> (f64, f64, f64) {
    if a.abs() < SINC_SERIES_BELOW {
        // sinc(a) = sum_k c_k a^(2k) with c_k = (-1)^k / (2k+1)!, differentiated term by term.
        let a2 = a * a;
        let (mut s, mut s1, mut s2) = (1.0, 0.0, 0.0);
        let mut c = 1.0; // c_k
        let mut p = 1.0; // a^(2k-2)
        for k in 1..8 {
            let kk = 2.0 * k as f64;
            c /= -kk * (kk + 1.0);
            s += c * p * a2;
            s1 += c * kk * p * a;
            s2 += c * kk * (kk - 1.0) * p;
            p *= a2;
        }
        (s, s1, s2)
    } else {
        let (sn, cs) = a.sin_cos();
        let s = sn / a;
        let s1 = (a * cs - sn) / (a * a);
        let s2 = ((2.0 - a * a) * sn - 2.0 * a * cs) / (a * a * a);
        (s, s1, s2)
    }
}

/// `tanc(a) = tan(a)/a` (1 at 0) and its first two derivatives, for |a| < pi/2.
///
/// Computed as `sinc(a) / cos(a)`, which is free of cancellation at every `a`.
pub(crate) fn tanc_d2(a: f64) -> (f64, f64, f64) {
    let (s, s1, s2) = sinc_d2(a);
    let (sn, cs) = a.sin_cos();
    let sec = 1.0 / cs;
    let tan = sn * sec;
    let t = s * sec;
    let t1 = sec * (s1 + s * tan);
    let t2 = sec * (s2 + 2.0 * tan * s1 + s * (tan * tan + sec * sec));
    (t, t1, t2)
}

/// Value, Jacobian and (optionally) Hessians of a planar "polar offset"
/// `P(z) = (x1, x2) + rho (cos theta, sin theta)` with `rho = k u1 F(m u2)` and
/// `theta = x3 + n u2`, where `F` is `sinc` (for xi of (6)) or `tanc` (for g of (12)).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PolarEval {
    pub value: Vector2<f64>,
    pub jac: Matrix2x5<f64>,
    pub hess: [Matrix5<f64>; 2],
}

/// Which function `F` a polar offset uses.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Profile {
    Sinc,
    Tanc,
}

/// Evaluate a polar offset; `with_hessian = false` leaves the Hessians zero.
#[inline]
pub(crate) fn polar_offset(
    x: &State,
    u: &Input,
    k: f64,
    m: f64,
    n: f64,
    profile: Profile,
    with_hessian: bool,
) -> PolarEval {
    let arg = m * u[1];
    let (fv, f1, f2) = match profile {
        Profile::Sinc => sinc_d2(arg),
        Profile::Tanc => tanc_d2(arg),
    };
    let rho = k * u[0] * fv;
    let theta = x[2] + n * u[1];
    let (s, c) = theta.sin_cos();
    let value = Vector2::new(x[0] + rho * c, x[1] + rho * s);

    // gradients of rho and theta with respect to z = (x1, x2, x3, u1, u2)
    let drho = Vector5::new(0.0, 0.0, 0.0, k * fv, k * u[0] * f1 * m);
    let dth = Vector5::new(0.0, 0.0, 1.0, 0.0, n);
    let mut jac = Matrix2x5::zeros();
    jac[(0, 0)] = 1.0;
    jac[(1, 1)] = 1.0;
    for j in 0..5 {
        jac[(0, j)] += c * drho[j] - rho * s * dth[j];
        jac[(1, j)] += s * drho[j] + rho * c * dth[j];
    }

    let mut hess = [Matrix5::zeros(); 2];
    if with_hessian {
        let mut h_rho = Matrix5::zeros();
        h_rho[(3, 4)] = k * f1 * m;
        h_rho[(4, 3)] = k * f1 * m;
        h_rho[(4, 4)] = k * u[0] * f2 * m * m;
        let cross = drho * dth.transpose() + dth * drho.transpose();
        let tt = dth * dth.transpose();
        hess[0] = h_rho * c - cross * s - tt * (rho * c);
        hess[1] = h_rho * s + cross * c - tt * (rho * s);
    }
    PolarEval { value, jac, hess }
}

/// (6)/(7): the state reached after time `t` from `x` under the constant input `u`.
///
/// # Example
/// ```
/// use tmpc::{xi, Input, State};
/// // straight line (u2 = 0), limit (7)
/// let x = xi(2.0, &State::new(0.0, 0.0, 0.0), &Input::new(0.5, 0.0));
/// assert!((x[0] - 1.0).abs() < 1e-15 && x[1].abs() < 1e-15);
/// ```
pub fn xi(t: f64, x: &State, u: &Input) -> State {
    let p = polar_offset(x, u, t, 0.5 * t, 0.5 * t, Profile::Sinc, false).value;
    State::new(p[0], p[1], x[2] + t * u[1])
}

/// First- and second-order derivatives of `xi(t, ., .)` with respect to `z = (x, u)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct XiDerivatives {
    /// `xi(t, x, u)`.
    pub value: State,
    /// 3x5 Jacobian with respect to `(x1, x2, x3, u1, u2)`.
    pub jac: Matrix3x5<f64>,
    /// Hessians of the first two components (the third is linear); zero unless requested.
    pub hess: [Matrix5<f64>; 2],
}

/// `xi(t, x, u)` with its Jacobian and, if `with_hessian`, the Hessians of its components.
pub(crate) fn xi_derivatives(t: f64, x: &State, u: &Input, with_hessian: bool) -> XiDerivatives {
    let p = polar_offset(x, u, t, 0.5 * t, 0.5 * t, Profile::Sinc, with_hessian);
    let mut jac = Matrix3x5::zeros();
    jac.fixed_view_mut::<2, 5>(0, 0).copy_from(&p.jac);
    jac[(2, 2)] = 1.0;
    jac[(2, 4)] = t;
    XiDerivatives {
        value: State::new(p.value[0], p.value[1], x[2] + t * u[1]),
        jac,
        hess: p.hess,
    }
}

/// The exact discrete-time model `f(x, u) = xi(dt, x, u)` of the sampled-data system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretization {
    dt: f64,
}

impl Discretization {
    /// Sampling period `dt` (s).
    ///
    /// # Errors
    /// `dt` not finite or not strictly positive.
    pub fn new(dt: f64) -> Result<Self> {
        check_positive("dt", dt)?;
        Ok(Self { dt })
    }

    /// The sampling period.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// `f(x, u) = xi(dt, x, u)`.
    pub fn f(&self, x: &State, u: &Input) -> State {
        xi(self.dt, x, u)
    }

    /// `f(x, u)` and its Jacobians `(df/dx (3x3), df/du (3x2))`.
    pub fn f_jacobians(&self, x: &State, u: &Input) -> (State, Matrix3<f64>, Matrix3x2<f64>) {
        let d = xi_derivatives(self.dt, x, u, false);
        (
            d.value,
            d.jac.fixed_view::<3, 3>(0, 0).into_owned(),
            d.jac.fixed_view::<3, 2>(0, 3).into_owned(),
        )
    }

    /// Simulate a sequence of inputs from `x0`; returns `inputs.len() + 1` states.
    pub fn rollout(&self, x0: &State, inputs: &[Input]) -> Vec<State> {
        let mut xs = vec![*x0; inputs.len() + 1];
        self.rollout_into(x0, inputs, &mut xs);
        xs
    }

    /// [`Discretization::rollout`] into `out` (length `inputs.len() + 1`), without allocating.
    pub(crate) fn rollout_into(&self, x0: &State, inputs: &[Input], out: &mut [State]) {
        out[0] = *x0;
        for (k, u) in inputs.iter().enumerate() {
            out[k + 1] = self.f(&out[k], u);
        }
    }
}

/// Check that a state has finite entries.
pub(crate) fn check_state(name: &'static str, x: &State) -> Result<()> {
    check_all_finite(name, x.as_slice())
}

/// Check that an input has finite entries.
pub(crate) fn check_input(name: &'static str, u: &Input) -> Result<()> {
    check_all_finite(name, u.as_slice())
}

#[cfg(test)]
mod tests;
