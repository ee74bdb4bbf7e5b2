//! Workspace root package of isnc: it owns the cross-checks in `tests/` (core vs host) and the
//! criterion benchmarks in `benches/`. The code lives in `isnc-core` (no_std, on board) and
//! `isnc-host` (reference, simulation, CLI).
#![forbid(unsafe_code)]

pub use isnc_core as core;
pub use isnc_host as host;
