//! The core as Cortex-M4F flight firmware under QEMU against the host: the firmware is built
//! (`--profile firmware`), fed the paper scenario's closed-loop ISNC run (lambda = 0.5, L = 5,
//! core allocator) as a recording over semihosting (own state and the echo of the AN beam the
//! allocation chose, per slot), runs the whole slot (predict, navigate, wiretap, bound, allocate,
//! update), and its per-slot decisions must be **bit-identical** to the host's `f32` replay
//! of the same recording through the same core code. The host links the same libm as the firmware
//! (`nalgebra/libm-force` in isnc-host), so no tolerance is needed: a single differing bit fails.
//! (With the host's std trig instead, 5 of 187 slots differed by 1-2 ulp in the beam gain, SNR
//! and covariance trace, 2.8e-7 relative, from glibc vs libm `sincosf`.)
//!
//! QEMU's instruction counts are deterministic, so the test bounds them: each stage by a budget
//! set from the measurement (about 10 % above the largest count, a regression guard), the whole
//! slot by the 150 000; and flash, RAM and stack by the budgets.
//!
//! Skipped (with a message) only when `qemu-system-arm` is not installed; `.ci/run` installs it.

use isnc_host::firmware::{
    self, compare, min_median_max, BUDGET_FLASH_BYTES, BUDGET_RAM_BYTES, BUDGET_SLOT_INSNS,
    BUDGET_STACK_BYTES,
};
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::RunConfig;
use isnc_host::sim::recording::{flight_config, Recording};
use isnc_host::sim::schemes::ISNC_SET;

/// Per-stage instruction budgets: measured maximum on the `ideal-sic` preset's closed-loop ISNC
/// run (lambda = 0.5, L = 5, K = 10; rustc 1.95, opt-level 3, fat LTO) plus about 10 %, a
/// regression guard. Measured max (Gram-domain zero forcing + masking allocator with the
/// schedules screened by a necessary leakage condition before their masking; steering phases by
/// the f32 Taylor sincos; C4's half-space chosen among six per step, at most 1 + 6 L
/// projections; square roots by the FPU's vsqrt; inner products and beam sums six vectors per
/// pass, the vector acceptance two users per pass; the beams through Q = U M^H; the mask size by
/// the certificate's slope; the int8 x int16 products by SMLAD): predict 1574, navigate 10 500,
/// wiretap 652, bound 16 563, allocate 97 048 (114 872 at the previous stop, 144 278 and
/// 213 338 before, 374 258 before the screen), update 16 316 (the constant-velocity tracker with
/// the second-order term, the scenario's default; the IMM: predict 6748, update 32 439 before
/// that term). Since the other stages were trimmed (the same bits; docs/measurements.md,
/// firmware section): predict 1308, navigate 8164, wiretap 645, bound 13 234, allocate 98 579,
/// update 13 511; the guards of predict, navigate, bound and update follow them (about +10 %),
/// the allocator's keeps its room. A new stage needs an entry here.
const STAGE_BUDGETS: &[(&str, u64)] = &[
    ("predict", 1_450),
    ("navigate", 9_000),
    ("wiretap", 760),
    ("bound", 14_600),
    ("allocate", 107_000),
    ("update", 14_900),
];

// The whole slot's measured maximum on this recording is 137 392 with the allocator's relief
// (allocate 100 097; 140 963 before it, 158 812 at an earlier stop, 425 525 before the screen):
// within the budget (BUDGET_SLOT_INSNS = 150 000), which the test asserts (`isnc
// firmware-report --recordings 10` measures 142 014 at most over its 1870 slots).

/// Stack of each stage below the pipeline's frame (bytes), guarded at
/// about +10 % of the largest measured on this recording and the ten of `isnc firmware-report
/// --recordings 10` (an exception frame, 104 B with the FPU context, can land in any stage):
/// predict 992 (the constant-velocity prediction; the IMM's is out of line), navigate 2 176
/// (the C4 search; the problem filled in place), wiretap 440, bound 680, update 3 032 (the
/// iterated EKF with the prior by reference), allocate 4 568 (the stage's own frame, the
/// posterior information and the problem's channels, since the meter wraps the stage call;
/// the allocator's prepared problem and its two schedule buffers; the slot problem and the
/// allocation are in the firmware's static `SlotScratch`; 5 048 since the ball's allocation is
/// its own frame beside the set's, `allocate_near` dispatching). A new stage needs an entry
/// here.
const STAGE_STACK_BUDGETS: &[(&str, u64)] = &[
    ("predict", 1_100),
    ("navigate", 2_400),
    ("wiretap", 500),
    ("bound", 760),
    ("update", 3_350),
    ("allocate", 5_400),
];

#[test]
fn firmware_decisions_are_bit_identical_to_the_host_and_within_budget() {
    if !firmware::qemu_available() {
        eprintln!(
            "SKIPPED firmware test: qemu-system-arm is not installed \
             (apt-get install qemu-system-arm; .ci/run does)"
        );
        return;
    }
    let root = firmware::workspace_root();
    let elf = firmware::build(&root, &[]).expect("firmware builds");
    // The recording the budgets below were measured on: the -99 dBm preset (`ideal-sic`; the
    // `paper` preset's -85 dBm flight is another trajectory, `isnc firmware-report` measures it).
    let sc = Scenario::preset("ideal-sic").unwrap();
    let cfg = flight_config(&sc, 0.5, sc.seed);
    let flown = Recording::record(&sc, &cfg).unwrap();
    let rec = &flown.recording;
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("firmware-test-{}.bin", std::process::id()));
    rec.write(&path).unwrap();
    let fw = firmware::run(&root, &elf, &path).expect("the firmware runs under QEMU");
    let _ = std::fs::remove_file(&path);

    // -icount shift=10: 1.024 us per instruction at the 25 MHz SysTick clock, 25.6 ticks per
    // instruction; each reading is whole ticks, so the calibration may be one tick off.
    assert!(
        fw.ticks_per_kinsn.abs_diff(25_600) <= 2,
        "{} ticks per 1000 instructions",
        fw.ticks_per_kinsn
    );
    assert_eq!(fw.slots.len(), rec.slots.len());
    for s in fw.slots.iter().filter(|s| s.decision.contains("error=")) {
        eprintln!("firmware: slot {} fell back: {}", s.n, s.decision);
    }
    // A fallback is a defined outcome, not a failure, but it must stay rare: measured, one slot
    // (93) where the f32 prior information C_e^{-1}[n|n-1] fails its Cholesky check in the
    // allocation (the covariance is ill-conditioned in f32 there) and the slot jams only.
    assert!(fw.errors <= 2, "{} slots fell back", fw.errors);

    // Decisions: bit-identical to the host's f32 replay.
    let host = rec.replay::<f32>().unwrap();
    let cmp = compare(&fw, &host);
    assert!(
        cmp.bit_identical(),
        "{}/{} slots identical; differences {:?}; mismatches {:?}",
        cmp.identical,
        cmp.slots,
        &cmp.differences[..cmp.differences.len().min(6)],
        cmp.mismatches
    );
    // ... and the replay decides what the flight it was recorded from decided (the flight
    // flew the same pipeline in f32), in every slot.
    assert_eq!(firmware::identical(&flown.decisions, &host), host.len());

    // Instruction counts.
    let names = fw.stage_names();
    assert_eq!(
        names,
        ["predict", "navigate", "wiretap", "bound", "allocate", "update"]
    );
    for name in &names {
        let counts = fw.stage(name);
        let (lo, med, hi) = min_median_max(&counts).unwrap();
        eprintln!("firmware: {name}: min {lo} median {med} max {hi} instructions");
        let budget = STAGE_BUDGETS
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| *b)
            .unwrap_or_else(|| panic!("no instruction budget for stage `{name}`"));
        assert!(hi <= budget, "{name}: {hi} instructions > budget {budget}");
        // The meter measures something: every stage runs hundreds of instructions.
        assert!(lo >= 100, "{name}: {lo} instructions");
    }
    let slots: Vec<u64> = fw.slots.iter().map(|s| s.slot_insns).collect();
    let (lo, med, hi) = min_median_max(&slots).unwrap();
    eprintln!("firmware: whole slot: min {lo} median {med} max {hi} instructions");
    eprintln!(
        "firmware: whole slot max {hi} vs the issue's budget {BUDGET_SLOT_INSNS}: {}",
        if hi <= BUDGET_SLOT_INSNS {
            "within"
        } else {
            "OVER"
        }
    );
    assert!(hi <= BUDGET_SLOT_INSNS, "slot: {hi} instructions");
    // The whole slot is the stages plus glue: casting the inputs, the fallback's beam and
    // building the decision; measured ~5k.
    for s in &fw.slots {
        let sum: u64 = s.stages.iter().map(|(_, v)| v).sum();
        assert!(
            s.slot_insns >= sum && s.slot_insns <= sum + 10_000,
            "slot {}: {} vs stages {sum}",
            s.n,
            s.slot_insns
        );
    }

    // Memory.
    let mem = firmware::memory_map(&elf).unwrap();
    eprintln!(
        "firmware: flash {} B, static RAM {} B (state {} B), stack {} B",
        mem.flash_bytes, mem.ram_bytes, fw.state_bytes, fw.stack_bytes
    );
    // The budgets are reported; the measured figures (flash 169 156 B with the
    // covariance-fed bound, the test ratio and the GPB1 filter, 159 144 B before; over 128 KiB since
    // the IMM and the C4 search (121 668 B before; the blocked kernels, the slope search and the
    // triangle bounds added ~6 KiB at the previous stop, the kernels of several widths and the
    // tracker's second-order term ~6.6 KiB at this one); stack 6 444 B, within 8 KiB (the
    // firmware's 1.7 KiB frame, the allocation stage's ~4 KiB below the slot's); static RAM
    // 5 192 B (the pipeline state 1 744 B and the allocation's 3.4 KiB work space); static RAM +
    // stack 11 636 B) are guarded with ~5-10 % margin. The allocator's relief added 5.4 KiB of
    // flash (171 764 -> 177 164 B: its inner products and the relieved beam's sum are inlined
    // kernels), so the flash guard moved 176 000 -> 184 000. ISNC-E flying on the board (the
    // covariance's set, its certificate and allocator, reachable from every build since the
    // recording chooses the scheme) added ~22 KiB (177 212 -> 199 548 B; 193 684 B with its own
    // 3 x 3 eigensolver in place of nalgebra's): the guard is 204 000.
    for (what, x, budget) in [
        ("flash", mem.flash_bytes, BUDGET_FLASH_BYTES),
        (
            "static RAM + stack",
            mem.ram_bytes + fw.stack_bytes,
            BUDGET_RAM_BYTES,
        ),
        ("stack", fw.stack_bytes, BUDGET_STACK_BYTES),
    ] {
        let verdict = if x <= budget { "within" } else { "OVER" };
        eprintln!("firmware: {what} {x} B vs the issue's budget {budget} B: {verdict}");
    }
    assert!(mem.flash_bytes <= 204_000, "flash {} B", mem.flash_bytes);
    assert!(fw.stack_bytes <= 7_000, "stack {} B", fw.stack_bytes);
    assert!(mem.ram_bytes + fw.stack_bytes <= 13_200);
    // Per stage: every stage measured, each within its guard.
    let stacks: Vec<&str> = fw
        .stage_stack_bytes
        .iter()
        .map(|(k, _)| k.as_str())
        .collect();
    assert_eq!(stacks, names);
    for (stage, bytes) in &fw.stage_stack_bytes {
        eprintln!("firmware: stack of stage {stage}: {bytes} B");
        assert!(*bytes > 0 && *bytes < fw.pipeline_stack_bytes.max(1) + 1);
        let budget = STAGE_STACK_BUDGETS
            .iter()
            .find(|(n, _)| n == stage)
            .map(|(_, b)| *b)
            .unwrap_or_else(|| panic!("no stack budget for stage `{stage}`"));
        assert!(*bytes <= budget, "{stage}: {bytes} B of stack > {budget}");
    }
    eprintln!(
        "firmware: one slot uses {} B of stack",
        fw.pipeline_stack_bytes
    );
    assert!(fw.pipeline_stack_bytes > 256 && fw.pipeline_stack_bytes <= fw.stack_bytes);
    // The bare build has no kernel profile (`isnc firmware-report` builds that separately).
    assert!(fw.kernels.is_empty());
    // The pipeline state is in .bss and the stack was really painted and scrubbed.
    assert!(mem.ram_bytes >= fw.state_bytes);
    assert!(fw.stack_bytes >= 512);
}

/// ISNC-E on the board: the recording's mission carries the covariance's set, and the firmware
/// allocates over it (`isnc_core::allocation::allocate_over_set`) bit-identically to the host's
/// `f32` replay and to the flight. Its cost is printed and guarded against regressions (the
/// slot's budget is not met: docs/design.md §4, "ISNC-E on the board").
#[test]
fn isnc_e_flies_on_the_board_bit_identical_to_the_host() {
    if !firmware::qemu_available() {
        eprintln!("SKIPPED firmware test: qemu-system-arm is not installed");
        return;
    }
    let root = firmware::workspace_root();
    let elf = firmware::build(&root, &[]).expect("firmware builds");
    let sc = Scenario::preset("ideal-sic").unwrap();
    let cfg = RunConfig {
        scheme: &ISNC_SET,
        ..flight_config(&sc, 0.5, sc.seed)
    };
    let flown = Recording::record(&sc, &cfg).unwrap();
    let rec = &flown.recording;
    assert_eq!(
        rec.header.config.mission().uncertainty,
        isnc_core::mission::Uncertainty::Ellipsoid
    );
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("firmware-test-e-{}.bin", std::process::id()));
    rec.write(&path).unwrap();
    let fw = firmware::run(&root, &elf, &path).expect("the firmware runs under QEMU");
    let _ = std::fs::remove_file(&path);
    let host = rec.replay::<f32>().unwrap();
    let cmp = compare(&fw, &host);
    assert!(
        cmp.bit_identical(),
        "{}/{} slots identical; differences {:?}",
        cmp.identical,
        cmp.slots,
        &cmp.differences[..cmp.differences.len().min(6)],
    );
    assert_eq!(firmware::identical(&flown.decisions, &host), host.len());
    // It serves users (the set's allocation is not the all-AN fallback everywhere).
    let served: usize = host.iter().map(|d| d.served.len()).sum();
    assert!(
        served > host.len(),
        "{served} users served over {} slots",
        host.len()
    );
    let slots: Vec<u64> = fw.slots.iter().map(|s| s.slot_insns).collect();
    let (lo, med, hi) = min_median_max(&slots).unwrap();
    let (_, amed, ahi) = min_median_max(&fw.stage("allocate")).unwrap();
    eprintln!(
        "firmware ISNC-E: whole slot min {lo} median {med} max {hi} instructions (allocate \
         median {amed} max {ahi}); stack {} B",
        fw.stack_bytes
    );
    // Regression guards, about 10 % above the measurement on this recording (slot median
    // 280 022, max 677 581): not the slot's budget, which ISNC-E does not meet (docs/design.md
    // §4, "ISNC-E on the board"); its stack (7 320 B) within the 8 KiB.
    assert!(med <= 310_000, "ISNC-E slot median {med} instructions");
    assert!(hi <= 745_000, "ISNC-E slot max {hi} instructions");
    assert!(
        fw.stack_bytes <= BUDGET_STACK_BYTES,
        "ISNC-E stack {} B",
        fw.stack_bytes
    );
}
