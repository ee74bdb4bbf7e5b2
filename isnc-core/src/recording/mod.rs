//! A recorded scenario: the inputs the flight code sees, slot by slot, in a compact little-endian
//! binary format. The host writes it from a simulated flight (own state from the INS, the echo
//! measurement or a missed detection); the firmware reads it (over semihosting under QEMU) and
//! runs the per-slot pipeline ([`crate::pipeline`]) on it, so the host can replay the same bytes
//! through the same code and compare the decisions, with each other and with the flight's own.
//!
//! # Format (version 5)
//!
//! All integers are `u32` and all reals `f32`, little-endian, 4-byte aligned; no padding.
//!
//! **Header** ([`HEADER_LEN`] = 612 bytes): the whole [`Config`] the flight flew with, the
//! initial estimate and the start state.
//!
//! | offset | field |
//! |-------:|-------|
//! | 0 | magic `b"ISNCREC\0"` ([`MAGIC`]) |
//! | 8 | format version `u32` ([`VERSION`]) |
//! | 12 | number of slots N `u32` |
//! | 16 | [`Params`]: every field of Table I in the order of its one list ([`crate::params`]), counts (`users`, `slots`) as `u32`, vectors as x, y, z (30 words) |
//! | 136 | GU positions q_k, [`K_MAX`] x (x, y, z) (30 words; entries past `users` are zero) |
//! | 256 | [`Mission`]: `chase`, `omega`, `look_ahead` `u32`, `bound_margin`, `bound_input` `u32` (0 = the covariance, 1 = the paper's diagonal), `uncertainty` `u32` (0 = the paper's ball, 1 = the covariance's set) (6 words) |
//! | 280 | [`TrackerConfig`]: `model` `u32` (0 = constant velocity, 1 = IMM, 2 = GPB1), `process_noise`\[6\], `azimuth` (0 = full, 1 = printed sine), `noise_geometry` (0 = predicted, 1 = measured-clamped), gate flag (0/1), `gate` (0 without a gate), `inflation`, `max_rejections` `u32`, `iterations` `u32`, loss flag (0/1), `lost_position_trace` (0 without), `reinit_snr`, then the [`ImmConfig`]: `quiet_noise`\[6\], `jump_variance`\[3\], `switch_prob`, `stay_prob` (all 0 under the constant-velocity model), the test-ratio widening flag (0/1) and `nis_widening` (0 without) (30 words) |
//! | 400 | initial estimate alpha_e\[0\] (6 words) |
//! | 424 | initial covariance C_e\[0\], 6 x 6 column-major (36 words) |
//! | 568 | [`NavConfig`]: `omega_c3`, `omega_c4`, `max_iterations` `u32`, tolerance flag (0: 16 machine epsilons of the arithmetic, 1: given), `tolerance` (5 words) |
//! | 588 | start own state alpha_b\[0\] = (q_b\[0\], v_b\[0\]), where slot 1 navigates from (6 words) |
//!
//! Version 5 carries the uncertainty set the allocation is robust over (ISNC-E flies on the
//! board); version 4 carries the mission (lambda and omega left the parameters, the look-ahead left
//! the navigation configuration, and the bound margin was missing: a flight with another
//! margin was replayed with 1); version 3 added the IMM, version 2 the navigation and the
//! start state.
//!
//! **Slot record** ([`SLOT_LEN`] = 48 bytes), N of them after the header:
//!
//! | offset | field |
//! |-------:|-------|
//! | 0 | slot index n `u32` (1-based) |
//! | 4 | own position q_b\[n\] (3 words) from the INS after slot n's flight: the update of slot n uses it, navigation of slot n + 1 plans from it |
//! | 16 | own velocity v_b\[n\] (3 words) |
//! | 28 | echo flag `u32` (0 = missed detection, 1 = echo) |
//! | 32 | measurement beta_e\[n\] = \[r, r_dot, azimuth, sin(phi)\] (4 words; zero without an echo) |
//!
//! The decision lines the firmware prints are in [`line`](mod@line); the replay of a recording through the
//! pipeline in [`replay`].
//!
//! Decoding never panics: a short buffer, a wrong magic or version, an undefined enum code or a
//! non-finite real is an [`Error::Recording`], and the configuration is validated as
//! [`Config::new`] validates it.

pub mod line;
pub mod replay;

pub use line::parse_exact_real;
pub use replay::Replay;

use crate::bound::BoundInput;
use crate::config::Config;
use crate::mission::{Mission, Uncertainty};
use crate::navigation::NavConfig;
use crate::params::{Params, Visit};
use crate::sensing::AzimuthModel;
use crate::state::{OwnState, TargetState};
use crate::tracking::{ImmConfig, Measurement, NoiseGeometry, TrackerConfig, TrackerModel};
use crate::{Error, K_MAX};
use nalgebra::{Matrix6, Vector3, Vector4, Vector6};

/// First 8 bytes of every recording.
pub const MAGIC: [u8; 8] = *b"ISNCREC\0";
/// Format version this module reads and writes.
pub const VERSION: u32 = 5;
/// Length of the header in bytes.
pub const HEADER_LEN: usize = 16 + 4 * (30 + 3 * K_MAX + 6 + 30 + 6 + 36 + 5 + 6);
/// Length of one slot record in bytes.
pub const SLOT_LEN: usize = 4 * 12;

/// The scenario part of a recording: everything the pipeline needs before slot 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    /// Number of slot records that follow.
    pub slots: u32,
    /// The configuration the flight flew with (Table I, GUs, mission, tracker, navigator).
    pub config: Config<f32>,
    /// Initial estimate alpha_e\[0\].
    pub x0: TargetState<f32>,
    /// Initial covariance C_e\[0\].
    pub p0: Matrix6<f32>,
    /// The own state alpha_b\[0\] slot 1 navigates from.
    pub start: OwnState<f32>,
}

/// What the flight code receives in slot n: its own state from the INS and the echo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotInput {
    /// Slot index n (1-based).
    pub n: u32,
    /// I-UAV state alpha_b\[n\] = (q_b\[n\], v_b\[n\]).
    pub own: OwnState<f32>,
    /// The echo measurement beta_e\[n\], or `None` for a missed detection.
    pub echo: Option<Measurement<f32>>,
}

fn bad(reason: &'static str) -> Error {
    Error::Recording { reason }
}

/// Little-endian reader over a byte slice; every read is bounds-checked.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn word(&mut self) -> Result<[u8; 4], Error> {
        let end = self.pos + 4;
        let w = self
            .buf
            .get(self.pos..end)
            .and_then(|s| <[u8; 4]>::try_from(s).ok())
            .ok_or(bad("truncated"))?;
        self.pos = end;
        Ok(w)
    }

    fn u32(&mut self) -> Result<u32, Error> {
        Ok(u32::from_le_bytes(self.word()?))
    }

    fn f32(&mut self) -> Result<f32, Error> {
        let x = f32::from_le_bytes(self.word()?);
        if x.is_finite() {
            Ok(x)
        } else {
            Err(bad("a real is not finite"))
        }
    }

    fn vec3(&mut self) -> Result<Vector3<f32>, Error> {
        Ok(Vector3::new(self.f32()?, self.f32()?, self.f32()?))
    }

    fn flag(&mut self, what: &'static str) -> Result<bool, Error> {
        match self.u32()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(bad(what)),
        }
    }
}

/// Little-endian writer into a fixed buffer; the layout tests check every byte is written.
struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn bytes(&mut self, b: &[u8]) {
        let end = self.pos + b.len();
        if let Some(dst) = self.buf.get_mut(self.pos..end) {
            dst.copy_from_slice(b);
        }
        self.pos = end;
    }

    fn u32(&mut self, x: u32) {
        self.bytes(&x.to_le_bytes());
    }

    fn f32(&mut self, x: f32) {
        self.bytes(&x.to_le_bytes());
    }

    fn reals<'b>(&mut self, xs: impl IntoIterator<Item = &'b f32>) {
        for x in xs {
            self.f32(*x);
        }
    }
}

/// A count that must fit a `u32` field.
fn count(x: usize) -> u32 {
    u32::try_from(x).unwrap_or(u32::MAX)
}

/// The fields of Table I read in the list's order ([`Params::visit`]); the first failure is
/// kept.
struct ReadParams<'r, 'a> {
    r: &'r mut Reader<'a>,
    error: Option<Error>,
}

impl Visit<f32> for ReadParams<'_, '_> {
    fn count(&mut self, x: &mut usize) {
        match self.r.u32() {
            Ok(v) => *x = v as usize,
            Err(e) => {
                self.error.get_or_insert(e);
            }
        }
    }

    fn real(&mut self, x: &mut f32) {
        match self.r.f32() {
            Ok(v) => *x = v,
            Err(e) => {
                self.error.get_or_insert(e);
            }
        }
    }
}

impl Visit<f32> for Writer<'_> {
    fn count(&mut self, x: &mut usize) {
        self.u32(count(*x));
    }

    fn real(&mut self, x: &mut f32) {
        self.f32(*x);
    }
}

impl Header {
    /// The header's bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut out = [0u8; HEADER_LEN];
        let mut w = Writer::new(&mut out);
        let c = &self.config;
        w.bytes(&MAGIC);
        w.u32(VERSION);
        w.u32(self.slots);
        let mut params = *c.params();
        params.visit(&mut w);
        for u in c.users() {
            w.reals(u.iter());
        }
        let m = c.mission();
        w.f32(m.chase);
        w.f32(m.omega);
        w.u32(count(m.look_ahead));
        w.f32(m.bound_margin);
        w.u32(match m.bound_input {
            BoundInput::Covariance => 0,
            BoundInput::Paper => 1,
        });
        w.u32(match m.uncertainty {
            Uncertainty::Ball => 0,
            Uncertainty::Ellipsoid => 1,
        });
        let t = c.tracker();
        w.u32(match t.model {
            TrackerModel::ConstantVelocity => 0,
            TrackerModel::Imm(_) => 1,
            TrackerModel::Gpb1(_) => 2,
        });
        w.reals(t.process_noise.iter());
        w.u32(match t.azimuth {
            AzimuthModel::Full => 0,
            AzimuthModel::PrintedSine => 1,
        });
        w.u32(match t.noise_geometry {
            NoiseGeometry::Predicted => 0,
            NoiseGeometry::MeasuredClamped => 1,
        });
        w.u32(u32::from(t.gate.is_some()));
        w.f32(t.gate.unwrap_or(0.0));
        w.f32(t.inflation);
        w.u32(t.max_rejections);
        w.u32(t.iterations);
        w.u32(u32::from(t.lost_position_trace.is_some()));
        w.f32(t.lost_position_trace.unwrap_or(0.0));
        w.f32(t.reinit_snr);
        let imm = match t.model {
            TrackerModel::Imm(c) | TrackerModel::Gpb1(c) => c,
            TrackerModel::ConstantVelocity => ImmConfig {
                quiet_noise: Vector6::zeros(),
                jump_variance: Vector3::zeros(),
                switch_prob: 0.0,
                stay_prob: 0.0,
            },
        };
        w.reals(imm.quiet_noise.iter());
        w.reals(imm.jump_variance.iter());
        w.f32(imm.switch_prob);
        w.f32(imm.stay_prob);
        w.u32(u32::from(t.nis_widening.is_some()));
        w.f32(t.nis_widening.unwrap_or(0.0));
        w.reals(self.x0.iter());
        w.reals(self.p0.iter());
        let nav = c.navigation();
        w.f32(nav.omega_c3);
        w.f32(nav.omega_c4);
        w.u32(nav.max_iterations);
        w.u32(u32::from(nav.tolerance.is_some()));
        w.f32(nav.tolerance.unwrap_or(0.0));
        w.reals(self.start.q.iter());
        w.reals(self.start.v.iter());
        out
    }

    /// Decodes a header; the configuration is validated ([`Config::new`]).
    pub fn decode(bytes: &[u8; HEADER_LEN]) -> Result<Self, Error> {
        let mut r = Reader::new(bytes);
        let magic = [r.word()?, r.word()?];
        if magic[0] != MAGIC[..4] || magic[1] != MAGIC[4..] {
            return Err(bad("not an isnc recording (magic)"));
        }
        if r.u32()? != VERSION {
            return Err(bad("unsupported format version"));
        }
        let slots = r.u32()?;
        let mut params = Params::table_i();
        let mut fields = ReadParams {
            r: &mut r,
            error: None,
        };
        params.visit(&mut fields);
        if let Some(e) = fields.error {
            return Err(e);
        }
        let mut users = [Vector3::zeros(); K_MAX];
        for u in users.iter_mut() {
            *u = r.vec3()?;
        }
        let mission = Mission {
            chase: r.f32()?,
            omega: r.f32()?,
            look_ahead: r.u32()? as usize,
            bound_margin: r.f32()?,
            bound_input: match r.u32()? {
                0 => BoundInput::Covariance,
                1 => BoundInput::Paper,
                _ => return Err(bad("unknown bound input")),
            },
            uncertainty: match r.u32()? {
                0 => Uncertainty::Ball,
                1 => Uncertainty::Ellipsoid,
                _ => return Err(bad("unknown uncertainty set")),
            },
        };
        let model_code = r.u32()?;
        let mut process_noise = Vector6::zeros();
        for q in process_noise.iter_mut() {
            *q = r.f32()?;
        }
        let azimuth = match r.u32()? {
            0 => AzimuthModel::Full,
            1 => AzimuthModel::PrintedSine,
            _ => return Err(bad("unknown azimuth model")),
        };
        let noise_geometry = match r.u32()? {
            0 => NoiseGeometry::Predicted,
            1 => NoiseGeometry::MeasuredClamped,
            _ => return Err(bad("unknown noise geometry")),
        };
        let gated = r.flag("gate flag is neither 0 nor 1")?;
        let gate = r.f32()?;
        let mut tracker = TrackerConfig {
            model: TrackerModel::ConstantVelocity,
            process_noise,
            azimuth,
            noise_geometry,
            gate: gated.then_some(gate),
            nis_widening: None,
            inflation: r.f32()?,
            max_rejections: r.u32()?,
            iterations: r.u32()?,
            lost_position_trace: {
                let on = r.flag("loss flag is neither 0 nor 1")?;
                let t = r.f32()?;
                on.then_some(t)
            },
            reinit_snr: r.f32()?,
        };
        let mut quiet_noise = Vector6::zeros();
        for q in quiet_noise.iter_mut() {
            *q = r.f32()?;
        }
        let imm = ImmConfig {
            quiet_noise,
            jump_variance: r.vec3()?,
            switch_prob: r.f32()?,
            stay_prob: r.f32()?,
        };
        tracker.model = match model_code {
            0 => TrackerModel::ConstantVelocity,
            1 => TrackerModel::Imm(imm),
            2 => TrackerModel::Gpb1(imm),
            _ => return Err(bad("unknown tracker model")),
        };
        let widened = r.flag("widening flag is neither 0 nor 1")?;
        let widening = r.f32()?;
        tracker.nis_widening = widened.then_some(widening);
        let mut x0 = Vector6::zeros();
        for x in x0.iter_mut() {
            *x = r.f32()?;
        }
        let mut p0 = Matrix6::zeros();
        for x in p0.iter_mut() {
            *x = r.f32()?;
        }
        let navigation = NavConfig {
            omega_c3: r.f32()?,
            omega_c4: r.f32()?,
            max_iterations: r.u32()?,
            tolerance: {
                let given = r.flag("tolerance flag is neither 0 nor 1")?;
                let t = r.f32()?;
                given.then_some(t)
            },
        };
        let start = OwnState {
            q: r.vec3()?,
            v: r.vec3()?,
        };
        let users = users.get(..params.users).ok_or(Error::InvalidParameter {
            field: "users",
            reason: "must be between 1 and K_MAX = 10",
        })?;
        Ok(Self {
            slots,
            config: Config::new(params, users, mission, tracker, navigation)?,
            x0,
            p0,
            start,
        })
    }
}

impl SlotInput {
    /// The record's bytes.
    pub fn encode(&self) -> [u8; SLOT_LEN] {
        let mut out = [0u8; SLOT_LEN];
        let mut w = Writer::new(&mut out);
        w.u32(self.n);
        w.reals(self.own.q.iter());
        w.reals(self.own.v.iter());
        w.u32(u32::from(self.echo.is_some()));
        w.reals(self.echo.unwrap_or_else(Vector4::zeros).iter());
        out
    }

    /// Decodes one slot record.
    pub fn decode(bytes: &[u8; SLOT_LEN]) -> Result<Self, Error> {
        let mut r = Reader::new(bytes);
        let n = r.u32()?;
        let own = OwnState {
            q: r.vec3()?,
            v: r.vec3()?,
        };
        let has_echo = r.flag("echo flag is neither 0 nor 1")?;
        let z = Vector4::new(r.f32()?, r.f32()?, r.f32()?, r.f32()?);
        Ok(Self {
            n,
            own,
            echo: has_echo.then_some(z),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(tracker: TrackerConfig<f32>) -> Config<f32> {
        let params = Params::<f32>::table_i();
        let users: [Vector3<f32>; K_MAX] =
            core::array::from_fn(|k| Vector3::new(10.0 * k as f32, 400.0 - 7.5 * k as f32, 0.0));
        let mission = Mission {
            chase: 0.25,
            omega: 0.5,
            look_ahead: 3,
            bound_margin: 2.0,
            bound_input: BoundInput::Paper,
            uncertainty: Uncertainty::Ellipsoid,
        };
        Config::new(params, &users, mission, tracker, NavConfig::paper()).unwrap()
    }

    fn header() -> Header {
        let mut tracker = TrackerConfig::paper();
        tracker.azimuth = AzimuthModel::PrintedSine;
        let mut p0 = Matrix6::from_fn(|i, j| 0.01 * (i + 2 * j) as f32);
        p0 = p0 + p0.transpose() + Matrix6::identity() * 25.0;
        Header {
            slots: 3,
            config: config(tracker),
            x0: Vector6::new(100.0, 120.0, 50.0, 5.0, -1.0, 0.25),
            p0,
            start: OwnState {
                q: Vector3::new(250.0, 250.0, 75.0),
                v: Vector3::new(0.5, -0.25, 0.0),
            },
        }
    }

    #[test]
    fn layout_lengths_match_the_documented_offsets() {
        assert_eq!(HEADER_LEN, 612);
        assert_eq!(SLOT_LEN, 48);
        // The writer fills exactly the fixed buffers (a short layout would leave zeros at the
        // end, a long one would be cut): every documented offset holds its field.
        let h = header();
        let b = h.encode();
        let c = &h.config;
        assert_eq!(&b[..8], b"ISNCREC\0");
        assert_eq!(&b[8..12], &5u32.to_le_bytes());
        assert_eq!(&b[16..20], &10u32.to_le_bytes());
        assert_eq!(&b[132..136], &c.params().c_phi.to_le_bytes());
        assert_eq!(&b[136 + 12..136 + 16], &c.users()[1].x.to_le_bytes());
        assert_eq!(&b[256..260], &0.25f32.to_le_bytes());
        assert_eq!(&b[264..268], &3u32.to_le_bytes());
        assert_eq!(&b[268..272], &2.0f32.to_le_bytes());
        assert_eq!(&b[272..276], &1u32.to_le_bytes());
        assert_eq!(&b[276..280], &1u32.to_le_bytes());
        assert_eq!(&b[280..284], &0u32.to_le_bytes());
        assert_eq!(&b[284..288], &c.tracker().process_noise[0].to_le_bytes());
        // No test-ratio widening: flag 0, threshold 0.
        assert_eq!(&b[392..400], &[0u8; 8]);
        assert_eq!(&b[400..404], &h.x0[0].to_le_bytes());
        assert_eq!(&b[564..568], &h.p0[(5, 5)].to_le_bytes());
        assert_eq!(&b[568..572], &10.0f32.to_le_bytes());
        assert_eq!(&b[580..584], &0u32.to_le_bytes());
        assert_eq!(&b[588..592], &h.start.q.x.to_le_bytes());
        assert_eq!(&b[HEADER_LEN - 4..], &h.start.v.z.to_le_bytes());
        let s = SlotInput {
            n: 7,
            own: OwnState {
                q: Vector3::new(1.0, 2.0, 3.0),
                v: Vector3::new(4.0, 5.0, 6.0),
            },
            echo: Some(Vector4::new(7.0, 8.0, 9.0, 10.0)),
        };
        let b = s.encode();
        assert_eq!(&b[SLOT_LEN - 4..], &10.0f32.to_le_bytes());
        assert_eq!(&b[28..32], &1u32.to_le_bytes());
    }

    #[test]
    fn header_and_slots_round_trip_bit_exactly() {
        let h = header();
        assert_eq!(Header::decode(&h.encode()).unwrap(), h);
        let mut h2 = h;
        let mut t = *h.config.tracker();
        t.gate = None;
        t.noise_geometry = NoiseGeometry::MeasuredClamped;
        h2.config = config(t);
        assert_eq!(Header::decode(&h2.encode()).unwrap(), h2);
        // The IMM's parameters round-trip too, and its code is 1.
        h2.config = config(TrackerConfig::paper_imm());
        let b = h2.encode();
        assert_eq!(&b[280..284], &1u32.to_le_bytes());
        assert_eq!(Header::decode(&b).unwrap(), h2);
        // GPB1 (code 2) and the test-ratio widening too.
        let mut t = TrackerConfig::paper_imm();
        if let TrackerModel::Imm(c) = t.model {
            t.model = TrackerModel::Gpb1(c);
        }
        t.nis_widening = Some(9.5);
        h2.config = config(t);
        let b = h2.encode();
        assert_eq!(&b[280..284], &2u32.to_le_bytes());
        assert_eq!(Header::decode(&b).unwrap(), h2);
        for echo in [None, Some(Vector4::new(123.25, -0.5, 3.1, -0.9))] {
            let s = SlotInput {
                n: 42,
                own: OwnState {
                    q: Vector3::new(250.0, 251.5, 75.125),
                    v: Vector3::new(-1.0, 0.1, 1e-7),
                },
                echo,
            };
            assert_eq!(SlotInput::decode(&s.encode()).unwrap(), s);
        }
    }

    #[test]
    fn corrupt_recordings_are_typed_errors() {
        let good = header().encode();
        let mut b = good;
        b[0] = b'X';
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        let mut b = good;
        b[8] = 1;
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // users = 0 fails the parameter validation, naming the field.
        let mut b = good;
        b[16..20].copy_from_slice(&0u32.to_le_bytes());
        assert!(matches!(
            Header::decode(&b),
            Err(Error::InvalidParameter { field: "users", .. })
        ));
        // users = 11 too (not a panic on the positions' slice).
        b[16..20].copy_from_slice(&11u32.to_le_bytes());
        assert!(matches!(
            Header::decode(&b),
            Err(Error::InvalidParameter { field: "users", .. })
        ));
        // A NaN initial estimate.
        let mut b = good;
        b[400..404].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // An undefined azimuth code.
        let mut b = good;
        b[308..312].copy_from_slice(&5u32.to_le_bytes());
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // An undefined tracker model code.
        let mut b = good;
        b[280..284].copy_from_slice(&3u32.to_le_bytes());
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // An undefined bound input code.
        let mut b = good;
        b[272..276].copy_from_slice(&2u32.to_le_bytes());
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // An undefined uncertainty set code.
        let mut b = good;
        b[276..280].copy_from_slice(&2u32.to_le_bytes());
        assert!(matches!(Header::decode(&b), Err(Error::Recording { .. })));
        // A bound margin of 0 fails the mission's validation, naming the field.
        let mut b = good;
        b[268..272].copy_from_slice(&0f32.to_le_bytes());
        assert!(matches!(
            Header::decode(&b),
            Err(Error::InvalidParameter {
                field: "bound_margin",
                ..
            })
        ));
        // A look-ahead beyond L_MAX fails the mission's validation, naming the field.
        let mut b = good;
        b[264..268].copy_from_slice(&9u32.to_le_bytes());
        assert!(matches!(
            Header::decode(&b),
            Err(Error::InvalidParameter {
                field: "look_ahead",
                ..
            })
        ));
        let mut s = SlotInput {
            n: 1,
            own: OwnState {
                q: Vector3::zeros(),
                v: Vector3::zeros(),
            },
            echo: None,
        }
        .encode();
        s[28] = 3;
        assert!(matches!(
            SlotInput::decode(&s),
            Err(Error::Recording { .. })
        ));
    }
}
