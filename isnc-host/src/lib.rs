//! # isnc-host
//!
//! The host (std, `f64`) half of isnc: the simulated world the flight pipeline of `isnc-core`
//! runs in, the paper's full methods as references, and the reproduction of the paper's Section
//! IV, with the `isnc` command line on top. In layers, each using only those below it:
//!
//! * [`scenario`]: a scenario file as the core's one configuration ([`isnc_core::config`]).
//! * [`reference`](mod@reference): the references (the navigation SOCP and the slot SDP by Clarabel and an own
//!   interior point) and the exact verifier; slot problems as data.
//! * [`sim`]: the simulation: the world, its faults, the schemes of Section IV-C, the closed
//!   loop and the tracking experiment, flight recordings for the firmware.
//! * [`bound`]: the error-bound DNN on the host: training data, training, quantization,
//!   evaluation.
//! * [`paper`]: the runs and their cache, the reproduction (figures, series, `summary.md`), the
//!   claims, the calibration map, the statistics.
//! * [`firmware`]: the core on the Cortex-M4F under QEMU: build, run, compare, budgets.
//! * [`cli`]: the `isnc` command line ([`cli::main`]).
//!
//! The facade below names what a program typically needs: load a scenario, run the closed loop
//! of a scheme and read its metrics.
//!
//! ```no_run
//! use isnc_host::{run, Allocator, RunConfig, Scenario, ISNC};
//!
//! let sc = Scenario::preset("paper")?;
//! let cfg = RunConfig {
//!     scenario: sc.name.clone(),
//!     scheme: &ISNC,
//!     chase: 0.5,
//!     look_ahead: 5,
//!     omega: 0.0,
//!     allocator: Allocator::Core,
//!     seed: sc.seed,
//!     faults: Default::default(),
//! };
//! let slots = run(&sc, &cfg)?;
//! let served: usize = slots.iter().map(|s| s.served).sum();
//! println!("{:.2} users served per slot", served as f64 / slots.len() as f64);
//! # Ok::<(), isnc_host::Error>(())
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs, unreachable_pub)]

pub mod bound;
pub mod cli;
pub mod error;
pub mod firmware;
pub mod paper;
pub mod precision;
pub mod reference;
pub mod scenario;
pub mod sim;

pub(crate) mod figure;
pub(crate) mod interrupt;
pub(crate) mod output;
pub(crate) mod progress;

pub use error::{Error, Result};
pub use scenario::{Override, Scenario};
pub use sim::closed_loop::{run, Allocator, RunConfig, RunRequest};
pub use sim::metrics::{summarize, RunSummary, SlotMetrics};
pub use sim::schemes::{Scheme, GS, ISNC, ISNC_SET, SCHEMES, SCSS, WNS};
