//! The `isnc` binary as a user runs it.

use std::process::Command;

fn isnc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_isnc"))
        .args(args)
        .output()
        .expect("run isnc")
}

fn summary(out: &std::process::Output) -> std::collections::HashMap<String, String> {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default().to_string();
    last.split_whitespace()
        .filter_map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
        })
        .collect()
}

#[test]
fn track_writes_csv_figures_and_a_summary_line() {
    let dir = std::env::temp_dir().join(format!("isnc-cli-track-{}", std::process::id()));
    let out = isnc(&["track", "--chase", "0.95", "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kv = summary(&out);
    let err: f64 = kv["mean_pos_err_m"].parse().unwrap();
    let nmse: f64 = kv["mean_nmse_lin"].parse().unwrap();
    assert!(err > 0.0 && err < 1.0, "{kv:?}");
    assert!(nmse > 0.0 && nmse.is_finite());
    let csv = std::fs::read_to_string(dir.join("track.csv")).unwrap();
    assert_eq!(csv.lines().count(), 188, "header + 187 slots");
    for f in [
        "track_xy.png",
        "track_xy.svg",
        "track_nmse.png",
        "track_nmse.svg",
    ] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_gives_clear_errors() {
    let out = isnc(&["track", "--chase", "1.5", "--out", "/tmp/isnc-unused"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("chase"));
    let out = isnc(&["track", "--scenario", "/nonexistent.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));
    let out = isnc(&["track", "--out", "/proc/isnc-cannot-write"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/proc/isnc-cannot-write"));
}

#[test]
fn reproduce_writes_figures_summary_and_the_summary_line() {
    let dir = std::env::temp_dir().join(format!("isnc-cli-reproduce-{}", std::process::id()));
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kv = summary(&out);
    for k in [
        "claims_hold",
        "isnc_rate",
        "gs_rate",
        "isnc_nmse_lin",
        "leakage_violations",
        "wall_s",
    ] {
        assert!(kv.contains_key(k), "missing {k} in {kv:?}");
    }
    let held: usize = kv["claims_hold"].parse().unwrap();
    assert!(held <= 9);
    assert_eq!(kv["leakage_violations"], "0");
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(md.contains("| 9 |") && md.contains("holds"));
    for f in [
        "paper-tradeoff.png",
        "paper-tradeoff.svg",
        "paper-ccdf-lambda.png",
        "runs.csv",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stress_reports_no_panics() {
    let dir = std::env::temp_dir().join(format!("isnc-cli-stress-{}", std::process::id()));
    let out = isnc(&["stress", "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kv = summary(&out);
    assert_eq!(kv["panics"], "0");
    assert!(kv["runs"].parse::<usize>().unwrap() >= 10);
    assert!(dir.join("stress.md").exists() && dir.join("stress-error.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reproduce_refuses_bad_scenarios_and_unwritable_folders_clearly() {
    let dir = std::env::temp_dir().join(format!("isnc-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nseed = 1\n[system]\nusers = 3\n").unwrap();
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        bad.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("missing field"),
        "{err}"
    );
    assert!(
        !dir.join("o").exists(),
        "nothing written for a bad scenario"
    );
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--out",
        "/proc/isnc-cannot-write",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/proc/isnc-cannot-write"));
    let _ = std::fs::remove_dir_all(&dir);
}
