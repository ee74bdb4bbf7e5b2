//! The paper's Section IV: closed-loop runs as cached entries over Monte Carlo seeds, the
//! reproduction of every simulation figure, the claims judged with intervals, the calibration
//! map, and the statistics they rest on.
//!
//! * [`runs`]: runs as content-addressed cache entries, shards and their lookup.
//! * [`reproduce`]: the plan of runs, the figures, the series and `summary.md`.
//! * [`claims`]: the paper's claims, each a specification judged by one function.
//! * [`calibrate`]: the claims over a grid of sigma_b^2 x tracker settings (the map).
//! * [`stats`]: Student-t intervals, paired differences, Wilson intervals, verdicts.
//! * [`results`]: `docs/results.md` from a reproduction's `summary.md` and `runs.csv`.
//! * [`bound_size`]: the error bound's size against the true prediction error over runs.
//! * [`fit`]: the tracker's motion model fitted by likelihood on flights disjoint from the
//!   evaluation (`isnc fit-tracker`).

pub mod bound_size;
pub mod calibrate;
pub mod claims;
pub mod fit;
pub mod reproduce;
pub mod results;
pub mod runs;
pub mod stats;
