//! `isnc firmware-report`: the core as Cortex-M4F firmware under QEMU on a recorded closed-loop
//! ISNC (or ISNC-E, `--scheme isnc-set`) run (the whole slot: predict, navigate, wiretap, bound, allocate, update); flash and RAM by section, stack high-water, instructions per stage per slot, and the
//! comparison with the host's f32 replay, as a Markdown table (`report.md`).

use crate::firmware::{self, min_median_max, Comparison, FirmwareRun, MemoryMap};
use crate::firmware::{
    BUDGET_FLASH_BYTES, BUDGET_RAM_BYTES, BUDGET_SLOT_INSNS, BUDGET_STACK_BYTES,
};
use crate::output::{ensure_dir, write_atomic};
use crate::scenario::Scenario;
use crate::sim::recording::{flight_set, flight_stages, Flight, Recording};
use crate::sim::schemes::Scheme;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc firmware-report`.
#[derive(Debug, clap::Args)]
pub(super) struct FirmwareReportArgs {
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// lambda of eq. Navigation_Destination (default: the scenario's `chase`).
    #[arg(long, allow_hyphen_values = true)]
    pub chase: Option<f64>,
    /// Seed of the world's noise (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The scheme flown: `isnc` (the paper's ball) or `isnc-set` (ISNC-E, the covariance's set),
    /// the schemes whose stages are the on-board ones.
    #[arg(long, default_value = "isnc")]
    pub scheme: String,
    /// Output folder for recording.bin, firmware.log and report.md.
    #[arg(long, default_value = "out/firmware")]
    pub out: PathBuf,
    /// Use this firmware ELF instead of building it (no kernel table unless it was built with
    /// the `kernel-profile` feature).
    #[arg(long)]
    pub elf: Option<PathBuf>,
    /// Number of recordings (1..=1000): the default flight, then flights with other seeds,
    /// lambda values and stress faults ([`flight_set`]); the summary is the worst over all.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub recordings: u32,
}

/// One recording's firmware run against the host's replay, and the replay against the flight.
struct FlightResult {
    flight: Flight,
    run: FirmwareRun,
    cmp: Comparison,
    /// Slots whose host replay decided exactly what the flight decided.
    flight_identical: usize,
    summary: Summary,
}

/// Runs `isnc firmware-report`.
pub(super) fn run(args: &FirmwareReportArgs) -> Result<ExitCode> {
    let sc = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let scheme = Scheme::named(&args.scheme, "--scheme")?;
    // Refused before the firmware is built.
    flight_stages(scheme)?;
    let flights = flight_set(
        &sc,
        scheme,
        args.chase.unwrap_or(sc.mission().chase),
        args.seed.unwrap_or(sc.seed),
        args.recordings as usize,
    );
    ensure_dir(&args.out)?;
    let out = args
        .out
        .canonicalize()
        .map_err(|e| Error::io(&args.out, e))?;
    let root = firmware::workspace_root();
    let keep = |built: PathBuf, name: &str| -> Result<PathBuf> {
        let dst = out.join(name);
        std::fs::copy(&built, &dst).map_err(|e| Error::io(&dst, e))?;
        Ok(dst)
    };
    let (elf, kernels_elf) = match &args.elf {
        Some(e) => (e.clone(), None),
        None => {
            eprintln!("isnc firmware-report: building the firmware (bare, then kernel-profile)");
            let bare = keep(firmware::build(&root, &[])?, "isnc-firmware-sim.elf")?;
            let prof = keep(
                firmware::build(&root, &["kernel-profile"])?,
                "isnc-firmware-sim-kernels.elf",
            )?;
            (bare, Some(prof))
        }
    };
    let mut results = Vec::new();
    for (i, flight) in flights.into_iter().enumerate() {
        eprintln!(
            "isnc firmware-report: recording {}/{}: the closed loop {} {} ({} slots)",
            i + 1,
            args.recordings,
            flight.config.slug(),
            flight.name,
            sc.params().slots
        );
        let flown = Recording::record(&sc, &flight.config)?;
        let rec = flown.recording;
        // The first recording keeps the single-recording file names.
        let (rec_name, log_name) = if i == 0 {
            ("recording.bin".to_string(), "firmware.log".to_string())
        } else {
            (format!("recording-{i}.bin"), format!("firmware-{i}.log"))
        };
        let rec_path = out.join(rec_name);
        rec.write(&rec_path)?;
        eprintln!("isnc firmware-report: running {} under QEMU", elf.display());
        let mut fw = firmware::run(&root, &elf, &rec_path)?;
        write_atomic(&out.join(log_name), fw.stdout.as_bytes())?;
        if let (0, Some(prof)) = (i, &kernels_elf) {
            let k = firmware::run(&root, prof, &rec_path)?;
            write_atomic(&out.join("firmware-kernels.log"), k.stdout.as_bytes())?;
            fw.kernels = k.kernels;
        }
        let host = rec.replay::<f32>()?;
        let cmp = firmware::compare(&fw, &host);
        let flight_identical = firmware::identical(&flown.decisions, &host);
        let summary = Summary::new(&fw)?;
        results.push(FlightResult {
            flight,
            run: fw,
            cmp,
            flight_identical,
            summary,
        });
    }
    let mem = firmware::memory_map(&elf)?;
    let worst = Worst::new(&results)?;
    let md = markdown(&sc, &results, &mem, &worst);
    let report = out.join("report.md");
    write_atomic(&report, md.as_bytes())?;
    eprintln!(
        "isnc firmware-report: wrote {} (firmware vs host f32: {}/{} slots bit-identical; host \
         replay vs the flights: {}/{})",
        report.display(),
        worst.identical,
        worst.slots,
        worst.flight_identical,
        worst.flight_slots
    );
    print!("{md}");
    println!(
        "slot_insns_median={} slot_insns_max={} flash_bytes={} ram_bytes={} stack_bytes={} \
         bit_identical={}/{} flight_identical={}/{} recordings={} worst_recording={}",
        worst.median,
        worst.max,
        mem.flash_bytes,
        mem.ram_bytes,
        worst.stack,
        worst.identical,
        worst.slots,
        worst.flight_identical,
        worst.flight_slots,
        results.len(),
        worst.name
    );
    Ok(ExitCode::SUCCESS)
}

/// The worst over the recordings: the median of every slot of every recording, the largest
/// slot and the recording it is in, the deepest stacks, bit identity summed.
struct Worst {
    median: u64,
    max: u64,
    name: String,
    stack: u64,
    pipeline_stack: u64,
    identical: usize,
    slots: usize,
    flight_identical: usize,
    flight_slots: usize,
}

impl Worst {
    fn new(results: &[FlightResult]) -> Result<Self> {
        let all: Vec<u64> = results
            .iter()
            .flat_map(|r| r.run.slots.iter().map(|s| s.slot_insns))
            .collect();
        let (_, median, _) = min_median_max(&all).ok_or_else(|| Error::Firmware {
            message: "the firmware ran no slot".into(),
        })?;
        let worst = results
            .iter()
            .max_by_key(|r| r.summary.slot.2)
            .ok_or_else(|| Error::Firmware {
                message: "no recording".into(),
            })?;
        Ok(Self {
            median,
            max: worst.summary.slot.2,
            name: worst.flight.name.clone(),
            stack: results.iter().map(|r| r.run.stack_bytes).max().unwrap_or(0),
            pipeline_stack: results
                .iter()
                .map(|r| r.run.pipeline_stack_bytes)
                .max()
                .unwrap_or(0),
            identical: results.iter().map(|r| r.cmp.identical).sum(),
            slots: results.iter().map(|r| r.cmp.slots).sum(),
            flight_identical: results.iter().map(|r| r.flight_identical).sum(),
            flight_slots: results.iter().map(|r| r.run.slots.len()).sum(),
        })
    }
}

/// min / median / max of the whole slot and of each stage.
struct Summary {
    slot: (u64, u64, u64),
    stages: Vec<(String, (u64, u64, u64))>,
}

impl Summary {
    fn new(fw: &FirmwareRun) -> Result<Self> {
        let none = || Error::Firmware {
            message: "the firmware ran no slot".into(),
        };
        let slots: Vec<u64> = fw.slots.iter().map(|s| s.slot_insns).collect();
        let slot = min_median_max(&slots).ok_or_else(none)?;
        let stages = fw
            .stage_names()
            .into_iter()
            .map(|name| {
                let v = fw.stage(&name);
                min_median_max(&v).map(|m| (name, m)).ok_or_else(none)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { slot, stages })
    }
}

fn kib(b: u64) -> String {
    format!("{:.1} KiB", b as f64 / 1024.0)
}

fn verdict(x: u64, budget: u64) -> &'static str {
    if x <= budget {
        "within"
    } else {
        "**over**"
    }
}

/// The update stage's instructions grouped by the update's outcome.
fn update_by_outcome(fw: &FirmwareRun) -> Vec<(String, usize, (u64, u64, u64))> {
    let mut kinds: Vec<String> = Vec::new();
    for s in &fw.slots {
        let k = outcome(&s.decision);
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    kinds
        .into_iter()
        .filter_map(|k| {
            let v: Vec<u64> = fw
                .slots
                .iter()
                .filter(|s| outcome(&s.decision) == k)
                .filter_map(|s| s.stages.iter().find(|(n, _)| n == "update").map(|x| x.1))
                .collect();
            min_median_max(&v).map(|m| (k, v.len(), m))
        })
        .collect()
}

fn outcome(decision: &str) -> String {
    decision
        .split_whitespace()
        .find_map(|t| t.strip_prefix("update="))
        .unwrap_or("?")
        .to_string()
}

fn markdown(sc: &Scenario, results: &[FlightResult], mem: &MemoryMap, worst: &Worst) -> String {
    let first = &results[0];
    let (opts, fw, cmp, s) = (&first.flight.config, &first.run, &first.cmp, &first.summary);
    let mut md = String::new();
    let w = &mut md;
    let _ = writeln!(w, "## Firmware: isnc-core on a Cortex-M4F (QEMU)\n");
    let _ = writeln!(
        w,
        "`thumbv7em-none-eabihf`, profile `firmware` (opt-level 3, fat LTO), f32, no heap; QEMU \
         `mps2-an386` with `-icount shift=10`. Scenario `{}`, lambda = {}, L = {}, core allocator, \
         seed {}, {} slots recorded from the closed-loop {} run (own state and echo of the \
         chosen AN beam per slot). Counts are **instructions** \
         (SysTick under `-icount`: {} ticks per 1000 instructions; the {} instructions of a \
         measurement are subtracted), not cycles.\n",
        sc.name,
        opts.chase,
        opts.look_ahead,
        opts.seed,
        fw.slots.len(),
        opts.scheme.label,
        fw.ticks_per_kinsn,
        fw.overhead_insns
    );
    let _ = writeln!(w, "| instructions per slot | min | median | max |");
    let _ = writeln!(w, "|---|---:|---:|---:|");
    for (name, (lo, med, hi)) in &s.stages {
        let _ = writeln!(w, "| {name} | {lo} | {med} | {hi} |");
    }
    let (lo, med, hi) = s.slot;
    let _ = writeln!(w, "| **whole slot** | **{lo}** | **{med}** | **{hi}** |\n");
    let _ = writeln!(w, "| update by outcome | slots | min | median | max |");
    let _ = writeln!(w, "|---|---:|---:|---:|---:|");
    for (k, n, (lo, med, hi)) in update_by_outcome(fw) {
        let _ = writeln!(w, "| {k} | {n} | {lo} | {med} | {hi} |");
    }
    let _ = writeln!(w);
    if !fw.kernels.is_empty() {
        let _ = writeln!(
            w,
            "Where the instructions go (building blocks, metered once at the last slot's \
             geometry, the update on a consistent echo; from the `kernel-profile` build, whose \
             inlining differs slightly):\n"
        );
        let _ = writeln!(w, "| building block | instructions |");
        let _ = writeln!(w, "|---|---:|");
        for (name, n) in &fw.kernels {
            let _ = writeln!(w, "| {} | {n} |", name.replace('|', "\\|"));
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(w, "| section | address | bytes | in |");
    let _ = writeln!(w, "|---|---:|---:|---|");
    for sec in &mem.sections {
        let place = match (sec.flash, sec.ram) {
            (true, true) => "flash (initial values) + RAM",
            (true, false) => "flash",
            (false, true) => "RAM",
            (false, false) => "-",
        };
        let _ = writeln!(
            w,
            "| `{}` | {:#010x} | {} | {place} |",
            sec.name, sec.address, sec.size
        );
    }
    let _ = writeln!(w);
    if results.len() > 1 {
        let _ = writeln!(
            w,
            "The worst case beyond one recording: {} recordings (the first is the one above; then \
             other seeds, lambda values and stress faults), each run by the same firmware and \
             compared with the host's replay. The resources below are the worst over all of them \
             (the largest slot: `{}`).\n",
            results.len(),
            worst.name
        );
        let _ = writeln!(
            w,
            "| recording | slots | bit-identical | as flown | fallbacks | slot median | slot max | \
             allocate max | navigate max | stack (B) |"
        );
        let _ = writeln!(w, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in results {
            let stage_max = |name: &str| {
                r.summary
                    .stages
                    .iter()
                    .find(|(n, _)| n == name)
                    .map_or(0, |(_, m)| m.2)
            };
            let _ = writeln!(
                w,
                "| `{}` | {} | {}/{} | {}/{} | {} | {} | {} | {} | {} | {} |",
                r.flight.name,
                r.run.slots.len(),
                r.cmp.identical,
                r.cmp.slots,
                r.flight_identical,
                r.run.slots.len(),
                r.run.errors,
                r.summary.slot.1,
                r.summary.slot.2,
                stage_max("allocate"),
                stage_max("navigate"),
                r.run.stack_bytes
            );
        }
        let _ = writeln!(w);
    }
    let hi = worst.max;
    let ram_total = mem.ram_bytes + worst.stack;
    let _ = writeln!(w, "| resource | measured | budget | |");
    let _ = writeln!(w, "|---|---:|---:|---|");
    let rows = [
        (
            "whole slot, max (instructions)",
            hi,
            BUDGET_SLOT_INSNS,
            false,
        ),
        ("flash", mem.flash_bytes, BUDGET_FLASH_BYTES, true),
        (
            "RAM: static (state) + stack high-water (scratch)",
            ram_total,
            BUDGET_RAM_BYTES,
            true,
        ),
        (
            "stack high-water, whole firmware (painted)",
            worst.stack,
            BUDGET_STACK_BYTES,
            true,
        ),
        (
            "stack of one slot (`run_slot`, repainted per slot)",
            worst.pipeline_stack,
            BUDGET_STACK_BYTES,
            true,
        ),
    ];
    for (what, x, budget, bytes) in rows {
        let (xs, bs) = if bytes {
            (format!("{x} B ({})", kib(x)), kib(budget))
        } else {
            (x.to_string(), budget.to_string())
        };
        let _ = writeln!(w, "| {what} | {xs} | {bs} | {} |", verdict(x, budget));
    }
    let _ = writeln!(
        w,
        "\nStatic RAM is {} B, of which the pipeline state (params, GUs, tracker, navigator, last own state) is {} B; heap: \
         none (no allocator is linked). The whole-firmware stack includes the harness (recording \
         and line buffers, semihosting, formatting); one slot of the pipeline needs {} B below \
         its caller.\n",
        mem.ram_bytes, fw.state_bytes, fw.pipeline_stack_bytes
    );
    if !fw.stage_stack_bytes.is_empty() {
        let _ = writeln!(
            w,
            "| stack per stage (deepest over the slots, below the pipeline's frame; each stage is \
             repainted before it runs) | bytes |\n|---|---:|"
        );
        for (stage, bytes) in &fw.stage_stack_bytes {
            let _ = writeln!(w, "| {stage} | {bytes} |");
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(
        w,
        "Firmware vs host (`f32`, same core code, same recording): {}/{} slots bit-identical{}.\n",
        cmp.identical,
        cmp.slots,
        if cmp.bit_identical() {
            String::new()
        } else {
            format!(
                "; largest relative difference {:.3e}, {} non-numeric mismatches",
                cmp.max_rel_diff,
                cmp.mismatches.len()
            )
        }
    );
    if !cmp.differences.is_empty() {
        let _ = writeln!(w, "| slot | firmware | host |");
        let _ = writeln!(w, "|---:|---|---|");
        for (n, a, b) in cmp.differences.iter().chain(&cmp.mismatches).take(12) {
            let _ = writeln!(w, "| {n} | `{a}` | `{b}` |");
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(w, "| largest symbols | bytes |");
    let _ = writeln!(w, "|---|---:|");
    for (name, size) in &mem.largest {
        let _ = writeln!(w, "| `{}` | {size} |", shorten(name));
    }
    md
}

/// A symbol name cut to 90 characters (Markdown tables get unreadable past that).
fn shorten(name: &str) -> String {
    let name = name.replace('|', "\\|");
    if name.chars().count() > 90 {
        let cut: String = name.chars().take(87).collect();
        format!("{cut}...")
    } else {
        name
    }
}
