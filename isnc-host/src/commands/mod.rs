//! The `isnc` subcommands, one module each. Each prints its `key=value` summary as its last
//! stdout line.

pub mod calibrate;
pub mod check;
pub mod check_allocation;
pub mod check_bound;
pub mod check_navigation;
pub mod firmware_report;
pub mod reproduce;
pub mod slot;
pub mod stress;
pub mod track;
pub mod train;
