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
