//! The `isnc` subcommands, one module each. Each prints its `key=value` summary as its last
//! stdout line.

pub mod check;
pub mod slot;
pub mod track;
