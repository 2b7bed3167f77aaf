//! # tmpc — tailored MPC for differential-drive mobile robots
//!
//! An implementation of M. Schulze Darup and K. Worthmann, *Tailored MPC for mobile robots with
//! very short prediction horizons*: the exact zero-order-hold model (6)/(7) of the unicycle, the
//! exactly integrated stage cost (8), the sets U, D, X, E and the auxiliary point g of Lemma 1,
//! the four-step terminal maneuver of Lemma 2, the terminal cost via `l_phi` and `beta`, the
//! optimal control problem (18) over `N + 4` steps with terminal equality, an SQP solver whose QP
//! subproblems are solved by Clarabel, and the MPC feedback (19) with a certified fallback that
//! keeps every applied input admissible (the value decrease (25) is guaranteed at nominal steps
//! when `beta >= q/r`, Lemma 5, and is checked along every simulated loop otherwise).
//!
//! Variables of one step are ordered `(x1, x2, x3, u1, u2)`: position, heading, forward speed,
//! turn rate.
#![warn(missing_docs)]

mod controller;
mod cost;
mod error;
mod maneuver;
mod model;
mod ocp;
mod sets;
mod simulation;
mod sqp;
mod theory;

#[cfg(feature = "python")]
mod python;

pub use controller::*;
pub use cost::*;
pub use error::*;
pub use maneuver::*;
pub use model::*;
pub use ocp::*;
pub use sets::*;
pub use simulation::*;
pub use sqp::*;
pub use theory::*;
