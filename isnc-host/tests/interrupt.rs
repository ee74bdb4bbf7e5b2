//! SIGINT on a long `isnc reproduce`: the command stops with exit code 130, says where (slots,
//! runs, the runs in progress), leaves no temporary file, and a rerun resumes per run from the
//! cache.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isnc-sigint-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn reproduce(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_isnc"));
    c.args([
        "reproduce",
        "--scenarios",
        "paper",
        "--out",
        out.to_str().unwrap(),
    ])
    .args(extra)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    c
}

/// Finished cache entries (no temporary files).
fn entries(cache: &Path) -> Vec<String> {
    std::fs::read_dir(cache)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".json") && !n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

fn temps(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(".tmp"))
                .collect()
        })
        .unwrap_or_default()
}

/// Sends SIGINT to `child` once `ready` holds (polled), and waits for it.
fn interrupt(child: Child, ready: impl Fn() -> bool) -> (Option<i32>, String) {
    let start = Instant::now();
    while !ready() && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn sigint_stops_a_long_run_saying_where() {
    // SDP runs take minutes: the signal lands inside the first runs.
    let out = tmp("sdp");
    let child = reproduce(&out, &["--seeds", "1", "--allocator", "sdp"])
        .spawn()
        .unwrap();
    let cache = out.join("cache");
    let (code, err) = interrupt(child, || cache.is_dir());
    assert_eq!(code, Some(130), "{err}");
    for needle in [
        "isnc: interrupted (SIGINT) during isnc reproduce at ",
        "/5984 slots, 0/32 runs done",
        "run the same command again to resume",
    ] {
        assert!(err.contains(needle), "{needle:?} not in: {err}");
    }
    assert!(temps(&cache).is_empty(), "{:?}", temps(&cache));
    assert!(!out.join("summary.md").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_rerun_after_sigint_resumes_from_the_finished_runs() {
    let out = tmp("core");
    let cache = out.join("cache");
    let args = ["--seeds", "4"];
    let child = reproduce(&out, &args).spawn().unwrap();
    let (code, err) = interrupt(child, || !entries(&cache).is_empty());
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("interrupted (SIGINT)"), "{err}");
    assert!(temps(&cache).is_empty() && temps(&out).is_empty());
    let kept = entries(&cache).len();
    assert!((1..128).contains(&kept), "{kept} of 128 runs finished");
    let rerun = reproduce(&out, &args).output().unwrap();
    let err = String::from_utf8_lossy(&rerun.stderr);
    assert!(rerun.status.success(), "{err}");
    let want = format!("({} runs run, {kept} from the cache)", 128 - kept);
    assert!(err.contains(&want), "{want} not in: {err}");
    let _ = std::fs::remove_dir_all(&out);
}
