//! The one error type of the core. Every fallible public function returns `Result<_, Error>`.

use core::fmt;

/// What went wrong in a core computation. Variants name the offending input where one exists.
///
/// With the `defmt` feature it is [`defmt::Format`](https://docs.rs/defmt) (a firmware logs it
/// with `defmt::error!("{}", e)`); [`fmt::Display`] gives the same text for a host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error {
    /// An input (or a derived quantity) was NaN or infinite.
    NonFinite {
        /// The input that was not finite.
        what: &'static str,
    },
    /// A parameter is out of its admissible range.
    InvalidParameter {
        /// The parameter's field name (as in [`crate::params::Params`]).
        field: &'static str,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A ground user's position is not admissible: not finite, not on the ground (z = 0), or
    /// outside the area `[q_min, q_max]` the UAVs fly over.
    InvalidUser {
        /// The user's index (0-based).
        index: usize,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A covariance matrix was not symmetric positive definite.
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// A finite value beyond the range the computation supports (e.g. a state of 1e12 m, whose
    /// covariance would overflow in the next prediction).
    OutOfRange {
        /// The offending quantity.
        what: &'static str,
    },
    /// Two positions coincide (distance below the geometric tolerance): no direction exists.
    DegenerateGeometry,
    /// A stage that a client replaced (e.g. the host's reference allocator) found no answer.
    NoSolution {
        /// Which stage or solver.
        what: &'static str,
    },
    /// A recorded scenario ([`crate::recording`]) is malformed: truncated, wrong magic or
    /// version, an undefined code or a non-finite value.
    Recording {
        /// What is wrong.
        reason: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::NonFinite { what } => write!(f, "{what} is not finite"),
            Error::InvalidParameter { field, reason } => write!(f, "parameter `{field}`: {reason}"),
            Error::InvalidUser { index, reason } => write!(f, "GU {index}: {reason}"),
            Error::NotPositiveDefinite { what } => write!(f, "{what} is not positive definite"),
            Error::OutOfRange { what } => write!(f, "{what} is out of the supported range"),
            Error::DegenerateGeometry => write!(f, "degenerate geometry: the two UAVs coincide"),
            Error::NoSolution { what } => write!(f, "{what} found no solution"),
            Error::Recording { reason } => write!(f, "recording: {reason}"),
        }
    }
}

impl core::error::Error for Error {}
