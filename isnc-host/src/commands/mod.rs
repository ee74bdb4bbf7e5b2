//! The `isnc` subcommands, one module each. Each prints its `key=value` summary as its last
//! stdout line.

pub mod calibrate;
pub mod check;
pub mod check_allocation;
pub mod check_bound;
pub mod check_navigation;
pub mod firmware_report;
pub mod fit_tracker;
pub mod reproduce;
pub mod slot;
pub mod stress;
pub mod track;
pub mod train;

/// The scalar the core runs in (the world and the references are always `f64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Precision {
    /// Single precision, as on the flight computer.
    F32,
    /// Double precision.
    F64,
}
