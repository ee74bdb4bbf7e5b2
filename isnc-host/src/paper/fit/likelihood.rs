//! The log-likelihood of a tracker configuration on recorded flights: each flight replayed
//! through the core's filter ([`Tracker`]) from its initial estimate, slot by slot as the flight
//! computer runs it (predict, then update with the recorded own state, echo and beam; an update
//! error leaves a predict-only slot), summing ln p(z\[n\] | z\[1..n-1\]) of every detected echo
//! ([`Tracker::log_likelihood`], at the prediction, before the gate). The closed loop's own
//! flight and beams depend only on past echoes, so the product of these predictive densities is
//! the likelihood of the echoes given the inputs, whichever filter flew the recording.
//!
//! The replay also measures, against the truth the likelihood never sees, the prediction's
//! position NEES ([`crate::sim::consistency`]) and the NIS: a check of the fitted model independent
//! of the criterion.

use super::flights::Flight;
use crate::error::Result;
use crate::sim::consistency::{self, Consistency, Mean};
use isnc_core::tracking::{Tracker, TrackerConfig, UpdateKind};
use rayon::prelude::*;

/// What a replay measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Score {
    /// Sum of ln p(z\[n\] | z\[1..n-1\]) over the scored echoes.
    pub log_likelihood: f64,
    /// Echoes scored.
    pub measurements: usize,
    /// Echoes whose log-likelihood or update returned an error (not scored).
    pub errors: usize,
    /// Echoes the gate rejected.
    pub rejected: usize,
    /// Track re-initialisations.
    pub reinitialized: usize,
    /// NIS of the updates as they report it (at the prediction, after a gate's inflation if
    /// any; 4 expected).
    pub nis: Mean,
    /// Prediction NEES on the straight legs and after the turns.
    pub nees: Consistency,
}

impl Score {
    fn merge(mut self, o: Score) -> Score {
        self.log_likelihood += o.log_likelihood;
        self.measurements += o.measurements;
        self.errors += o.errors;
        self.rejected += o.rejected;
        self.reinitialized += o.reinitialized;
        self.nis.sum += o.nis.sum;
        self.nis.count += o.nis.count;
        for (a, b) in [
            (&mut self.nees.straight, o.nees.straight),
            (&mut self.nees.turn, o.nees.turn),
        ] {
            a.sum += b.sum;
            a.count += b.count;
        }
        self
    }
}

/// Replays one flight with `config`.
pub fn replay(config: &TrackerConfig<f64>, flight: &Flight) -> Result<Score> {
    let mut t = Tracker::new(*config, flight.params.slot_s, flight.x0, flight.p0)?;
    let mut s = Score::default();
    for slot in &flight.slots {
        t.predict();
        if let Some(x) = consistency::position_nees(&t, &slot.truth) {
            s.nees.add(x, slot.since_turn);
        }
        let Some(z) = &slot.echo else {
            // A missed echo: predict-only, as on board.
            t.update(&flight.params, None, &slot.own, &slot.w_e)?;
            continue;
        };
        match t.log_likelihood(&flight.params, z, &slot.own, &slot.w_e) {
            Ok(Some(ll)) => {
                s.log_likelihood += ll;
                s.measurements += 1;
            }
            Ok(None) => {}
            Err(_) => s.errors += 1,
        }
        // An error leaves the tracker at the prediction (a predict-only slot), as on board.
        if let Ok(r) = t.update(&flight.params, Some(z), &slot.own, &slot.w_e) {
            match r.kind {
                UpdateKind::Rejected => s.rejected += 1,
                UpdateKind::Reinitialized => s.reinitialized += 1,
                UpdateKind::Accepted | UpdateKind::Readmitted => s.nis.add(r.nis),
                UpdateKind::Missed | UpdateKind::NoSignal => {}
            }
        }
    }
    Ok(s)
}

/// Replays every flight with `config` (in parallel) and sums their scores in flight order (the
/// same bits whatever the threads did).
pub fn score(config: &TrackerConfig<f64>, flights: &[Flight]) -> Result<Score> {
    let scores = flights
        .par_iter()
        .map(|f| replay(config, f))
        .collect::<Result<Vec<_>>>()?;
    Ok(scores.into_iter().fold(Score::default(), Score::merge))
}
