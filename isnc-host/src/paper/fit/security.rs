//! The security check of a fitted candidate: the fit's flights flown again in closed loop with
//! the candidate as the tracker (its covariance feeds the bound and the allocation), leakage
//! judged against the TRUE wiretap channel ([`crate::sim::closed_loop`]). A motion model is a
//! candidate for the presets only if no scheduled user leaks in these flights: the uncovered
//! rate the presets must keep (<= 1e-5 per scheduled user-slot) is below one violation in the
//! fit's ~4 x 10^4 user-slots. The flights are the fit's (disjoint from every evaluation), so
//! the check never sees an evaluated layout or seed.

use super::flights::flight_run;
use crate::error::Result;
use crate::scenario::Scenario;
use crate::sim::closed_loop;
use isnc_core::tracking::TrackerConfig;
use rayon::prelude::*;

/// Leakage of a candidate over the flights.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Leakage {
    /// Scheduled users whose true leakage exceeded R_Leakage.
    pub violations: usize,
    /// Of them, in slots where the bound covered the true prediction error (allocator defects).
    pub covered: usize,
    /// Scheduled user-slots (the trials).
    pub scheduled: usize,
}

impl Leakage {
    /// Violations per scheduled user-slot.
    pub fn rate(&self) -> f64 {
        self.violations as f64 / self.scheduled.max(1) as f64
    }

    /// No violation at all.
    pub fn secure(&self) -> bool {
        self.violations == 0
    }
}

/// Flies flights 0..`count` of `base` with `tracker` and counts their leakage.
pub fn check(base: &Scenario, tracker: &TrackerConfig<f64>, count: usize) -> Result<Leakage> {
    let runs = (0..count)
        .into_par_iter()
        .map(|i| {
            let (mut sc, cfg) = flight_run(base, i)?;
            sc.config = sc.config.with_tracker(*tracker)?;
            closed_loop::run(&sc, &cfg)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut l = Leakage::default();
    for slot in runs.iter().flatten() {
        l.violations += slot.leakage_violations;
        l.scheduled += slot.scheduled;
        if slot.bound_covered == Some(true) {
            l.covered += slot.leakage_violations;
        }
    }
    Ok(l)
}
