//! The paper's full methods as reference solvers on the host (f64, Clarabel): what the core's
//! fixed-size algorithms are measured against.
//!
//! * [`navigation`]: the strict and penalized navigation problems (eq. NavProblemFormulationII,
//!   III) as SOCPs.
//! * [`navigation_check`]: the engine of `isnc check navigation` (core vs reference on random
//!   states).
//! * [`sdp`]: the robust resource allocation SDP (eq. ProblemFormulationRAIII) over the
//!   correlation-sorted schedules.

pub mod navigation;
pub mod navigation_check;
pub mod sdp;
