//! Workspace root package of isnc: it owns the cross-checks in `tests/` (core vs host) and the
//! criterion benchmarks in `benches/`. The code lives in `isnc-core` (no_std, on board) and
//! `isnc-host` (reference, simulation, CLI).
//! The tests and benches use the two crates by their own names (`isnc_core`, `isnc_host`).
#![forbid(unsafe_code)]
