//! Stack high-water mark from the painted stack: cortex-m-rt's `paint-stack` feature fills the
//! region between `_stack_end` (the end of static RAM) and `_stack_start` (the initial stack
//! pointer) with [`cortex_m_rt::STACK_PAINT_VALUE`] before `main`; the lowest word that no longer
//! holds the paint marks the deepest the stack has been.

use cortex_m_rt::STACK_PAINT_VALUE;

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// Bytes of stack used so far (the deepest point reached since reset).
pub fn peak_bytes() -> usize {
    // Only the addresses of the linker-script symbols are taken, never their values.
    let top = (&raw const _stack_start) as usize;
    let bottom = (&raw const _stack_end) as usize;
    let mut p = bottom;
    while p < top {
        // SAFETY: [bottom, top) is the stack region of RAM (4-byte aligned, checked by the linker
        // script); words below the stack pointer are only ever written by this program's own stack
        // frames, so reading them races with nothing.
        let w = unsafe { core::ptr::read_volatile(p as *const u32) };
        if w != STACK_PAINT_VALUE {
            break;
        }
        p += 4;
    }
    top - p
}

/// Bytes of stack in use when the stack pointer is at `address` (0 above the stack).
pub fn depth_of(address: usize) -> usize {
    ((&raw const _stack_start) as usize).saturating_sub(address)
}

/// Stack depth of one call: the region below the caller's stack pointer is painted again
/// (interrupts masked, so no exception frame lands in it meanwhile), the call runs, and the lowest
/// scrubbed word gives its depth. The first [`Probe::GUARD`] bytes below the stack pointer are not
/// painted (the painting code's own frame), so depths below that read as `GUARD`.
pub struct Probe {
    window: usize,
}

impl Probe {
    /// Bytes right below the stack pointer left unpainted.
    pub const GUARD: usize = 256;

    /// A probe that paints (and so can measure) up to `window` bytes below the stack pointer.
    pub fn new(window: usize) -> Self {
        Self { window }
    }

    /// Runs `f` and returns its result and the stack it used below the caller (bytes), or
    /// `None` if it went past the painted window.
    #[inline(always)]
    pub fn measure<R>(&self, f: impl FnOnce() -> R) -> (R, Option<usize>) {
        let sp = cortex_m::register::msp::read() as usize;
        let bottom = (&raw const _stack_end) as usize;
        let top = (sp - Self::GUARD) & !3;
        let floor = top.saturating_sub(self.window).max(bottom);
        cortex_m::interrupt::free(|_| {
            let mut p = floor;
            while p < top {
                // SAFETY: [floor, top) lies below the stack pointer minus a guard for this
                // loop's frame, inside the stack region: no live data is there, and with
                // interrupts masked no exception frame can be pushed there while painting.
                unsafe { core::ptr::write_volatile(p as *mut u32, STACK_PAINT_VALUE) };
                p += 4;
            }
        });
        let r = f();
        let mut p = floor;
        while p < top {
            // SAFETY: as above; reading words below the stack pointer races with nothing (an
            // exception frame pushed there meanwhile is popped before we resume).
            let w = unsafe { core::ptr::read_volatile(p as *const u32) };
            if w != STACK_PAINT_VALUE {
                break;
            }
            p += 4;
        }
        let depth = sp - p;
        (r, (p > floor || floor == bottom).then_some(depth))
    }
}
