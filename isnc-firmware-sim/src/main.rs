//! isnc-core as Cortex-M4F flight firmware, run under QEMU (`mps2-an386`, `-icount shift=10`).
//!
//! Reads a recorded scenario ([`isnc_core::recording`]) over semihosting, runs the per-slot
//! pipeline ([`isnc_core::pipeline`]) on it with every stage metered in instructions
//! ([`meter`]), and prints, one line each:
//!
//! ```text
//! start slots=<N> state_bytes=<size of the pipeline state>
//! calib ticks_per_kinsn=<SysTick ticks per 1000 instructions> overhead_insns=<per measurement>
//! slot <decision> | predict=<insns> navigate=<insns> wiretap=<insns> bound=<insns> allocate=<insns> update=<insns> slot=<insns>
//! ...
//! stack peak_bytes=<painted-stack high-water> pipeline_bytes=<deepest run_slot call> predict=<bytes> ... update=<bytes>
//! kernel insns=<insns> name=<building block of a stage>
//! ...
//! done slots=<N> errors=<slots with a core error>
//! ```
//!
//! `<decision>` is [`isnc_core::pipeline::Decision::exact`] (the decision line with every real as
//! its bits in hex: exact, and no float formatting is linked); `slot=` is the whole [`Replay::run_slot_in`] call (the pipeline's plan and finish) net of the per-stage measurement
//! overhead. On any failure it prints `error: <what>`. It exits through semihosting: status 0
//! when every slot ran, 1 otherwise. No heap: no allocator is linked.
//!
//! `cargo run -p isnc-firmware-sim --target thumbv7em-none-eabihf --profile firmware -- -append
//! RECORDING` (write a recording with `isnc firmware-report` or `isnc_host::recording`).
#![no_std]
#![no_main]
#![deny(unsafe_op_in_unsafe_fn)]
#![warn(clippy::undocumented_unsafe_blocks)]

mod io;
mod meter;
#[cfg(feature = "kernel-profile")]
mod profile;
mod stack;

use core::fmt::Write as _;
use cortex_m_rt::entry;
use io::{Io, IoError, Semihosting};
use isnc_core::pipeline::{Decision, SlotScratch, Stage};
use isnc_core::recording::Replay;
use isnc_core::recording::{Header, SlotInput, HEADER_LEN, SLOT_LEN};
use meter::{Calibration, InstructionMeter};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

/// Stack below the slot loop painted before every slot to measure the pipeline's own depth.
const PROBE_WINDOW: usize = 96 * 1024;

/// Capacity of one output line.
const LINE_CAP: usize = 512;
type Line = isnc_core::heapless::String<LINE_CAP>;

/// Why the run stopped.
enum Failure {
    Io(IoError),
    Core(isnc_core::Error),
    /// A line did not fit [`LINE_CAP`].
    LineTooLong,
    /// The recording's length disagrees with its header.
    Length {
        expected: usize,
        actual: usize,
    },
    /// The pipeline state could not be placed (the singleton was taken).
    State,
    /// A slot used more stack than the probe's window.
    StackWindow,
}

impl From<IoError> for Failure {
    fn from(e: IoError) -> Self {
        Failure::Io(e)
    }
}

impl From<isnc_core::Error> for Failure {
    fn from(e: isnc_core::Error) -> Self {
        Failure::Core(e)
    }
}

impl From<core::fmt::Error> for Failure {
    fn from(_: core::fmt::Error) -> Self {
        Failure::LineTooLong
    }
}

impl core::fmt::Display for Failure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Failure::Io(e) => write!(f, "{e}"),
            Failure::Core(e) => write!(f, "{e}"),
            Failure::LineTooLong => write!(f, "output line longer than {LINE_CAP} bytes"),
            Failure::Length { expected, actual } => {
                write!(f, "recording is {actual} bytes, its header says {expected}")
            }
            Failure::State => write!(f, "pipeline state already taken"),
            Failure::StackWindow => write!(f, "a slot used more than {PROBE_WINDOW} B of stack"),
        }
    }
}

fn emit(io: &mut impl Io, args: core::fmt::Arguments<'_>) -> Result<(), Failure> {
    let mut line = Line::new();
    line.write_fmt(args)?;
    io.write_line(&line)?;
    Ok(())
}

/// Reads and checks the header, places the pipeline state in a static. Out of line, so the
/// header and the pipeline's temporary are off the stack while the slots run.
#[inline(never)]
fn setup(io: &mut impl Io) -> Result<(u32, &'static mut Replay<f32>), Failure> {
    let mut head = [0u8; HEADER_LEN];
    io.read_exact(&mut head)?;
    let header = Header::decode(&head)?;
    let expected = HEADER_LEN + header.slots as usize * SLOT_LEN;
    if let Some(actual) = io.input_len() {
        if actual != expected {
            return Err(Failure::Length { expected, actual });
        }
    }
    let pipeline = Replay::<f32>::new(&header)?;
    // The pipeline state lives in a static (.bss), so the ELF's RAM sections show it.
    let pipeline = cortex_m::singleton!(: Replay<f32> = pipeline).ok_or(Failure::State)?;
    Ok((header.slots, pipeline))
}

/// The allocation stage's work space (the slot's problem and allocation, ~3.4 KiB) in a static
/// (.bss), off the stack while the slots run. Out of line and after [`setup`], so its
/// temporary is not on top of setup's.
#[inline(never)]
fn scratch(pipeline: &Replay<f32>) -> Result<&'static mut SlotScratch<f32>, Failure> {
    let params = *pipeline.onboard().params();
    cortex_m::singleton!(: SlotScratch<f32> = SlotScratch::new(params)).ok_or(Failure::State)
}

/// Prints one slot's line (out of line: the line buffer and the formatting are off the stack
/// while the pipeline runs).
#[inline(never)]
fn report_slot(
    io: &mut impl Io,
    decision: &Decision<f32>,
    counts: &[u64; Stage::COUNT],
    slot: u64,
) -> Result<(), Failure> {
    let mut line = Line::new();
    write!(line, "slot {} |", decision.exact())?;
    for (stage, n) in Stage::ALL.iter().zip(counts.iter()) {
        write!(line, " {}={n}", stage.name())?;
    }
    write!(line, " slot={slot}")?;
    io.write_line(&line)?;
    Ok(())
}

/// Prints the stack line: the high-water `peak`, the deepest slot `pipeline` and each stage's
/// deepest `stages` (out of line, like [`report_slot`]: its line buffer is not in the slot
/// loop's frame).
#[inline(never)]
fn report_stack(
    io: &mut impl Io,
    peak: usize,
    pipeline: usize,
    stages: &[Option<usize>; Stage::COUNT],
) -> Result<(), Failure> {
    let mut line = Line::new();
    write!(line, "stack peak_bytes={peak} pipeline_bytes={pipeline}")?;
    for (stage, depth) in Stage::ALL.iter().zip(stages.iter()) {
        write!(
            line,
            " {}={}",
            stage.name(),
            depth.ok_or(Failure::StackWindow)?
        )?;
    }
    io.write_line(&line)?;
    Ok(())
}

/// Runs every slot of the recording; returns (slots, slots with a core error).
fn run(io: &mut impl Io, calibration: Calibration) -> Result<(u32, u32), Failure> {
    let (slots, pipeline) = setup(io)?;
    let scratch = scratch(pipeline)?;
    emit(
        io,
        format_args!(
            "start slots={} state_bytes={}",
            slots,
            core::mem::size_of::<Replay<f32>>()
        ),
    )?;
    emit(
        io,
        format_args!(
            "calib ticks_per_kinsn={} overhead_insns={}",
            calibration.ticks_per_kilo_instruction(),
            calibration.overhead()
        ),
    )?;
    let mut meter = InstructionMeter::new(calibration, PROBE_WINDOW);
    let mut errors = 0;
    let mut last = None;
    let probe = stack::Probe::new(PROBE_WINDOW);
    let mut pipeline_stack = 0;
    let mut peak = stack::peak_bytes();
    for _ in 0..slots {
        let mut rec = [0u8; SLOT_LEN];
        io.read_exact(&mut rec)?;
        let input = SlotInput::decode(&rec)?;
        last = Some(input);
        meter.counts = [0; Stage::COUNT];
        meter.probe_ticks = 0;
        let sp = cortex_m::register::msp::read() as usize;
        let ((decision, ticks), depth) =
            probe.measure(|| meter::span(|| pipeline.run_slot_in(scratch, &input, &mut meter)));
        // The deepest of: what the slot's probe saw, and the deepest stage.
        let stages = sp.saturating_sub(meter.lowest);
        pipeline_stack = pipeline_stack
            .max(depth.ok_or(Failure::StackWindow)?)
            .max(stages);
        // The stages' repainting erased older marks of the whole run: keep the deepest.
        peak = peak
            .max(stack::peak_bytes())
            .max(stack::depth_of(meter.lowest));
        // The stages' own measurements ran inside this span: take their overhead out.
        // The stages' stack probes too.
        let slot = calibration
            .instructions(ticks.saturating_sub(meter.probe_ticks))
            .saturating_sub(Stage::COUNT as u64 * calibration.overhead());
        errors += u32::from(decision.has_error());
        report_slot(io, &decision, &meter.counts, slot)?;
    }
    // The stack high-water of the pipeline run (the kernel profile below is not in it), then
    // the deepest stack of each stage.
    report_stack(
        io,
        peak.max(stack::peak_bytes()),
        pipeline_stack,
        &meter.stack,
    )?;
    #[cfg(feature = "kernel-profile")]
    if last.is_some() {
        for (name, n) in profile::measure(&calibration, pipeline)? {
            emit(io, format_args!("kernel insns={n} name={name}"))?;
        }
    }
    #[cfg(not(feature = "kernel-profile"))]
    let _ = last;
    Ok((slots, errors))
}

#[entry]
fn main() -> ! {
    let calibration = match cortex_m::Peripherals::take() {
        Some(p) => {
            meter::start(p.SYST);
            Calibration::measure()
        }
        None => loop {
            cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
        },
    };
    let mut io = match Semihosting::open() {
        Ok(io) => io,
        Err(e) => {
            if let Ok(mut out) = cortex_m_semihosting::hio::hstdout() {
                let _ = writeln!(out, "error: {e}");
            }
            cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
            loop {
                cortex_m::asm::wfi();
            }
        }
    };
    match run(&mut io, calibration) {
        Ok((slots, errors)) => {
            let ok = emit(&mut io, format_args!("done slots={slots} errors={errors}")).is_ok();
            io.exit(ok)
        }
        Err(e) => {
            let _ = emit(&mut io, format_args!("error: {e}"));
            io.exit(false)
        }
    }
}
