//! Parking in a room with static obstacles by sequential composition of tailored controllers
//! over overlapping convex cells (an extension beyond the paper, which needs a convex
//! workspace).
//!
//! * [`Map`]: a room (simple polygon, not necessarily convex) and convex obstacles strictly
//!   inside it, validated.
//! * [`Cover`]: overlapping convex cells of the free space, shrunk by the footprint radius, and
//!   the graph of their overlaps with a waypoint in each; [`Cover::route`] the shortest chain.
//! * [`Navigator`]: one tailored [`crate::Controller`] per phase of the route, switched as soon
//!   as the next phase's controller is feasible; [`simulate_navigator`] runs it.
//!
//! Polygon work uses the [`geo`] crate (the maintained Rust geometry library of the GeoRust
//! project: robust orientation predicates, validity checks, earcut triangulation of polygons
//! with holes); convex-convex intersections are exact half-space clippings. It is behind the
//! cargo feature `navigation` (on by default; `default-features = false` drops it and geo).

mod cells;
mod map;
mod navigator;

pub use cells::{Cell, CellKind, Cover, Overlap, Route, VERTEX_TOL};
pub use map::{Map, MAX_OBSTACLES};
pub use navigator::{
    simulate_navigator, simulate_navigator_with, NavigationLoop, Navigator, NavigatorReport,
    NavigatorSettings, NavigatorSpec,
};
