//! `isnc firmware-report`: the core as Cortex-M4F firmware under QEMU on a recorded closed-loop
//! ISNC run (the whole slot: predict, navigate, wiretap, bound, allocate, update); flash and RAM by section, stack high-water, instructions per stage per slot, and the
//! comparison with the host's f32 replay, as a Markdown table (`report.md`).

use crate::closed_loop::RunConfig;
use crate::firmware::{self, min_median_max, Comparison, FirmwareRun, MemoryMap};
use crate::output::{ensure_dir, write_atomic};
use crate::recording::{flight_config, Recording};
use crate::scenario::Scenario;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// The budgets: whole slot (instructions), state + scratch RAM, stack, flash (bytes).
pub const BUDGET_SLOT_INSNS: u64 = 150_000;
/// State + scratch RAM budget (bytes).
pub const BUDGET_RAM_BYTES: u64 = 16 * 1024;
/// Stack budget (bytes).
pub const BUDGET_STACK_BYTES: u64 = 8 * 1024;
/// Flash budget (bytes).
pub const BUDGET_FLASH_BYTES: u64 = 128 * 1024;

/// Arguments of `isnc firmware-report`.
#[derive(Debug, clap::Args)]
pub struct FirmwareReportArgs {
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    /// lambda of eq. Navigation_Destination (default: the scenario's `chase`).
    #[arg(long, allow_hyphen_values = true)]
    pub chase: Option<f64>,
    /// Seed of the world's noise (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder for recording.bin, firmware.log and report.md.
    #[arg(long, default_value = "out/firmware")]
    pub out: PathBuf,
    /// Use this firmware ELF instead of building it (no kernel table unless it was built with
    /// the `kernel-profile` feature).
    #[arg(long)]
    pub elf: Option<PathBuf>,
}

/// Runs `isnc firmware-report`.
pub fn run(args: &FirmwareReportArgs) -> Result<ExitCode> {
    let sc = Scenario::resolve(&args.scenario)?;
    let opts = flight_config(
        &sc,
        args.chase.unwrap_or(sc.params.chase),
        args.seed.unwrap_or(sc.seed),
    );
    ensure_dir(&args.out)?;
    let out = args
        .out
        .canonicalize()
        .map_err(|e| Error::io(&args.out, e))?;
    eprintln!(
        "isnc firmware-report: recording the closed loop {} ({} slots)",
        opts.slug(),
        sc.params.slots
    );
    let (rec, _) = Recording::record(&sc, &opts)?;
    let rec_path = out.join("recording.bin");
    rec.write(&rec_path)?;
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
    eprintln!("isnc firmware-report: running {} under QEMU", elf.display());
    let mut fw = firmware::run(&root, &elf, &rec_path)?;
    write_atomic(&out.join("firmware.log"), fw.stdout.as_bytes())?;
    if let Some(prof) = kernels_elf {
        let k = firmware::run(&root, &prof, &rec_path)?;
        write_atomic(&out.join("firmware-kernels.log"), k.stdout.as_bytes())?;
        fw.kernels = k.kernels;
    }
    let host = rec.replay::<f32>()?;
    let cmp = firmware::compare(&fw, &host);
    let mem = firmware::memory_map(&elf)?;
    let summary = Summary::new(&fw)?;
    let md = markdown(&sc, &opts, &fw, &mem, &cmp, &summary);
    let report = out.join("report.md");
    write_atomic(&report, md.as_bytes())?;
    eprintln!(
        "isnc firmware-report: wrote {} (firmware vs host f32: {}/{} slots bit-identical)",
        report.display(),
        cmp.identical,
        cmp.slots
    );
    print!("{md}");
    println!(
        "slot_insns_median={} slot_insns_max={} flash_bytes={} ram_bytes={} stack_bytes={}",
        summary.slot.1, summary.slot.2, mem.flash_bytes, mem.ram_bytes, fw.stack_bytes
    );
    Ok(ExitCode::SUCCESS)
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

fn markdown(
    sc: &Scenario,
    opts: &RunConfig,
    fw: &FirmwareRun,
    mem: &MemoryMap,
    cmp: &Comparison,
    s: &Summary,
) -> String {
    let mut md = String::new();
    let w = &mut md;
    let _ = writeln!(w, "## Firmware: isnc-core on a Cortex-M4F (QEMU)\n");
    let _ = writeln!(
        w,
        "`thumbv7em-none-eabihf`, profile `firmware` (opt-level 3, fat LTO), f32, no heap; QEMU \
         `mps2-an386` with `-icount shift=10`. Scenario `{}`, lambda = {}, L = {}, core allocator, \
         seed {}, {} slots recorded from the closed-loop ISNC run (own state and echo of the \
         chosen AN beam per slot). Counts are **instructions** \
         (SysTick under `-icount`: {} ticks per 1000 instructions; the {} instructions of a \
         measurement are subtracted), not cycles.\n",
        sc.name,
        opts.chase,
        opts.look_ahead,
        opts.seed,
        fw.slots.len(),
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
    let ram_total = mem.ram_bytes + fw.stack_bytes;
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
            fw.stack_bytes,
            BUDGET_STACK_BYTES,
            true,
        ),
        (
            "stack of one slot (`run_slot`, repainted per slot)",
            fw.pipeline_stack_bytes,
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
