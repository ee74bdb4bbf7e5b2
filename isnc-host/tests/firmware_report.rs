//! `isnc firmware-report` as a user runs it (on the bare firmware ELF, so no kernel-profile build
//! is needed). Skipped, with a message, only without qemu-system-arm.

use isnc_host::firmware;
use std::process::Command;

fn isnc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_isnc"))
        .args(args)
        .output()
        .expect("run isnc")
}

#[test]
fn firmware_report_writes_the_table_and_the_summary_line() {
    if !firmware::qemu_available() {
        eprintln!("SKIPPED firmware-report test: qemu-system-arm is not installed");
        return;
    }
    let elf = firmware::build(&firmware::workspace_root(), &[]).expect("firmware builds");
    let dir = std::env::temp_dir().join(format!("isnc-cli-fw-{}", std::process::id()));
    let out = isnc(&[
        "firmware-report",
        "--out",
        dir.to_str().unwrap(),
        "--elf",
        elf.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap();
    let keys: Vec<&str> = last
        .split_whitespace()
        .map(|kv| kv.split_once('=').unwrap().0)
        .collect();
    assert_eq!(
        keys,
        [
            "slot_insns_median",
            "slot_insns_max",
            "flash_bytes",
            "ram_bytes",
            "stack_bytes",
            "bit_identical",
            "flight_identical",
            "recordings",
            "worst_recording"
        ]
    );
    // The default is one recording, the default flight, every slot bit-identical.
    assert!(last.contains(" recordings=1 "), "{last}");
    assert!(
        last.ends_with("worst_recording=seed2024-lambda0.5-none"),
        "{last}"
    );
    for key in ["bit_identical=", "flight_identical="] {
        let identical = last
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key))
            .unwrap();
        assert_eq!(identical, "187/187", "{last}");
    }
    let v = |k: &str| -> u64 {
        last.split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(v("slot_insns_median") > 1000 && v("slot_insns_median") <= v("slot_insns_max"));
    // The ELF's flash and RAM as the object crate reads them.
    let mem = firmware::memory_map(&elf).unwrap();
    assert_eq!(v("flash_bytes"), mem.flash_bytes);
    assert_eq!(v("ram_bytes"), mem.ram_bytes);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| **whole slot** |"), "{md}");
    assert!(md.contains("187/187 slots bit-identical"), "{md}");
    assert!(md.contains("`.text`"));
    assert!(dir.join("recording.bin").is_file() && dir.join("firmware.log").is_file());

    // A flight with its own mission (a bound margin of 2, as a new user would try it): the
    // firmware and the host replay decide what the flight decided, in every slot (before the
    // recording carried the margin, both replayed it with margin 1 and agreed with each other,
    // 187/187 bit-identical, but not with the flight).
    let m2 = dir.join("m2.toml");
    let text = isnc_host::scenario::preset_text("paper")
        .unwrap()
        .to_string()
        + "\n[bound]\nmargin = 2.0\n";
    std::fs::write(&m2, text).unwrap();
    let out = isnc(&[
        "firmware-report",
        "--scenario",
        m2.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--elf",
        elf.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap();
    assert!(
        last.contains(" bit_identical=187/187 flight_identical=187/187 "),
        "{last}"
    );
    let _ = std::fs::remove_dir_all(&dir);

    let out = isnc(&[
        "firmware-report",
        "--out",
        "/tmp/isnc-unused",
        "--elf",
        "/nonexistent.elf",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonexistent.elf"));
}
