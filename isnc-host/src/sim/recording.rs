//! Recordings for the firmware: the on-board inputs of a closed-loop ISNC (or ISNC-E) flight flown in
//! `f32`, the flight code's arithmetic ([`crate::sim::closed_loop::fly`]: own state from the INS and
//! the echo of the AN beam the allocation chose, per slot) and its whole configuration (Table I,
//! the GUs, the mission with its bound margin, the tracker and navigation configurations,
//! alpha_e\[0\], C_e\[0\], the start own state) in the binary format of
//! [`isnc_core::recording`]; the flight's own decisions; and the host's replay of a recording
//! through the same pipeline the firmware runs ([`Replay`]). A replay equals its flight slot for
//! slot when the recording carries everything the flight was configured with.

use crate::error::{Error, Result};
use crate::output::write_atomic;
use crate::scenario::Scenario;
use crate::sim::closed_loop::{self, Allocator, Observer, RunConfig};
use crate::sim::fault::FaultKind;
use crate::sim::metrics::SlotMetrics;
use crate::sim::schemes::{Isnc, IsncSet, Scheme, SchemeStages, ISNC, ISNC_SET};
use crate::sim::world::Faults;
use isnc_core::config::Config;
use isnc_core::pipeline::{Decision, Meter, Reception, Unmetered};
use isnc_core::recording::{Header, Replay, SlotInput, HEADER_LEN, SLOT_LEN};
use isnc_core::state::{OwnState, TargetState};
use isnc_core::Real;
use nalgebra::Matrix6;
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
/// allocator, the scenario's look-ahead and omega, lambda = `chase`, world seed `seed`, no
/// faults.
pub fn flight_config(scenario: &Scenario, chase: f64, seed: u64) -> RunConfig {
    RunConfig {
        scenario: scenario.name.clone(),
        scheme: &ISNC,
        chase,
        look_ahead: scenario.mission().look_ahead,
        omega: scenario.mission().omega,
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
    /// The closed-loop run (ISNC or ISNC-E, core allocator, L = 5).
    pub config: RunConfig,
}

/// `count` flights of `scheme` (ISNC or ISNC-E, the schemes [`Recording::record`] records) for
/// the firmware's worst case beyond one recording: the first is [`flight_config`]`(scenario,
/// chase, seed)` with that scheme, without faults (the default recording); every later
/// flight i has seed `seed + i`, lambda [`FLIGHT_SET_CHASES`]`[(i - 1) % 4]` and the i-th of the
/// [`FaultKind::recordable`] kinds of `isnc stress` at its highest severity (the next pass at the
/// middle one, then the lowest), so ten flights cover five lambdas, ten seeds and nine fault
/// kinds.
pub fn flight_set(
    scenario: &Scenario,
    scheme: &'static Scheme,
    chase: f64,
    seed: u64,
    count: usize,
) -> Vec<Flight> {
    let slots = scenario.params().slots;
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
                scheme,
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

/// Collects the inputs and the decisions of an `f32` flight.
#[derive(Default)]
struct Collect {
    header: Option<Header>,
    slots: Vec<SlotInput>,
    decisions: Vec<Decision<f32>>,
    error: Option<Error>,
}

impl Observer<f32> for Collect {
    fn start(
        &mut self,
        config: &Config<f32>,
        x0: &TargetState<f32>,
        p0: &Matrix6<f32>,
        start: &OwnState<f32>,
    ) {
        self.header = Some(Header {
            slots: 0,
            config: *config,
            x0: *x0,
            p0: *p0,
            start: *start,
        });
    }

    fn finished(
        &mut self,
        n: usize,
        rx: &Reception<f32>,
        decision: &Decision<f32, Error>,
        _metrics: &SlotMetrics,
    ) {
        self.slots.push(SlotInput {
            n: u32::try_from(n).unwrap_or(u32::MAX),
            own: rx.own,
            echo: rx.echo,
        });
        match on_board(decision) {
            Ok(d) => self.decisions.push(d),
            Err(e) => {
                self.error.get_or_insert(e);
            }
        }
    }
}

/// A flight's decision as the flight code makes it: with the core's errors (a host error, e.g.
/// an injected fault, has no on-board counterpart: the flight is not a firmware's).
fn on_board(d: &Decision<f32, Error>) -> Result<Decision<f32>> {
    let core = |e: &Error| match e {
        Error::Core(e) => Ok(*e),
        other => Err(Error::Argument {
            name: "faults",
            message: format!("slot {}: {other}: not a fault the recording can carry", d.n),
        }),
    };
    let update = match &d.update {
        Ok(r) => Ok(*r),
        Err(e) => Err(core(e)?),
    };
    let fallback = match &d.fallback {
        Some((stage, e)) => Some((*stage, core(e)?)),
        None => None,
    };
    Ok(Decision {
        n: d.n,
        nav_mode: d.nav_mode,
        acceleration: d.acceleration,
        served: d.served.clone(),
        gain: d.gain,
        sigma_h2: d.sigma_h2,
        mse: d.mse,
        estimate: d.estimate,
        covariance_trace: d.covariance_trace,
        update,
        fallback,
    })
}

/// A flight recorded for the firmware: the recording, the decisions the flight made slot by
/// slot (in `f32`, what its replay must equal) and the flight's metrics.
#[derive(Debug, Clone)]
pub struct Flown {
    /// The recording.
    pub recording: Recording,
    /// The flight's own decisions.
    pub decisions: Vec<Decision<f32>>,
    /// The flight's metrics, judged with the true channels.
    pub metrics: Vec<SlotMetrics>,
}

/// The stages in `f32` of a scheme the firmware flies: those whose stages are the on-board ones
/// (ISNC; ISNC-E, which differs by its mission, which the recording carries); an argument error
/// for the others.
pub fn flight_stages(scheme: &Scheme) -> Result<Box<dyn SchemeStages<f32>>> {
    match scheme {
        s if s == &ISNC => Ok(Box::new(Isnc)),
        s if s == &ISNC_SET => Ok(Box::new(IsncSet)),
        s => Err(Error::Argument {
            name: "scheme",
            message: format!("{}: a flight for the firmware flies ISNC or ISNC-E", s.id),
        }),
    }
}

impl Recording {
    /// Flies the closed loop `cfg` on `scenario` with its scheme's stages in `f32`
    /// ([`flight_stages`]: the flight code's arithmetic, the core allocator) and records the
    /// on-board inputs of every slot: the own state the INS reported after the flight and the
    /// echo of the AN beam the allocation chose; with the flight's decisions and metrics.
    pub fn record(scenario: &Scenario, cfg: &RunConfig) -> Result<Flown> {
        let mut stages = flight_stages(cfg.scheme)?;
        if cfg.allocator != Allocator::Core {
            return Err(Error::Argument {
                name: "allocator",
                message: "a flight for the firmware flies the core allocator".into(),
            });
        }
        let mut c = Collect::default();
        let slots = scenario.params().slots;
        let metrics = closed_loop::fly::<f32>(scenario, cfg, &mut *stages, slots, &mut c)?;
        if let Some(e) = c.error {
            return Err(e);
        }
        let mut header = c.header.ok_or_else(|| Error::Argument {
            name: "scenario",
            message: "the closed loop did not start".into(),
        })?;
        header.slots = u32::try_from(c.slots.len()).map_err(|_| Error::Argument {
            name: "slots",
            message: "more than 2^32 slots".into(),
        })?;
        Ok(Flown {
            recording: Self {
                header,
                slots: c.slots,
            },
            decisions: c.decisions,
            metrics,
        })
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
        let set = flight_set(&sc, &ISNC, 0.5, 7, 10);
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

    /// The recording carries the whole configuration: a flight with another bound margin (and
    /// omega) is replayed as it was flown (before the format carried the mission, such a flight
    /// was replayed with margin 1: 0 of its slots as flown past the first served one).
    #[test]
    fn a_flight_with_its_own_mission_replays_as_flown() {
        let text = crate::scenario::preset_text("paper")
            .unwrap()
            .replace("omega = 0.0", "omega = 0.5")
            + "\n[bound]\nmargin = 2.0\n";
        let sc = Scenario::parse(&text, Path::new("m2.toml")).unwrap();
        assert_eq!(sc.mission().bound_margin, 2.0);
        let flown = Recording::record(&sc, &flight_config(&sc, 0.5, sc.seed)).unwrap();
        let m = flown.recording.header.config.mission();
        assert_eq!((m.bound_margin, m.omega), (2.0, 0.5));
        let bytes = flown.recording.to_bytes();
        let back = Recording::from_bytes(&bytes).unwrap();
        let replay = back.replay::<f32>().unwrap();
        assert_eq!(
            crate::firmware::identical(&flown.decisions, &replay),
            sc.params().slots
        );
        assert!(flown.decisions.iter().any(|d| !d.served.is_empty()));
    }

    #[test]
    fn a_closed_loop_run_records_and_decodes_losslessly() {
        let sc = Scenario::preset("paper").unwrap();
        // The whole mission (a shortened one diverges near its end: noticed, not yet explained).
        let cfg = flight_config(&sc, 0.5, sc.seed);
        let flown = Recording::record(&sc, &cfg).unwrap();
        let rec = flown.recording;
        let n = sc.params().slots;
        assert_eq!(rec.slots.len(), n);
        assert_eq!(rec.header.config.mission().look_ahead, 5);
        assert_eq!(rec.header.config.mission().chase, 0.5);
        let bytes = rec.to_bytes();
        assert_eq!(bytes.len(), HEADER_LEN + n * SLOT_LEN);
        let back = Recording::from_bytes(&bytes).unwrap();
        assert_eq!(back, rec);
        assert!(Recording::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        // The start state is the middle of the flight box; slot 1's recorded own state is one
        // slot of flight from it.
        let mid = (sc.params().q_min + sc.params().q_max) * 0.5;
        assert_eq!(rec.header.start.q, mid.map(|x| x as f32));
        // The replay is the flight: the same decisions, bit for bit, in every slot.
        let d = rec.replay::<f32>().unwrap();
        assert_eq!(d, flown.decisions);
        for (d, m) in d.iter().zip(flown.metrics.iter()) {
            let e = d.estimate.map(f64::from);
            assert_eq!([e[0], e[1], e[2]], m.q_e_hat);
        }
    }
}
