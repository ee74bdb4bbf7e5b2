//! # isnc-host
//!
//! The host (std, f64) half of isnc: scenario files, the E-UAV route, the simulated world, figures
//! and the `isnc` command line.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Link the system OpenBLAS that Clarabel's SDP cones call.
extern crate blas_src;
extern crate lapack_src;

pub mod commands;
pub mod error;
pub mod figure;
pub mod firmware;
pub mod output;
pub mod recording;
pub mod route;
pub mod scenario;
pub mod track;
pub mod world;

pub use error::{Error, Result};
