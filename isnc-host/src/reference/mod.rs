//! Reference solvers of the host (f64, Clarabel): the paper's problems solved as written, against
//! which the core's fixed-size solvers are checked.

pub mod navigation;
