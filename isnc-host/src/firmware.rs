//! The firmware under QEMU, driven from the host: build `isnc-firmware-sim`, run it on a
//! [`Recording`](crate::sim::recording::Recording) with the runner line of `.cargo/config.toml`, parse
//! what it prints, compare its decisions with the host's replay of the same recording, and measure
//! the ELF's flash and RAM.
//!
//! The firmware prints one line per slot, `slot <decision> | <stage>=<insns> ... slot=<insns>`,
//! where `<decision>` is [`isnc_core::pipeline::Decision::exact`]: the decision line with every
//! real as its bits in hex, so equal text means bit-identical results (and the firmware links no
//! float formatting).

use crate::error::{Error, Result};
use isnc_core::pipeline::Decision;
use isnc_core::recording::parse_exact_real;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The budgets of the slot on the Cortex-M4F: the whole slot, worst case (instructions).
pub const BUDGET_SLOT_INSNS: u64 = 150_000;
/// State + scratch RAM (bytes).
pub const BUDGET_RAM_BYTES: u64 = 16 * 1024;
/// Stack (bytes).
pub const BUDGET_STACK_BYTES: u64 = 8 * 1024;
/// Flash (bytes).
pub const BUDGET_FLASH_BYTES: u64 = 128 * 1024;

/// The firmware's target triple.
pub const TARGET: &str = "thumbv7em-none-eabihf";
/// The cargo profile of the firmware (opt-level 3, fat LTO).
pub const PROFILE: &str = "firmware";
/// The firmware package and binary.
pub const PACKAGE: &str = "isnc-firmware-sim";
/// Longest a QEMU run may take before it is killed.
pub const QEMU_TIMEOUT: Duration = Duration::from_secs(120);

fn fw_err(message: impl Into<String>) -> Error {
    Error::Firmware {
        message: message.into(),
    }
}

/// The workspace root (where `.cargo/config.toml` and `target/` live).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Whether `qemu-system-arm` is on the `PATH`.
pub fn qemu_available() -> bool {
    Command::new("qemu-system-arm")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Adds the firmware's Rust target with rustup when it is missing: `rust-toolchain.toml` lists
/// it, but rustup installs listed targets only with the toolchain, not when the stable toolchain
/// was there before. Without rustup the target must already be installed.
fn ensure_target(root: &Path) -> Result<()> {
    let installed = Command::new("rustup")
        .current_dir(root)
        .args(["target", "list", "--installed"])
        .output();
    let Ok(out) = installed else {
        return Ok(()); // no rustup: cargo says whether the target is there
    };
    if String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.trim() == TARGET)
    {
        return Ok(());
    }
    eprintln!("isnc: the Rust target {TARGET} is missing; running `rustup target add {TARGET}`");
    let status = Command::new("rustup")
        .current_dir(root)
        .args(["target", "add", TARGET])
        .status()
        .map_err(|e| fw_err(format!("cannot run rustup: {e}")))?;
    if !status.success() {
        return Err(fw_err(format!(
            "`rustup target add {TARGET}` failed ({status}); install the target by hand"
        )));
    }
    Ok(())
}

/// Builds the firmware (`cargo build -p isnc-firmware-sim --target thumbv7em-none-eabihf
/// --profile firmware`, with the cargo `features` of the firmware crate, e.g. `kernel-profile`)
/// and returns the ELF's path (the same path for every feature set: copy it to keep it). Cargo's
/// output goes to stderr.
pub fn build(root: &Path, features: &[&str]) -> Result<PathBuf> {
    ensure_target(root)?;
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(root)
        .args([
            "build",
            "-p",
            PACKAGE,
            "--target",
            TARGET,
            "--profile",
            PROFILE,
        ])
        .args(["--features", &features.join(",")])
        .stdout(Stdio::null())
        .status()
        .map_err(|e| fw_err(format!("cannot run cargo: {e}")))?;
    if !status.success() {
        return Err(fw_err(format!("firmware build failed ({status})")));
    }
    let target_dir = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"));
    let target_dir = if target_dir.is_absolute() {
        target_dir
    } else {
        root.join(target_dir)
    };
    let elf = target_dir.join(TARGET).join(PROFILE).join(PACKAGE);
    if !elf.is_file() {
        return Err(fw_err(format!("no firmware ELF at {}", elf.display())));
    }
    Ok(elf)
}

/// The QEMU command line of `[target.thumbv7em-none-eabihf] runner` in `.cargo/config.toml`
/// (it ends in `-kernel`; the ELF follows).
pub fn runner(root: &Path) -> Result<Vec<String>> {
    let path = root.join(".cargo").join("config.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let value: toml::Table = text
        .parse()
        .map_err(|e| fw_err(format!("{}: {e}", path.display())))?;
    let line = value
        .get("target")
        .and_then(|t| t.get(TARGET))
        .and_then(|t| t.get("runner"))
        .and_then(|r| r.as_str())
        .ok_or_else(|| fw_err(format!("{}: no target.{TARGET}.runner", path.display())))?;
    Ok(line.split_whitespace().map(str::to_string).collect())
}

/// One slot as the firmware printed it.
#[derive(Debug, Clone, PartialEq)]
pub struct FirmwareSlot {
    /// Slot index n.
    pub n: u32,
    /// The decision text (compare with the host's `Decision::exact`).
    pub decision: String,
    /// Instructions per stage, in pipeline order (`predict`, `wiretap`, `update`, ...).
    pub stages: Vec<(String, u64)>,
    /// Instructions of the whole slot.
    pub slot_insns: u64,
}

/// Everything one firmware run printed.
#[derive(Debug, Clone, PartialEq)]
pub struct FirmwareRun {
    /// Size of the pipeline state (bytes).
    pub state_bytes: u64,
    /// SysTick ticks per 1000 instructions (calibration).
    pub ticks_per_kinsn: u64,
    /// Instructions of one measurement (subtracted from every count).
    pub overhead_insns: u64,
    /// One entry per slot.
    pub slots: Vec<FirmwareSlot>,
    /// Painted-stack high-water mark of the whole firmware since reset (bytes).
    pub stack_bytes: u64,
    /// Deepest stack of one `run_slot` call (the pipeline and the meter) below its caller.
    pub pipeline_stack_bytes: u64,
    /// Deepest stack of each stage below the pipeline's frame, over every slot: (stage, bytes),
    /// in pipeline order.
    pub stage_stack_bytes: Vec<(String, u64)>,
    /// Slots with a core error.
    pub errors: u64,
    /// Building blocks of the stages, metered once at the final geometry: (name, instructions).
    pub kernels: Vec<(String, u64)>,
    /// The raw output.
    pub stdout: String,
}

fn kv(tokens: &str) -> BTreeMap<&str, &str> {
    tokens
        .split_whitespace()
        .filter_map(|t| t.split_once('='))
        .collect()
}

fn num(map: &BTreeMap<&str, &str>, key: &str, line: &str) -> Result<u64> {
    map.get(key)
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| fw_err(format!("no `{key}` in firmware line `{line}`")))
}

impl FirmwareRun {
    /// Parses the firmware's output (see the `isnc-firmware-sim` docs).
    pub fn parse(stdout: &str) -> Result<Self> {
        let mut run = FirmwareRun {
            state_bytes: 0,
            ticks_per_kinsn: 0,
            overhead_insns: 0,
            slots: Vec::new(),
            stack_bytes: 0,
            pipeline_stack_bytes: 0,
            stage_stack_bytes: Vec::new(),
            errors: 0,
            kernels: Vec::new(),
            stdout: stdout.to_string(),
        };
        let mut done = false;
        for line in stdout.lines() {
            if let Some(rest) = line.strip_prefix("error: ") {
                return Err(fw_err(format!("firmware: {rest}")));
            } else if let Some(rest) = line.strip_prefix("start ") {
                run.state_bytes = num(&kv(rest), "state_bytes", line)?;
            } else if let Some(rest) = line.strip_prefix("calib ") {
                let m = kv(rest);
                run.ticks_per_kinsn = num(&m, "ticks_per_kinsn", line)?;
                run.overhead_insns = num(&m, "overhead_insns", line)?;
            } else if let Some(rest) = line.strip_prefix("slot ") {
                let (decision, counts) = rest
                    .rsplit_once(" | ")
                    .ok_or_else(|| fw_err(format!("bad slot line `{line}`")))?;
                let n = num(&kv(decision), "n", line)? as u32;
                let mut stages = Vec::new();
                let mut slot_insns = None;
                for (k, v) in counts.split_whitespace().filter_map(|t| t.split_once('=')) {
                    let v: u64 = v
                        .parse()
                        .map_err(|_| fw_err(format!("bad count `{k}={v}` in `{line}`")))?;
                    if k == "slot" {
                        slot_insns = Some(v);
                    } else {
                        stages.push((k.to_string(), v));
                    }
                }
                run.slots.push(FirmwareSlot {
                    n,
                    decision: decision.to_string(),
                    stages,
                    slot_insns: slot_insns
                        .ok_or_else(|| fw_err(format!("no slot count in `{line}`")))?,
                });
            } else if let Some(rest) = line.strip_prefix("stack ") {
                let m = kv(rest);
                run.stack_bytes = num(&m, "peak_bytes", line)?;
                run.pipeline_stack_bytes = num(&m, "pipeline_bytes", line)?;
                // The stages, in the printed order (kv() sorts by key).
                for (k, v) in rest.split_whitespace().filter_map(|t| t.split_once('=')) {
                    if k != "peak_bytes" && k != "pipeline_bytes" {
                        let v = v
                            .parse()
                            .map_err(|_| fw_err(format!("bad stack `{k}={v}` in `{line}`")))?;
                        run.stage_stack_bytes.push((k.to_string(), v));
                    }
                }
            } else if let Some(rest) = line.strip_prefix("kernel insns=") {
                let (n, name) = rest
                    .split_once(" name=")
                    .ok_or_else(|| fw_err(format!("bad kernel line `{line}`")))?;
                let n = n
                    .parse()
                    .map_err(|_| fw_err(format!("bad kernel line `{line}`")))?;
                run.kernels.push((name.to_string(), n));
            } else if let Some(rest) = line.strip_prefix("done ") {
                run.errors = num(&kv(rest), "errors", line)?;
                done = true;
            }
        }
        if !done {
            return Err(fw_err("the firmware did not finish (no `done` line)"));
        }
        Ok(run)
    }

    /// Instructions of `stage` in every slot.
    pub fn stage(&self, stage: &str) -> Vec<u64> {
        self.slots
            .iter()
            .filter_map(|s| s.stages.iter().find(|(k, _)| k == stage).map(|(_, v)| *v))
            .collect()
    }

    /// The stage names in pipeline order.
    pub fn stage_names(&self) -> Vec<String> {
        self.slots
            .first()
            .map(|s| s.stages.iter().map(|(k, _)| k.clone()).collect())
            .unwrap_or_default()
    }
}

/// Runs the firmware ELF `elf` under QEMU on the recording file `recording` (the runner line
/// of `.cargo/config.toml`, then `ELF -append RECORDING`) and parses its output. Fails if QEMU
/// exits with a failure status, times out, or the output is incomplete.
pub fn run(root: &Path, elf: &Path, recording: &Path) -> Result<FirmwareRun> {
    if !elf.is_file() {
        return Err(fw_err(format!("no firmware ELF at {}", elf.display())));
    }
    let mut cmd = runner(root)?;
    if recording.to_string_lossy().contains(char::is_whitespace) {
        return Err(fw_err(format!(
            "recording path `{}` has whitespace (semihosting splits the command line on spaces)",
            recording.display()
        )));
    }
    let program = cmd.remove(0);
    let mut child = Command::new(&program)
        .args(&cmd)
        .arg(elf)
        .arg("-append")
        .arg(recording)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| fw_err(format!("cannot run {program}: {e}")))?;
    let mut stdout = child.stdout.take();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(out) = stdout.as_mut() {
            let _ = out.read_to_string(&mut s);
        }
        s
    });
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if start.elapsed() > QEMU_TIMEOUT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(fw_err(format!("QEMU timed out after {QEMU_TIMEOUT:?}")));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(fw_err(format!("waiting for QEMU: {e}"))),
        }
    };
    let out = reader.join().unwrap_or_default();
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    if !status.success() {
        let last = out
            .lines()
            .rev()
            .find(|l| l.starts_with("error: "))
            .unwrap_or("");
        return Err(fw_err(format!(
            "QEMU exited with {status}: {last} {}",
            err.trim()
        )));
    }
    FirmwareRun::parse(&out)
}

/// How the firmware's decisions compare with the host's.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Slots compared.
    pub slots: usize,
    /// Slots whose decision text is identical (bit-identical reals).
    pub identical: usize,
    /// Largest relative difference |fw - host| / max(|host|, 1e-6) over every real of every
    /// decision (0 when all are identical).
    pub max_rel_diff: f64,
    /// Tokens that are not reals and differ (e.g. the update kind), as (slot, firmware, host).
    pub mismatches: Vec<(u32, String, String)>,
    /// Real-valued tokens that differ, as (slot, firmware `key=value`, host `key=value`).
    pub differences: Vec<(u32, String, String)>,
}

impl Comparison {
    /// Every slot bit-identical.
    pub fn bit_identical(&self) -> bool {
        self.identical == self.slots && self.mismatches.is_empty()
    }
}

fn reals(v: &str) -> Option<Vec<f64>> {
    v.split(',').map(parse_exact_real).collect()
}

/// The slots in which `a` and `b` decided exactly the same (equal decision lines, every real
/// to the bit); a slot missing from one of them counts as different.
pub fn identical(a: &[Decision<f32>], b: &[Decision<f32>]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.exact().to_string() == y.exact().to_string())
        .count()
}

/// Compares the firmware's decisions with the host's replay, slot by slot.
pub fn compare(fw: &FirmwareRun, host: &[Decision<f32>]) -> Comparison {
    let mut c = Comparison {
        slots: fw.slots.len().max(host.len()),
        identical: 0,
        max_rel_diff: 0.0,
        mismatches: Vec::new(),
        differences: Vec::new(),
    };
    if fw.slots.len() != host.len() {
        c.mismatches.push((
            0,
            format!("{} slots", fw.slots.len()),
            format!("{} slots", host.len()),
        ));
    }
    for (f, h) in fw.slots.iter().zip(host) {
        let ht = h.exact().to_string();
        if f.decision == ht {
            c.identical += 1;
            continue;
        }
        let (fm, hm) = (kv(&f.decision), kv(&ht));
        for (k, hv) in &hm {
            let fv = fm.get(k).copied().unwrap_or("");
            if fv == *hv {
                continue;
            }
            match (reals(fv), reals(hv)) {
                (Some(a), Some(b)) if a.len() == b.len() => {
                    for (x, y) in a.iter().zip(&b) {
                        let rel = (x - y).abs() / y.abs().max(1e-6);
                        c.max_rel_diff = c.max_rel_diff.max(rel);
                    }
                    c.differences
                        .push((f.n, format!("{k}={fv}"), format!("{k}={hv}")));
                }
                _ => c
                    .mismatches
                    .push((f.n, format!("{k}={fv}"), format!("{k}={hv}"))),
            }
        }
    }
    c
}

/// Flash and RAM of the firmware ELF, by section.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryMap {
    /// Allocated sections: (name, address, size, in flash?, in RAM?).
    pub sections: Vec<SectionUse>,
    /// Bytes of flash: every allocated section with contents in the file (code, constants,
    /// and the initial values of `.data`).
    pub flash_bytes: u64,
    /// Bytes of static RAM: every allocated section in RAM (`.data`, `.bss`, `.uninit`).
    pub ram_bytes: u64,
    /// The largest functions and objects: (name, size).
    pub largest: Vec<(String, u64)>,
}

/// One allocated section of the ELF.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionUse {
    /// Section name.
    pub name: String,
    /// Run-time address.
    pub address: u64,
    /// Size (bytes).
    pub size: u64,
    /// Stored in flash.
    pub flash: bool,
    /// Occupies RAM at run time.
    pub ram: bool,
}

/// Start of RAM on mps2-an386 (memory.x).
pub const RAM_ORIGIN: u64 = 0x2000_0000;

/// Reads the ELF at `elf` and sums its allocated sections into flash and RAM.
pub fn memory_map(elf: &Path) -> Result<MemoryMap> {
    use object::{Object, ObjectSection, ObjectSymbol, SectionFlags, SymbolKind};
    let data = std::fs::read(elf).map_err(|e| Error::io(elf, e))?;
    let file = object::File::parse(&*data)
        .map_err(|e| fw_err(format!("{}: not an ELF: {e}", elf.display())))?;
    let mut sections = Vec::new();
    for s in file.sections() {
        let alloc = match s.flags() {
            SectionFlags::Elf { sh_flags } => sh_flags & u64::from(object::elf::SHF_ALLOC) != 0,
            _ => false,
        };
        if !alloc || s.size() == 0 {
            continue;
        }
        let ram = s.address() >= RAM_ORIGIN;
        let flash = s.file_range().is_some();
        sections.push(SectionUse {
            name: s.name().unwrap_or("?").to_string(),
            address: s.address(),
            size: s.size(),
            flash,
            ram,
        });
    }
    let flash_bytes = sections.iter().filter(|s| s.flash).map(|s| s.size).sum();
    let ram_bytes = sections.iter().filter(|s| s.ram).map(|s| s.size).sum();
    let mut largest: Vec<(String, u64)> = file
        .symbols()
        .filter(|s| matches!(s.kind(), SymbolKind::Text | SymbolKind::Data) && s.size() > 0)
        .map(|s| {
            let name = s.name().unwrap_or("?");
            (format!("{:#}", rustc_demangle::demangle(name)), s.size())
        })
        .collect();
    largest.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    largest.truncate(12);
    Ok(MemoryMap {
        sections,
        flash_bytes,
        ram_bytes,
        largest,
    })
}

/// min, median (the middle sample, the lower one for an even count) and max of `xs`.
pub fn min_median_max(xs: &[u64]) -> Option<(u64, u64, u64)> {
    let mut v = xs.to_vec();
    v.sort_unstable();
    Some((*v.first()?, v[(v.len() - 1) / 2], *v.last()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    const OUT: &str = "start slots=2 state_bytes=600\n\
        calib ticks_per_kinsn=25600 overhead_insns=15\n\
        slot n=1 update=missed nis=0 snr=0 gain=16 tr=3.5 est=1,2,3,4,5,6 accel=- served=- | predict=100 wiretap=200 update=30 slot=340\n\
        slot n=2 update=accepted nis=0.5 snr=1e9 gain=16 tr=0.25 est=1,2,3,4,5,6.5 accel=- served=- | predict=101 wiretap=201 update=3000 slot=3310\n\
        stack peak_bytes=2048 pipeline_bytes=1024 predict=300 wiretap=500 update=700\n\
        kernel insns=1300 name=libm sincosf\n\
        done slots=2 errors=0\n";

    #[test]
    fn firmware_output_parses() {
        let r = FirmwareRun::parse(OUT).unwrap();
        assert_eq!(r.state_bytes, 600);
        assert_eq!(r.ticks_per_kinsn, 25600);
        assert_eq!(r.slots.len(), 2);
        assert_eq!(r.slots[1].n, 2);
        assert_eq!(r.stage("update"), vec![30, 3000]);
        assert_eq!(r.stage_names(), vec!["predict", "wiretap", "update"]);
        assert_eq!(r.slots[1].slot_insns, 3310);
        assert_eq!(r.stack_bytes, 2048);
        assert_eq!(r.pipeline_stack_bytes, 1024);
        assert_eq!(
            r.stage_stack_bytes,
            vec![
                ("predict".to_string(), 300),
                ("wiretap".to_string(), 500),
                ("update".to_string(), 700)
            ]
        );
        assert_eq!(r.kernels, vec![("libm sincosf".to_string(), 1300)]);
        assert!(r.slots[0].decision.ends_with("served=-"));
        assert!(FirmwareRun::parse("start slots=1 state_bytes=1\n").is_err());
        assert!(FirmwareRun::parse("error: recording: truncated\n").is_err());
    }

    #[test]
    fn statistics_take_the_middle_sample() {
        assert_eq!(min_median_max(&[5, 1, 3]), Some((1, 3, 5)));
        assert_eq!(min_median_max(&[4, 1, 3, 2]), Some((1, 2, 4)));
        assert_eq!(min_median_max(&[]), None);
    }

    #[test]
    fn the_runner_line_is_the_cargo_config_one() {
        let r = runner(&workspace_root()).unwrap();
        assert_eq!(r[0], "qemu-system-arm");
        assert!(r.iter().any(|a| a == "mps2-an386"));
        assert_eq!(r.last().map(String::as_str), Some("-kernel"));
    }
}
