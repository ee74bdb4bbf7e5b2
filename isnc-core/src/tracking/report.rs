//! What one update of the tracker did with the slot's echo ([`UpdateReport`]).

/// What the update did with the slot's echo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateKind {
    /// No echo was detected: predict-only slot.
    Missed,
    /// The echo had no signal (planned SNR not positive): predict-only slot.
    NoSignal,
    /// The measurement was used.
    Accepted,
    /// Used after the gate had rejected it
    /// [`TrackerConfig::max_rejections`](super::TrackerConfig::max_rejections) times in a row.
    Readmitted,
    /// Rejected by the gate: predict-only slot with the covariance inflated.
    Rejected,
    /// The track was lost (predicted position variance above
    /// [`TrackerConfig::lost_position_trace`](super::TrackerConfig::lost_position_trace)) and
    /// this confident measurement re-initialised it.
    Reinitialized,
}

impl UpdateKind {
    /// Its lower-case name, as the decision lines, the track CSV and Python spell it
    /// (`missed`, `no-signal`, `accepted`, `readmitted`, `rejected`, `reinitialized`).
    pub const fn name(self) -> &'static str {
        match self {
            UpdateKind::Missed => "missed",
            UpdateKind::NoSignal => "no-signal",
            UpdateKind::Accepted => "accepted",
            UpdateKind::Readmitted => "readmitted",
            UpdateKind::Rejected => "rejected",
            UpdateKind::Reinitialized => "reinitialized",
        }
    }
}

/// Report of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport<T> {
    /// What happened.
    pub kind: UpdateKind,
    /// Normalised innovation squared nu^T S^{-1} nu at the (combined) prediction (0 without a
    /// measurement).
    pub nis: T,
    /// The SNR the filter assumed for Q_beta (0 without a measurement).
    pub snr: T,
}
