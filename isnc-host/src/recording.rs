//! Recordings for the firmware: the on-board inputs of a closed-loop ISNC run
//! ([`crate::closed_loop::run_observed`]: own state from the INS and the echo of the AN beam the
//! allocation chose, per slot) and its scenario (Table I with lambda and omega, the GUs, the
//! tracker and navigation configurations, alpha_e\[0\], C_e\[0\], the start own state) in the binary
//! format of [`isnc_core::recording`], and the host's replay of a recording through the same
//! pipeline the firmware runs ([`Replay`]).

use crate::closed_loop::{self, Allocator, Observer, RunConfig, Scheme};
use crate::error::{Error, Result};
use crate::fault::FaultKind;
use crate::metrics::SlotMetrics;
use crate::output::write_atomic;
use crate::scenario::Scenario;
use crate::world::Faults;
use isnc_core::array::Steering;
use isnc_core::navigation::NavConfig;
use isnc_core::params::Params;
use isnc_core::pipeline::{Decision, Meter, Unmetered};
use isnc_core::recording::{Header, Replay, SlotInput, HEADER_LEN, SLOT_LEN};
use isnc_core::state::{OwnState, TargetState};
use isnc_core::tracking::Measurement;
use isnc_core::K_MAX;
use isnc_core::{cast, Real};
use nalgebra::{Matrix6, Vector3};
use std::path::Path;

/// A decoded recording: the header and one input per slot.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Scenario and initial estimate.
    pub header: Header,
    /// Slots 1..=N.
    pub slots: Vec<SlotInput>,
}

/// The run a flight recording is taken from: the ISNC scheme on `scenario` with the core
/// allocator, look-ahead L = 5, omega of the scenario, lambda = `chase`, world seed `seed`, no
/// faults.
pub fn flight_config(scenario: &Scenario, chase: f64, seed: u64) -> RunConfig {
    RunConfig {
        scenario: scenario.name.clone(),
        scheme: Scheme::Isnc,
        chase,
        look_ahead: 5,
        omega: scenario.params.omega,
        allocator: Allocator::Core,
        seed,
        faults: Faults::default(),
    }
}

/// lambda values the flights of a [`flight_set`] cycle through after the first (the default's):
/// the I-UAV nearer the GUs (0, 0.25), nearer the E-UAV (0.75) and close to it (0.95).
pub const FLIGHT_SET_CHASES: [f64; 4] = [0.25, 0.75, 0.95, 0.0];

/// One flight of a [`flight_set`]: a short file-name-safe name and the run it is recorded from.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// E.g. `seed2025-lambda0.25-missed_echoes_p0.1` (the first flight: `seed2024-lambda0.5-none`).
    pub name: String,
    /// The closed-loop run (ISNC, core allocator, L = 5).
    pub config: RunConfig,
}

/// `count` flights for the firmware's worst case beyond one recording: the first is
/// [`flight_config`]`(scenario, chase, seed)` without faults (the default recording); every later
/// flight i has seed `seed + i`, lambda [`FLIGHT_SET_CHASES`]`[(i - 1) % 4]` and the i-th of the
/// [`FaultKind::recordable`] kinds of `isnc stress` at its highest severity (the next pass at the
/// middle one, then the lowest), so ten flights cover five lambdas, ten seeds and nine fault
/// kinds.
pub fn flight_set(scenario: &Scenario, chase: f64, seed: u64, count: usize) -> Vec<Flight> {
    let slots = scenario.params.slots;
    let kinds: Vec<FaultKind> = FaultKind::ALL
        .into_iter()
        .filter(|k| k.recordable())
        .collect();
    (0..count)
        .map(|i| {
            let (lambda, fault_name, faults) = if i == 0 {
                (chase, "none".to_string(), Faults::default())
            } else {
                let kind = kinds[(i - 1) % kinds.len()];
                let pass = (i - 1) / kinds.len();
                let level = FaultKind::SEVERITIES - 1 - pass % FaultKind::SEVERITIES;
                (
                    FLIGHT_SET_CHASES[(i - 1) % FLIGHT_SET_CHASES.len()],
                    format!("{} {}", kind.id(), kind.severity(level)),
                    kind.faults(level, slots),
                )
            };
            let s = seed.wrapping_add(i as u64);
            let config = RunConfig {
                faults,
                ..flight_config(scenario, lambda, s)
            };
            Flight {
                name: format!("seed{s}-lambda{lambda}-{}", slug(&fault_name)),
                config,
            }
        })
        .collect()
}

/// `text` with every run of characters other than ASCII letters, digits, `.` and `=` as one `_`.
fn slug(text: &str) -> String {
    let mut out = String::new();
    for c in text.chars() {
        if c.is_ascii_alphanumeric() || c == '.' || c == '=' {
            out.push(c);
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// Collects the inputs of a closed-loop run, rounded to `f32`.
struct Collect {
    users: [Vector3<f32>; K_MAX],
    tracker: isnc_core::tracking::TrackerConfig<f32>,
    header: Option<Header>,
    slots: Vec<SlotInput>,
}

impl Observer for Collect {
    fn start(
        &mut self,
        params: &Params<f64>,
        navigation: &NavConfig<f64>,
        x0: &TargetState<f64>,
        p0: &Matrix6<f64>,
        own: &OwnState<f64>,
    ) {
        // The bisection tolerance is relative to the arithmetic (16 machine epsilons): the
        // flight code's is f32's, not the f64 run's.
        let mut nav: NavConfig<f32> = navigation.cast();
        nav.tolerance = NavConfig::<f32>::paper().tolerance;
        self.header = Some(Header {
            slots: 0,
            params: params.cast(),
            users: self.users,
            tracker: self.tracker,
            x0: x0.map(cast),
            p0: p0.map(cast),
            navigation: nav,
            start: own.cast(),
        });
    }

    fn slot(
        &mut self,
        n: usize,
        own: &OwnState<f64>,
        echo: Option<&Measurement<f64>>,
        _w_e: &Steering<f64>,
    ) {
        self.slots.push(SlotInput {
            n: u32::try_from(n).unwrap_or(u32::MAX),
            own: own.cast(),
            echo: echo.map(|z| z.map(cast)),
        });
    }
}

impl Recording {
    /// Runs the closed loop `cfg` on `scenario` (f64, the host's run) and records the on-board
    /// inputs of every slot, rounded to `f32`: the own state the update was fed (the INS after
    /// the flight) and the echo of the AN beam the run's allocation chose. Also returns the run's
    /// metrics.
    pub fn record(scenario: &Scenario, cfg: &RunConfig) -> Result<(Self, Vec<SlotMetrics>)> {
        if cfg.scheme == Scheme::Genius || cfg.scheme == Scheme::Separated {
            return Err(Error::Argument {
                name: "scheme",
                message: "the flight pipeline runs ISNC (or WNS) only".into(),
            });
        }
        let mut users = [Vector3::zeros(); K_MAX];
        for (u, s) in users.iter_mut().zip(scenario.users.iter()) {
            *u = s.map(cast);
        }
        let mut c = Collect {
            users,
            tracker: scenario.tracker.cast(),
            header: None,
            slots: Vec::new(),
        };
        let metrics = closed_loop::run_observed(scenario, cfg, &mut c)?;
        let mut header = c.header.ok_or_else(|| Error::Argument {
            name: "scenario",
            message: "the closed loop did not start".into(),
        })?;
        header.slots = u32::try_from(c.slots.len()).map_err(|_| Error::Argument {
            name: "slots",
            message: "more than 2^32 slots".into(),
        })?;
        Ok((
            Self {
                header,
                slots: c.slots,
            },
            metrics,
        ))
    }

    /// The recording's bytes (header, then the slot records).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_LEN + self.slots.len() * SLOT_LEN);
        let mut header = self.header;
        header.slots = self.slots.len() as u32;
        out.extend_from_slice(&header.encode());
        for s in &self.slots {
            out.extend_from_slice(&s.encode());
        }
        out
    }

    /// Decodes a recording; its length must match the header's slot count.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let head: &[u8; HEADER_LEN] = bytes
            .get(..HEADER_LEN)
            .and_then(|h| h.try_into().ok())
            .ok_or(isnc_core::Error::Recording {
                reason: "truncated",
            })?;
        let header = Header::decode(head)?;
        let body = &bytes[HEADER_LEN..];
        if body.len() != header.slots as usize * SLOT_LEN {
            return Err(isnc_core::Error::Recording {
                reason: "length disagrees with the slot count",
            }
            .into());
        }
        let slots = body
            .chunks_exact(SLOT_LEN)
            .map(|c| {
                let rec: &[u8; SLOT_LEN] =
                    c.try_into().map_err(|_| isnc_core::Error::Recording {
                        reason: "truncated",
                    })?;
                SlotInput::decode(rec)
            })
            .collect::<std::result::Result<Vec<_>, _>>()?;
        Ok(Self { header, slots })
    }

    /// Writes the recording to `path` (atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.to_bytes())
    }

    /// Reads a recording from `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes)
    }

    /// Replays the recording through the pipeline ([`Replay`]) in scalar `T` with `meter`: the firmware's
    /// computation on the host. One decision per slot.
    pub fn replay_metered<T: Real, M: Meter>(&self, meter: &mut M) -> Result<Vec<Decision<T>>> {
        let mut p = Replay::<T>::new(&self.header)?;
        Ok(self.slots.iter().map(|s| p.run_slot(s, meter)).collect())
    }

    /// [`Recording::replay_metered`] without a meter.
    pub fn replay<T: Real>(&self) -> Result<Vec<Decision<T>>> {
        self.replay_metered(&mut Unmetered)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flight_set_starts_with_the_default_and_varies_seed_lambda_and_faults() {
        let sc = Scenario::preset("paper").unwrap();
        let set = flight_set(&sc, 0.5, 7, 10);
        assert_eq!(set.len(), 10);
        assert_eq!(set[0].config, flight_config(&sc, 0.5, 7));
        assert_eq!(set[0].name, "seed7-lambda0.5-none");
        let names: std::collections::BTreeSet<_> = set.iter().map(|f| &f.name).collect();
        assert_eq!(names.len(), 10, "{names:?}");
        let seeds: std::collections::BTreeSet<_> = set.iter().map(|f| f.config.seed).collect();
        assert_eq!(seeds.len(), 10);
        let chases: std::collections::BTreeSet<_> =
            set.iter().map(|f| f.config.chase.to_bits()).collect();
        assert_eq!(chases.len(), 5);
        let faulty = set[1..]
            .iter()
            .filter(|f| f.config.faults != Faults::default())
            .count();
        assert_eq!(faulty, 9);
        assert!(set.iter().all(|f| !f.name.contains(char::is_whitespace)));
        assert_eq!(slug("INS error 0.5 m / 0.1 m/s"), "INS_error_0.5_m_0.1_m_s");
    }

    #[test]
    fn a_closed_loop_run_records_and_decodes_losslessly() {
        let sc = Scenario::preset("paper").unwrap();
        // The whole mission (a shortened one diverges near its end: noticed, not yet explained).
        let cfg = flight_config(&sc, 0.5, sc.seed);
        let (rec, metrics) = Recording::record(&sc, &cfg).unwrap();
        let n = sc.params.slots;
        assert_eq!(rec.slots.len(), n);
        assert_eq!(rec.header.navigation.look_ahead, 5);
        assert_eq!(rec.header.params.chase, 0.5);
        let bytes = rec.to_bytes();
        assert_eq!(bytes.len(), HEADER_LEN + n * SLOT_LEN);
        let back = Recording::from_bytes(&bytes).unwrap();
        assert_eq!(back, rec);
        assert!(Recording::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        // The start state is the middle of the flight box; slot 1's recorded own state is one
        // slot of flight from it.
        let mid = (sc.params.q_min + sc.params.q_max) * 0.5;
        assert_eq!(rec.header.start.q, mid.map(|x| x as f32));
        // The replay (f32) follows the run (f64): the same plans up to rounding; where the f32
        // allocation's AN beam differs from the run's, the update weighs the echo differently
        // (0.15 m seen at slot 5 of this seed, while the covariance is still large).
        let d = rec.replay::<f32>().unwrap();
        for (d, m) in d.iter().zip(metrics.iter()) {
            let e = Vector3::new(d.estimate[0], d.estimate[1], d.estimate[2]).map(f64::from);
            let diff = (e - Vector3::from(m.q_e_hat)).norm();
            assert!(diff < 1.0, "slot {}: {diff}", m.n);
        }
    }
}
