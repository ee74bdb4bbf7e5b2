//! Recordings for the firmware: an `isnc track` run's per-slot inputs (own state, echo) and its
//! scenario (Table I, the GUs, the tracker configuration, alpha_e[0], C_e[0]) in the binary format
//! of [`isnc_core::recording`], and the host's replay of a recording through the same
//! [`Pipeline`] the firmware runs.

use crate::error::{Error, Result};
use crate::output::write_atomic;
use crate::scenario::Scenario;
use crate::track::{TrackOptions, TrackRun};
use isnc_core::pipeline::{Decision, Meter, Pipeline, Unmetered};
use isnc_core::recording::{Header, SlotInput, HEADER_LEN, SLOT_LEN};
use isnc_core::state::OwnState;
use isnc_core::Real;
use isnc_core::K_MAX;
use nalgebra::Vector3;
use std::path::Path;

/// A decoded recording: the header and one input per slot.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Scenario and initial estimate.
    pub header: Header,
    /// Slots 1..=N.
    pub slots: Vec<SlotInput>,
}

fn f32_of(v: &Vector3<f64>) -> Vector3<f32> {
    v.map(|x| x as f32)
}

impl Recording {
    /// The inputs of `run` (an `isnc track` run of `scenario` with `opts`), rounded to `f32`.
    pub fn from_track(scenario: &Scenario, opts: TrackOptions, run: &TrackRun) -> Result<Self> {
        let mut params = scenario.params;
        params.chase = opts.chase;
        params.validate()?;
        let mut users = [Vector3::zeros(); K_MAX];
        for (u, s) in users.iter_mut().zip(scenario.users.iter()) {
            *u = f32_of(s);
        }
        let slots = run
            .slots
            .iter()
            .map(|s| {
                Ok(SlotInput {
                    n: u32::try_from(s.n).map_err(|_| Error::Argument {
                        name: "slots",
                        message: "more than 2^32 slots".into(),
                    })?,
                    own: OwnState {
                        q: f32_of(&s.own.q),
                        v: f32_of(&s.own.v),
                    },
                    echo: s.z.map(|z| z.map(|x| x as f32)),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            header: Header {
                slots: slots.len() as u32,
                params: params.cast(),
                users,
                tracker: scenario.tracker.cast(),
                x0: run.x0.map(|x| x as f32),
                p0: run.p0.map(|x| x as f32),
            },
            slots,
        })
    }

    /// Runs `isnc track` in `f32` (the firmware's arithmetic) and records its inputs.
    pub fn record(scenario: &Scenario, opts: TrackOptions) -> Result<(Self, TrackRun)> {
        let run = TrackRun::run::<f32>(scenario, opts)?;
        Ok((Self::from_track(scenario, opts, &run)?, run))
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

    /// Replays the recording through the [`Pipeline`] in scalar `T` with `meter`: the firmware's
    /// computation on the host. One decision per slot.
    pub fn replay_metered<T: Real, M: Meter>(&self, meter: &mut M) -> Result<Vec<Decision<T>>> {
        let mut p = Pipeline::<T>::new(&self.header)?;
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
    fn a_track_run_records_and_decodes_losslessly() {
        let sc = Scenario::preset("paper").unwrap();
        let mut sc_short = sc.clone();
        sc_short.params.slots = 12;
        let opts = TrackOptions {
            chase: 0.5,
            seed: 3,
            look_ahead: 5,
        };
        let (rec, run) = Recording::record(&sc_short, opts).unwrap();
        assert_eq!(rec.slots.len(), 12);
        let bytes = rec.to_bytes();
        assert_eq!(bytes.len(), HEADER_LEN + 12 * SLOT_LEN);
        let back = Recording::from_bytes(&bytes).unwrap();
        assert_eq!(back, rec);
        assert!(Recording::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        // The recorded inputs are the run's, rounded to f32.
        for (s, r) in rec.slots.iter().zip(run.slots.iter()) {
            assert_eq!(s.own.q, r.own.q.map(|x| x as f32));
            assert_eq!(s.echo.is_some(), r.z.is_some());
        }
        // The replay follows the run's track: the run aimed its beam from the f32 prediction in
        // f64, the replay in f32, so they agree to f32 rounding, not bit for bit.
        let d = rec.replay::<f32>().unwrap();
        for (d, r) in d.iter().zip(run.slots.iter()) {
            let diff = (d.estimate.map(f64::from) - r.estimate).norm();
            assert!(diff < 1e-2, "slot {}: {diff}", r.n);
        }
    }
}
