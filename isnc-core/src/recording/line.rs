//! The decision line: one slot's [`Decision`] as space-separated `key=value` tokens, with every
//! real either in `{}` format ([`Decision`]'s `Display`) or as its IEEE-754 bits
//! ([`Decision::exact`], what the firmware prints: equal text is equal bits, and no float
//! formatting is linked), and [`parse_exact_real`] to read the bits back.
//!
//! `n=.. nav=.. update=.. nis=.. snr=.. gain=.. sigma2=.. mse=.. tr=.. est=x,y,z,vx,vy,vz
//! accel=.. served=..`, unset outputs as `-`; after a core error `update=error` and/or, last,
//! `error=<stage>:<message>` (the fallback first, then the update's).

use crate::navigation::NavMode;
use crate::pipeline::Decision;
use crate::Real;
use core::fmt;

fn mode_name(mode: NavMode) -> &'static str {
    match mode {
        NavMode::Strict => "strict",
        NavMode::Penalized => "penalized",
        NavMode::Braking => "braking",
    }
}

fn list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, xs: impl Iterator<Item = T>) -> fmt::Result {
    let mut first = true;
    for x in xs {
        if !first {
            f.write_str(",")?;
        }
        first = false;
        write!(f, "{x}")?;
    }
    if first {
        f.write_str("-")?;
    }
    Ok(())
}

/// A real printed by its bits: `nan`, or the IEEE-754 bits in hex (`0x` and 8 digits when the
/// value is an `f32`, 16 digits of the `f64` otherwise). Exact, and needs no float formatting.
#[derive(Debug, Clone, Copy)]
struct Bits<T>(T);

impl<T: Real> fmt::Display for Bits<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = self.0.to_f64();
        if d.is_nan() {
            return f.write_str("nan");
        }
        let s = d as f32;
        if f64::from(s) == d {
            write!(f, "0x{:08x}", s.to_bits())
        } else {
            write!(f, "0x{:016x}", d.to_bits())
        }
    }
}

/// Parses a real of [`Decision::exact`]'s format (`nan`, `0x` + 8 hex digits of `f32` bits or 16
/// of `f64` bits); `None` for anything else.
pub fn parse_exact_real(text: &str) -> Option<f64> {
    if text == "nan" {
        return Some(f64::NAN);
    }
    let hex = text.strip_prefix("0x")?;
    match hex.len() {
        8 => u32::from_str_radix(hex, 16)
            .ok()
            .map(|b| f64::from(f32::from_bits(b))),
        16 => u64::from_str_radix(hex, 16).ok().map(f64::from_bits),
        _ => None,
    }
}

fn opt<T: fmt::Display>(f: &mut fmt::Formatter<'_>, x: &Option<T>) -> fmt::Result {
    match x {
        Some(x) => write!(f, "{x}"),
        None => f.write_str("-"),
    }
}

/// The decision line with reals in `{}` format (for `f32` the shortest representation that
/// parses back to the same bits, so equal text means equal bits).
impl<T: Real + fmt::Display, E: fmt::Display> fmt::Display for Decision<T, E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_line(self, f, |x| x)
    }
}

/// [`Decision::exact`]: the decision line with every real as its bits.
#[derive(Debug, Clone, Copy)]
pub struct Exact<'a, T: Real, E = crate::Error>(&'a Decision<T, E>);

impl<T: Real, E: fmt::Display> fmt::Display for Exact<'_, T, E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_line(self.0, f, Bits)
    }
}

impl<T: Real, E: fmt::Display> Decision<T, E> {
    /// The decision line of `Display` with every real as its bits ([`parse_exact_real`] reads
    /// them back): what the firmware prints, since equal text is then equal bits by
    /// construction, and it links no float formatting (~18 KiB of flash on the Cortex-M4F).
    pub fn exact(&self) -> Exact<'_, T, E> {
        Exact(self)
    }
}

fn write_line<T: Real, E: fmt::Display, R: fmt::Display>(
    d: &Decision<T, E>,
    f: &mut fmt::Formatter<'_>,
    real: impl Fn(T) -> R,
) -> fmt::Result {
    write!(f, "n={} nav={} update=", d.n, mode_name(d.nav_mode))?;
    let (nis, snr) = match &d.update {
        Ok(r) => {
            f.write_str(r.kind.name())?;
            (r.nis, r.snr)
        }
        Err(_) => {
            f.write_str("error")?;
            (T::zero(), T::zero())
        }
    };
    write!(
        f,
        " nis={} snr={} gain={} sigma2=",
        real(nis),
        real(snr),
        real(d.gain)
    )?;
    opt(f, &d.sigma_h2.map(&real))?;
    f.write_str(" mse=")?;
    opt(f, &d.mse.map(&real))?;
    write!(f, " tr={} est=", real(d.covariance_trace))?;
    list(f, d.estimate.iter().map(|x| real(*x)))?;
    f.write_str(" accel=")?;
    list(f, d.acceleration.iter().map(|x| real(*x)))?;
    f.write_str(" served=")?;
    list(f, d.served.iter())?;
    if let Some((stage, e)) = &d.fallback {
        write!(f, " error={}:{e}", stage.name())?;
    }
    if let Err(e) = &d.update {
        write!(f, " error=update:{e}")?;
    }
    Ok(())
}
