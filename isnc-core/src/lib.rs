//! # isnc-core
//!
//! The on-board half of integrated sensing, navigation and communication (ISNC) for a UAV base
//! station (I-UAV) that serves ground users (GUs) while it jams and tracks a mobile eavesdropping UAV
//! (E-UAV) with the echoes of its own artificial noise (AN).
//!
//! `#![no_std]`, no `alloc`, no panics on data paths, fixed sizes. Every numeric routine is generic
//! over the scalar ([`Real`]: `f32` on the flight computer, `f64` on the host for cross-checks).
//!
//! ## One slot
//!
//! The on-board state is made from a validated [`Config`] (Table I, the GU positions, the
//! mission, the tracker and the navigator) and the initial E-UAV estimate; a [`Pipeline`] keeps it
//! with the own state, and runs a slot in two phases around the transmission:
//! [`Pipeline::plan`] gives the flight and the precoders (a [`SlotPlan`]) that the firmware flies
//! and transmits, and [`Pipeline::finish`] takes what the I-UAV received (its INS state after the
//! flight and the echo, a [`Reception`]) and returns the slot's [`Decision`]. Every type a caller
//! needs is reachable from this crate, its vectors and matrices through the re-exported
//! [`nalgebra`] (and [`heapless`], [`num_complex`]), so no version needs pinning by hand.
//!
//! ```
//! use isnc_core::nalgebra::{Matrix6, Vector3, Vector6};
//! use isnc_core::pipeline::{OnBoard, Reception, SlotScratch, Unmetered};
//! use isnc_core::{sensing, Config, Error, Mission, NavConfig, Onboard, OwnState, Params};
//! use isnc_core::{Pipeline, TrackerConfig};
//!
//! # fn main() -> Result<(), Error> {
//! // Table I with three GUs, the paper's mission, tracker and navigator.
//! let mut params = Params::<f32>::table_i();
//! params.users = 3;
//! let users = [
//!     Vector3::new(100.0, 120.0, 0.0),
//!     Vector3::new(380.0, 90.0, 0.0),
//!     Vector3::new(250.0, 420.0, 0.0),
//! ];
//! let tracker = TrackerConfig::paper();
//! let config = Config::new(params, &users, Mission::paper(), tracker, NavConfig::paper())?;
//!
//! // The E-UAV as it really is, flying west at 5 m/s, and the on-board estimate of it (9.8 m
//! // and 1.4 m/s off), with the covariance of 5 m and 1 m/s standard deviations.
//! let eve = Vector6::new(400.0, 300.0, 80.0, -5.0, 0.0, 0.0);
//! let x0 = eve + Vector6::new(6.0, -6.0, 5.0, 1.0, -1.0, 0.0);
//! let p0 = Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0));
//! let onboard = Onboard::new(config, x0, p0)?;
//! let start = OwnState { q: Vector3::new(250.0, 200.0, 60.0), v: Vector3::zeros() };
//! let mut pipeline = Pipeline::new(onboard, start)?;
//!
//! // Phase 1: what to fly and transmit in slot 1.
//! let mut scratch = SlotScratch::new(params);
//! let plan = pipeline.plan(&mut scratch, 1, &mut OnBoard, &mut Unmetered);
//! assert!(plan.allocated && plan.fallback.is_none());
//! assert!(plan.precoders.power() <= params.p_max * 1.0001);
//!
//! // The radio: the I-UAV flies the plan (here exactly) and the E-UAV moves on one slot; the
//! // echo is its noise-free measurement g_n seen from where the I-UAV got to.
//! let own = plan.flight.own();
//! let eve = Vector6::new(395.0, 300.0, 80.0, -5.0, 0.0, 0.0);
//! let echo = sensing::measure(tracker.azimuth, &eve, &own)?;
//!
//! // Phase 2: the EKF update with the echo; the pipeline keeps `own` for slot 2.
//! let rx = Reception { own, echo: Some(echo) };
//! let decision = pipeline.finish(plan, &rx, &mut OnBoard, &mut Unmetered);
//! assert!(decision.update.is_ok() && !decision.has_error());
//! let error = (decision.estimate.fixed_rows::<3>(0) - eve.fixed_rows::<3>(0)).norm();
//! // All three GUs served securely; the echo pulls the estimate from 9.8 m off to 2.4 m, and
//! // Tr C_e from 78 (the initial covariance's) to 15.7.
//! assert_eq!(decision.served.as_slice(), &[0, 1, 2]);
//! assert!(error > 2.3 && error < 2.6, "{error} m");
//! assert!((15.0..16.0).contains(&decision.covariance_trace));
//! assert_eq!(pipeline.own(), &own);
//! # Ok(())
//! # }
//! ```
//!
//! `isnc-core/examples/fly.rs` flies several slots the same way, the world's echo noisy; the
//! firmware (`isnc-firmware-sim`) runs a recorded flight through the same two phases
//! ([`recording::Replay`]). [`Pipeline::run_slot`] is the two phases in one call, with a
//! [`Link`](pipeline::Link) for the transmission.
//!
//! ## Features
//!
//! * `serde`: (de)serialisation of the parameters, the mission and the tracker's configuration
//!   (no_std derive), the host's scenario and slot files.
//! * `defmt`: [`defmt::Format`](https://docs.rs/defmt) for [`Error`], for firmware that logs
//!   with defmt.
//!
//! ## Cost on a Cortex-M4F
//!
//! Each stage of [`Pipeline::plan`] / [`Pipeline::finish`] measured by the firmware
//! (`isnc-firmware-sim`: `f32`, opt-level 3, fat LTO, under QEMU `mps2-an386` with `-icount`):
//! **instructions, not cycles**, and the stack each stage needs below the pipeline's frame. The
//! worst case over the 1 870 slots of 10 recorded closed-loop flights of the `paper` scenario
//! (K = 10 GUs, L = 5; other seeds, lambda values and stress faults), every decision
//! bit-identical to the host's `f32` replay:
//!
//! | stage | median instructions | worst-case instructions | worst-case stack (bytes) |
//! |---|---:|---:|---:|
//! | predict | 1 308 | 1 318 | 464 |
//! | navigate | 7 311 | 17 220 | 1 980 |
//! | wiretap | 445 | 452 | 256 |
//! | bound | 13 000 | 13 260 | 728 |
//! | allocate | 53 949 | 106 182 | 4 760 |
//! | update | 12 016 | 14 931 | 2 800 |
//! | **whole slot** | **89 097** | **141 463** | **4 760** |
//!
//! (ISNC, the paper's ball. ISNC-E, the covariance's set, flies the same pipeline at a median
//! 212 541 and at most 690 745 instructions, over the budget, in 7 240 B of stack;
//! docs/design.md §4.)
//!
//! The whole slot's worst case is that of one slot (not the sum of the stages' worst cases);
//! its stack is the deepest stage's. The pipeline's state ([`Pipeline`]) is ~2 KiB and the
//! slot's work space ([`SlotScratch`](pipeline::SlotScratch)) ~3.8 KiB, both static memory in
//! the firmware. Reproduce with
//!
//! ```text
//! cargo run --release --bin isnc -- firmware-report --recordings 10 --out out/firmware
//! ```
//!
//! (its `report.md` tabulates the first recording; the worst case over all ten is read from the
//! `slot` and `stack` lines of `out/firmware/firmware.log` and `firmware-N.log`: the command is
//! in docs/design.md §5b).
//!
//! ## Modules
//!
//! One module per concept of the paper (equation labels: the LaTeX source of arXiv:2305.12842):
//!
//! * [`params`]: Table I as a validated struct.
//! * [`mission`]: what a run trades (lambda, omega, the look-ahead L, the bound margin).
//! * [`config`]: Table I, the GUs, the mission, the tracker and the navigator as one validated
//!   value, what [`onboard::Onboard`] is made from.
//! * [`state`]: the UAV states alpha_b (own, from the INS) and alpha_e (the E-UAV).
//! * [`array`](mod@array): UPA steering vectors (eq. UPASteeringVector).
//! * [`channel`]: LoS channels and the rates (eq. DownlinkRate, EavesdroppingUAVRate).
//! * [`sensing`]: MF SNR (eq. MFsnr), the measurement function g_n and its Jacobian G_n
//!   (eq. MeasurementModel_I, SensingMatrix).
//! * [`onboard`]: what the I-UAV keeps across slots, and the on-board stages of a slot.
//! * [`pipeline`]: the slot (docs/design.md §2), the one composition of the stages, each metered; a
//!   scheme that differs replaces one stage.
//! * [`recording`]: a recorded flight (host writes, firmware reads), its replay through the
//!   pipeline and the exact decision lines.
//! * [`tracking`]: the constant-velocity EKF (eq. StateEvolution ... CovPosteriorMSEInverse).
//! * [`navigation`]: destination point and multi-step navigation (eq. Navigation_Destination,
//!   NavProblemFormulationII, fallback NavProblemFormulationIII).
//! * [`bound`]: the int8 DNN bound sigma_h^2 on the wiretap-channel prediction error
//!   (Section III-B, Fig. ChannelPredictModel).
//! * [`allocation`]: correlation scheduling and robust zero-forcing precoding (eq.
//!   ProblemFormulation, C3 of the robust resource allocation), fixed-size, no SDP.
#![no_std]
// Two exceptions, each one inline-assembly block of register-only instructions: `scalar_sqrt_f32`
// (the FPU's square root) and `bound::mac4` (the DSP extension's dual multiply-accumulate).
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod allocation;
pub mod array;
pub mod bound;
pub mod channel;
pub mod config;
pub mod error;
mod linalg;
pub mod mission;
pub mod navigation;
pub mod onboard;
pub mod params;
pub mod pipeline;
pub mod recording;
pub mod sensing;
pub mod state;
pub mod tracking;

pub use error::Error;

// What a caller needs at the top level: the configuration's parts, the on-board state and the
// slot.
pub use config::Config;
pub use mission::Mission;
pub use navigation::NavConfig;
pub use onboard::Onboard;
pub use params::Params;
pub use pipeline::{Decision, Pipeline, Reception, SlotPlan};
pub use state::{OwnState, TargetState};
pub use tracking::TrackerConfig;

// The crates whose types appear in the API (vectors and matrices, the decision's served list,
// complex channels): use these re-exports rather than depending on them, so the versions
// always match the core's.
pub use heapless;
pub use nalgebra;
pub use num_complex;

use nalgebra::RealField;

/// Number of ground users the fixed-size core supports at most (Table I: K = 10).
pub const K_MAX: usize = 10;

/// Largest navigation look-ahead L the core supports.
pub const L_MAX: usize = 8;

/// The scalar the core computes in: `f32` on the flight computer, `f64` on the host.
pub trait Real: RealField + Copy {
    /// The constant `x` in this scalar type (rounded for `f32`).
    #[inline]
    fn lit(x: f64) -> Self {
        nalgebra::convert(x)
    }
    /// This value as `f64` (exact for both implementations).
    #[inline]
    fn to_f64(self) -> f64 {
        self.to_subset_unchecked()
    }
    /// sin and cos of a steering phase (|x| <= pi where the arrays use it): libm's `sin_cos`,
    /// except in `f32`, where a short polynomial replaces libm's (which computes in `f64`,
    /// software on the Cortex-M4F; see `array`).
    #[inline]
    fn phase_sin_cos(self) -> (Self, Self) {
        self.sin_cos()
    }
    /// sqrt(x), correctly rounded (IEEE 754 squareRoot; NaN for x < 0). The core's square root:
    /// libm's (`sqrtf` is ~64 instructions in software on the Cortex-M4F), except in `f32` on
    /// a hard-float ARM target, where it is the FPU's `vsqrt.f32` (one instruction). Both round
    /// correctly, so the flight computer and the host's `f32` replay get the same bits.
    #[inline]
    fn root(self) -> Self {
        self.sqrt()
    }
    /// max(self, lo) by a comparison, no libm call (`fmaxf` on the Cortex-M4F, which has no FP
    /// maximum instruction): `lo` where self < lo or self is NaN, else self. The same as
    /// `max` (IEEE maxNum) but for the sign of a zero and a NaN `lo`, which it propagates.
    #[inline]
    fn at_least(self, lo: Self) -> Self {
        if self >= lo {
            self
        } else {
            lo
        }
    }
    /// min(self, hi) by a comparison (see [`Real::at_least`]).
    #[inline]
    fn at_most(self, hi: Self) -> Self {
        if self <= hi {
            self
        } else {
            hi
        }
    }
}

impl Real for f32 {
    #[inline]
    fn phase_sin_cos(self) -> (Self, Self) {
        array::phase_sincos(self)
    }
    #[inline]
    fn root(self) -> Self {
        scalar_sqrt_f32(self)
    }
}

/// `f32` square root: the FPU instruction on a hard-float ARM target (the Cortex-M4F's FPv4-SP
/// computes it correctly rounded, subnormals included), libm's elsewhere.
#[inline(always)]
fn scalar_sqrt_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let bits: u32;
        // SAFETY: the block saves s0, computes in it and restores it (stable Rust has no FP
        // register operands on ARM, so the value passes through core registers); it touches
        // only the 4 bytes it pushes below the stack pointer and no flags. An invalid operand
        // gives the default NaN.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "vpush {{s0}}",
                "vmov s0, {x}",
                "vsqrt.f32 s0, s0",
                "vmov {y}, s0",
                "vpop {{s0}}",
                x = in(reg) x.to_bits(),
                y = lateout(reg) bits,
                options(pure, nomem, preserves_flags)
            );
        }
        f32::from_bits(bits)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        nalgebra::ComplexField::sqrt(x)
    }
}
impl Real for f64 {}

/// `x` in another scalar type: exact from `f32` to `f64`, rounded to nearest from `f64` to
/// `f32`. The one conversion between the host's and the flight code's arithmetic (use it with
/// nalgebra's `map` for vectors and matrices).
#[inline]
pub fn cast<S: Real, T: Real>(x: S) -> T {
    T::lit(x.to_f64())
}

/// `Ok(x)` if `x` is finite, otherwise [`Error::NonFinite`] naming `what`.
#[inline]
pub(crate) fn finite<T: Real>(x: T, what: &'static str) -> Result<T, Error> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::NonFinite { what })
    }
}

#[cfg(test)]
mod tests {
    use super::Real;

    /// `Real::at_least` / `at_most` are `max` / `min` to the bit where neither bound is a NaN
    /// (signed zeros included for these bounds), a NaN value giving the bound.
    #[test]
    fn at_least_and_at_most_are_max_and_min_and_replace_a_nan() {
        let xs = [
            -3.5f32,
            -0.0,
            0.0,
            1e-30,
            2.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        for x in xs {
            for b in [-1.0f32, 0.5, 7.0] {
                assert_eq!(
                    x.at_least(b).to_bits(),
                    x.max(b).to_bits(),
                    "{x} at least {b}"
                );
                assert_eq!(
                    x.at_most(b).to_bits(),
                    x.min(b).to_bits(),
                    "{x} at most {b}"
                );
                assert_eq!(
                    f64::from(x).at_least(f64::from(b)),
                    f64::from(x).max(f64::from(b))
                );
            }
        }
    }

    /// `Real::root` is correctly rounded in `f32` (the contract the Cortex-M4F's `vsqrt.f32`
    /// meets, so firmware and host agree bit for bit): sqrt in `f64` rounded once to `f32` is
    /// correctly rounded (53 >= 2 * 24 + 2 bits), over normal and subnormal inputs.
    #[test]
    fn f32_root_is_correctly_rounded() {
        // 2^18 inputs spread over every binade of the positive finite floats.
        for i in 0u32..1 << 18 {
            let x = f32::from_bits(i.wrapping_mul(0x9e37_79b9) % 0x7f80_0000);
            let expect = (x as f64).sqrt() as f32;
            assert_eq!(x.root().to_bits(), expect.to_bits(), "sqrt({x:e})");
        }
        assert_eq!(0.0f32.root(), 0.0);
        assert!((-1.0f32).root().is_nan());
        assert_eq!(4.0f64.root(), 2.0);
    }
}
