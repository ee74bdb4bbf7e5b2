//! The paper's full methods as reference solvers on the host (f64, Clarabel and an own interior
//! point), and the exact verifier: what the core's fixed-size algorithms are measured against.
//!
//! * [`navigation`]: the strict and penalized navigation problems (eq. NavProblemFormulationII,
//!   III) as SOCPs.
//! * [`navigation_check`]: the engine of `isnc check navigation` (core vs reference on random
//!   states).
//! * [`sdp`]: the robust resource allocation SDP (eq. ProblemFormulationRAIII) over the
//!   correlation-sorted schedules.
//! * [`verify`]: the exact verifier every allocation passes (C1, C2 and the robust C3 by the
//!   exact worst case over the uncertainty ball).
//! * [`ellipsoid`]: the worst case of the leakage over a covariance-shaped set (an ellipsoid of
//!   the position error through the channel's Jacobian, plus a residual ball).
//! * [`comparison`]: the core allocator against the reference on one slot.
//! * [`slot_file`]: one slot's allocation problem as data (JSON).
//! * [`slot_solve`]: one slot solved by either allocator and verified (`isnc slot solve`).

pub mod comparison;
pub mod ellipsoid;
pub mod navigation;
pub mod navigation_check;
pub mod sdp;
pub mod slot_file;
pub mod slot_solve;
pub mod verify;
