//! Hostile input to the `isnc` binary (issue 16's probes): every size, count and index is
//! bounded, every slot file validated the same way for both allocators, and the presets are
//! found by a copied binary. Each probe must exit 2 with a message naming the key or flag, or
//! give a correct result.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn isnc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isnc"))
        .args(args)
        .output()
        .expect("run isnc")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isnc-bounds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Exit code 2 and every `needles` in stderr; nothing printed as a result.
fn refused(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn sizes_and_indices_are_bounded_with_the_flag_named() {
    // An index beyond the source is refused, never wrapped, and never allocated; the message
    // names the source's size N (4 lambdas x the period of the picks, `SlotSource::len`).
    let huge = isnc(&["slot", "dump", "--index", "10000000000"]);
    let err = String::from_utf8_lossy(&huge.stderr).into_owned();
    let n: usize = err
        .split("holds ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no size in: {err}"));
    assert!(n >= 4 * 186 && n.is_multiple_of(4), "{n}");
    let size = format!("{n} slots");
    for index in [
        "10000000000".to_string(),
        "100000".to_string(),
        n.to_string(),
    ] {
        let out = isnc(&["slot", "dump", "--index", &index]);
        refused(&out, &["--index", "out of range", &size]);
    }
    // The last index is a slot (and differs from the first: no wrap inside the range).
    let last = isnc(&["slot", "dump", "--index", &(n - 1).to_string()]);
    assert!(last.status.success());
    let first = isnc(&["slot", "dump", "--index", "0"]);
    assert_ne!(last.stdout, first.stdout);
    refused(
        &isnc(&["check", "navigation", "--samples", "100000000000"]),
        &["--samples", "1000000"],
    );
    refused(
        &isnc(&["check", "navigation", "--samples", "0"]),
        &["--samples"],
    );
    refused(
        &isnc(&["check", "allocation", "--slots", "0"]),
        &["--slots", "at least 1"],
    );
    refused(
        &isnc(&["check", "allocation", "--slots", "100000000000"]),
        &["--slots", &n.to_string()],
    );
    refused(
        &isnc(&["check", "bound", "--episodes", "1000000", "--draws", "1000"]),
        &["--episodes x --draws", "100000000"],
    );
    // 200 cells x 10 000 seeds: refused before a job is planned.
    let echo: Vec<String> = (0..200)
        .map(|i| format!("{}", -99.0 + 0.1 * f64::from(i)))
        .collect();
    let dir = tmp("calibrate");
    refused(
        &isnc(&[
            "calibrate",
            "--seeds",
            "10000",
            "--q-scale",
            "1",
            "--tracker-model",
            "cv",
            "--echo-dbm",
            &echo.join(","),
            "--out",
            s(&dir.join("out")),
            "--cache",
            s(&dir.join("cache")),
        ]),
        &["--seeds", "200 cells", "1000000"],
    );
    assert!(!dir.join("out").exists() && !dir.join("cache").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

fn paper_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml"))
        .unwrap()
}

#[test]
fn scenario_sizes_and_geometry_are_bounded_in_every_command() {
    let dir = tmp("scenario");
    let text = paper_text();
    let start = text.find("positions = [").unwrap();
    let open = start + text[start..].find('\n').unwrap() + 1;
    let close = open + text[open..].find("],").unwrap() + 2;
    let gu_outside = format!("{}  [-5000.0, 9000.0],{}", &text[..open], &text[close..]);
    let cases = [
        (
            "slots",
            text.replace("slots = 187 ", "slots = 100000000 "),
            vec!["system.slots", "10000"],
        ),
        (
            "iterations",
            text.replace("iterations = 3 ", "iterations = 1000000 "),
            vec!["tracker.iterations", "20"],
        ),
        (
            "gu",
            gu_outside,
            vec!["users.positions[0]", "outside the area"],
        ),
    ];
    for (name, body, needles) in cases {
        assert_ne!(body, text, "{name}: the edit must apply");
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, body).unwrap();
        let out_dir = dir.join(format!("out-{name}"));
        for args in [
            vec!["track", "--scenario", s(&f), "--out", s(&out_dir)],
            vec!["slot", "dump", "--scenario", s(&f)],
            vec!["check", "navigation", "--samples", "1", "--scenario", s(&f)],
            vec!["reproduce", "--scenarios", s(&f), "--out", s(&out_dir)],
        ] {
            let mut want = needles.clone();
            want.push(s(&f));
            refused(&isnc(&args), &want);
        }
        assert!(!out_dir.exists(), "{name}: nothing written");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The first slot of the check's source as JSON, edited by `edit`, written to `dir/name.json`.
fn slot_file(dir: &Path, name: &str, edit: impl Fn(&mut serde_json::Value)) -> PathBuf {
    let out = isnc(&["slot", "dump", "--index", "1"]);
    assert!(out.status.success());
    let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    edit(&mut v);
    let f = dir.join(format!("{name}.json"));
    std::fs::write(&f, serde_json::to_vec(&v).unwrap()).unwrap();
    f
}

fn scale_channels(v: &mut serde_json::Value, by: f64) {
    for c in v["channels"].as_array_mut().unwrap() {
        for part in ["re", "im"] {
            for x in c[part].as_array_mut().unwrap() {
                *x = serde_json::json!(x.as_f64().unwrap() * by);
            }
        }
    }
}

#[test]
fn slot_files_are_validated_the_same_way_for_both_allocators() {
    let dir = tmp("slot");
    let identity = |scale: f64| -> serde_json::Value {
        (0..6)
            .map(|i| {
                (0..6)
                    .map(|j| if i == j { scale } else { 0.0 })
                    .collect::<Vec<f64>>()
            })
            .collect::<Vec<_>>()
            .into()
    };
    let cases: Vec<(PathBuf, Vec<&str>)> = vec![
        (
            slot_file(&dir, "neg-info", |v| v["per_gain"] = identity(-1.0)),
            vec!["per_gain", "semidefinite"],
        ),
        (
            slot_file(&dir, "neg-omega", |v| v["omega"] = (-0.5).into()),
            vec!["omega", "negative"],
        ),
        (
            slot_file(&dir, "c-huge", |v| v["prior_covariance"] = identity(1e300)),
            vec!["prior_covariance[0][0]", "f32"],
        ),
        (
            slot_file(&dir, "c-asym", |v| v["prior_covariance"][0][1] = 0.5.into()),
            vec!["prior_covariance", "symmetric"],
        ),
        (
            slot_file(&dir, "h-1e150", |v| scale_channels(v, 1e150)),
            vec!["channels[0]", "f32"],
        ),
        // Entries f32 holds, an SNR it does not: the SINRs the core forms would overflow.
        (
            slot_file(&dir, "h-1e17", |v| scale_channels(v, 1e17)),
            vec!["channels[", "SNR", "f32"],
        ),
        (
            slot_file(&dir, "neg-sigma", |v| v["sigma_h2"] = (-1e-12).into()),
            vec!["sigma_h2", "negative"],
        ),
    ];
    for (f, needles) in &cases {
        for allocator in ["core", "sdp"] {
            let out = isnc(&["slot", "solve", s(f), "--allocator", allocator]);
            let mut want = needles.clone();
            want.push(s(f));
            refused(&out, &want);
        }
    }
    // The unedited file solves with finite numbers only (no `null` in the printed JSON).
    let good = slot_file(&dir, "good", |_| {});
    let out = isnc(&["slot", "solve", s(&good), "--allocator", "core"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("null") && !text.contains("NaN"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(v["objective"].as_f64().unwrap().is_finite());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_copied_binary_finds_the_presets_by_name_in_every_command() {
    let dir = tmp("copied");
    let bin = dir.join("isnc");
    std::fs::copy(env!("CARGO_BIN_EXE_isnc"), &bin).unwrap();
    let run = |args: &[&str]| {
        // A child forked by a parallel test may still hold the copy's write handle for a
        // moment (ETXTBSY, "Text file busy"): retry the exec briefly.
        for _ in 0..50 {
            match Command::new(&bin).args(args).current_dir(&dir).output() {
                Err(e) if e.raw_os_error() == Some(26) => {
                    std::thread::sleep(std::time::Duration::from_millis(100))
                }
                other => return other.unwrap(),
            }
        }
        panic!("{} stays busy", bin.display())
    };
    for preset in ["paper", "table-literal", "ideal-sic"] {
        let out = run(&["track", "--scenario", preset, "--out", "t"]);
        assert!(
            out.status.success(),
            "{preset}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("scenario={preset}")));
    }
    let out = run(&["slot", "dump", "--scenario", "ideal-sic", "--index", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(&[
        "check",
        "navigation",
        "--scenario",
        "table-literal",
        "--samples",
        "4",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A name that is neither a file nor a preset lists the presets.
    let out = run(&["track", "--scenario", "papr", "--out", "t"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("papr") && err.contains("paper, table-literal, ideal-sic"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
