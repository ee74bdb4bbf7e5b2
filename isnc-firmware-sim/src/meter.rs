//! Instruction counts from SysTick under QEMU `-icount` (docs/design.md §5b).
//!
//! With `-icount shift=10` every guest instruction advances virtual time by 2^10 ns, and SysTick
//! (core clock, 25 MHz on mps2-an386) counts that virtual time: 25.6 ticks per instruction,
//! deterministically. DWT CYCCNT reads 0 under QEMU, so this is the cost measure; it counts
//! *instructions*, not cycles.
//!
//! SysTick is a 24-bit down-counter: it runs with reload 0xFF_FFFF and its exception counts the
//! wraps (every ~655k instructions), so [`ticks`] is a 64-bit monotonic tick count and long stages
//! are measured right (including the few instructions of a wrap's handler). The ticks per
//! instruction and the overhead of a measurement are calibrated once at start with an empty span
//! and a block of [`CALIBRATION_NOPS`] NOPs.

use crate::stack::Probe;
use core::sync::atomic::{compiler_fence, AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::{SCB, SYST};
use cortex_m_rt::exception;
use isnc_core::pipeline::{Meter, Stage};

/// SysTick reload: the full 24-bit range.
const RELOAD: u32 = 0x00FF_FFFF;

/// SysTick wraps so far (incremented by the SysTick exception).
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Starts SysTick free-running on the core clock with its wrap interrupt.
pub fn start(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Monotonic SysTick ticks since [`start`] (wraps x 2^24 + elapsed in the current period). A wrap
/// whose exception is still pending is counted too.
#[inline(never)]
pub fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::SeqCst);
        let v = SYST::get_current();
        let pending = SCB::is_pendst_pending();
        if WRAPS.load(Ordering::SeqCst) == w {
            // The counter reloaded but the exception has not run yet: the wrap is not in `w`.
            let w = u64::from(w) + u64::from(pending && v > RELOAD / 2);
            return (w << 24) + u64::from(RELOAD - v);
        }
    }
}

/// Runs `f` between two tick readings; returns its result and the ticks elapsed.
#[inline(always)]
pub fn span<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let t0 = ticks();
    compiler_fence(Ordering::SeqCst);
    let r = core::hint::black_box(f());
    compiler_fence(Ordering::SeqCst);
    let t1 = ticks();
    (r, t1.saturating_sub(t0))
}

/// NOPs in the calibration block.
pub const CALIBRATION_NOPS: u64 = 1000;

#[inline(always)]
fn nop_block() {
    // SAFETY: 1000 `nop` instructions: no memory, stack or flag effects.
    unsafe {
        core::arch::asm!(
            ".rept 1000",
            "nop",
            ".endr",
            options(nomem, nostack, preserves_flags)
        );
    }
}

/// Ticks per instruction and the overhead of one [`span`].
#[derive(Debug, Clone, Copy)]
pub struct Calibration {
    /// Ticks of an empty span (the measurement's own instructions).
    pub empty_ticks: u64,
    /// Ticks of [`CALIBRATION_NOPS`] NOPs (net of the empty span).
    pub nop_ticks: u64,
}

impl Calibration {
    /// Measures the empty span and the NOP block.
    pub fn measure() -> Self {
        let ((), empty_ticks) = span(|| ());
        let ((), nops) = span(nop_block);
        Self {
            empty_ticks,
            nop_ticks: nops.saturating_sub(empty_ticks).max(1),
        }
    }

    /// Instructions in a span of `ticks` ticks, net of the span's own overhead (rounded).
    pub fn instructions(&self, ticks: u64) -> u64 {
        let net = ticks.saturating_sub(self.empty_ticks);
        (net * CALIBRATION_NOPS + self.nop_ticks / 2) / self.nop_ticks
    }

    /// The overhead of one span in instructions.
    pub fn overhead(&self) -> u64 {
        (self.empty_ticks * CALIBRATION_NOPS + self.nop_ticks / 2) / self.nop_ticks
    }

    /// Ticks per 1000 instructions (25 600 expected at shift = 10 and 25 MHz).
    pub fn ticks_per_kilo_instruction(&self) -> u64 {
        self.nop_ticks * 1000 / CALIBRATION_NOPS
    }
}

/// The pipeline meter: instructions of each stage of the current slot, and the deepest stack
/// of each stage over every slot so far.
pub struct InstructionMeter {
    /// The calibration.
    pub calibration: Calibration,
    /// Instructions per stage (index [`Stage::index`]); 0 for a stage that did not run.
    pub counts: [u64; Stage::COUNT],
    /// Deepest stack of each stage below the pipeline's frame (bytes; the stage repainted before
    /// every run, outside its instruction count); `None` once a stage went past the window.
    pub stack: [Option<usize>; Stage::COUNT],
    /// Lowest stack address any stage reached (a stage's repainting erases the marks of earlier
    /// ones, so the caller's probe alone would miss a deep early stage).
    pub lowest: usize,
    /// Ticks spent painting and scanning the stages' stacks (outside the stages' own counts):
    /// the caller takes them out of the slot's count.
    pub probe_ticks: u64,
    probe: Probe,
}

impl InstructionMeter {
    /// A meter with the given calibration, measuring up to `window` bytes of stack per stage.
    pub fn new(calibration: Calibration, window: usize) -> Self {
        Self {
            calibration,
            counts: [0; Stage::COUNT],
            stack: [Some(0); Stage::COUNT],
            lowest: usize::MAX,
            probe_ticks: 0,
            probe: Probe::new(window),
        }
    }
}

impl Meter for InstructionMeter {
    #[inline(always)]
    fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R {
        let sp = cortex_m::register::msp::read() as usize;
        let t0 = ticks();
        let ((r, t), depth) = self.probe.measure(|| span(f));
        self.probe_ticks += ticks().saturating_sub(t0).saturating_sub(t);
        if let Some(d) = depth {
            self.lowest = self.lowest.min(sp - d);
        }
        if let Some(c) = self.counts.get_mut(stage.index()) {
            *c = self.calibration.instructions(t);
        }
        if let Some(s) = self.stack.get_mut(stage.index()) {
            *s = s.zip(depth).map(|(a, b)| a.max(b));
        }
        r
    }
}
