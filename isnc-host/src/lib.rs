//! # isnc-host
//!
//! The host (std, f64) half of isnc: scenario files, the E-UAV route, the simulated world, figures
//! and the `isnc` command line.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bound;
pub mod calibrate;
pub mod claims;
pub mod closed_loop;
pub mod commands;
pub mod consistency;
pub mod error;
pub mod fault;
pub mod figure;
pub mod firmware;
pub mod fit;
pub mod interrupt;
pub mod metrics;
pub mod output;
pub mod progress;
pub mod recording;
pub mod reference;
pub mod reproduce;
pub mod route;
pub mod runs;
pub mod scenario;
pub mod slot_file;
pub mod stats;
pub mod track;
pub mod verify;
pub mod world;

pub use error::{Error, Result};
