//! # isnc-core
//!
//! The on-board half of integrated sensing, navigation and communication (ISNC) for a UAV base
//! station (I-UAV) that serves ground users (GUs) while it jams and tracks a mobile eavesdropping UAV
//! (E-UAV) with the echoes of its own artificial noise (AN).
//!
//! `#![no_std]`, no `alloc`, no panics on data paths, fixed sizes. Every numeric routine is generic
//! over the scalar ([`Real`]: `f32` on the flight computer, `f64` on the host for cross-checks).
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
#![warn(missing_docs)]

pub mod allocation;
pub mod array;
pub mod bound;
pub mod channel;
pub mod config;
pub mod error;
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
