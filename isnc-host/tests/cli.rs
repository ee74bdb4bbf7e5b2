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
    assert!(
        csv.starts_with("# isnc track: track.csv"),
        "the schema heads the file"
    );
    let rows = csv.lines().filter(|l| !l.starts_with('#')).count();
    assert_eq!(rows, 188, "header + 187 slots");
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

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("isnc-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn reproduce_writes_figures_summary_and_the_summary_line() {
    let dir = tmp("reproduce");
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--seeds",
        "2",
        "--out",
        s(&dir),
    ]);
    ok(&out);
    let kv = summary(&out);
    for k in [
        "claims_hold",
        "isnc_rate",
        "gs_rate",
        "isnc_nmse_lin",
        "leakage_violations",
        "leakage_rate",
        "nees_straight",
        "nees_turn",
        "seeds",
        "wall_s",
    ] {
        assert!(kv.contains_key(k), "missing {k} in {kv:?}");
    }
    assert_eq!(kv["seeds"], "2");
    let held: usize = kv["claims_hold"].parse().unwrap();
    assert!(held <= 9);
    // The leakage on the last line is the runs' own: their sum over runs.csv, per scheduled
    // user-slot.
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    // The schema comes first, as `#` lines (docs/outputs.md).
    assert!(csv.starts_with("# isnc reproduce: runs.csv"), "{csv}");
    let mut lines = csv.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (mut leaks, mut trials, mut rows) = (0u64, 0u64, 0);
    let mut isnc_rates = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[col("variant")] != "paper" {
            continue;
        }
        rows += 1;
        leaks += f[col("leakage_violations")].parse::<u64>().unwrap();
        trials += f[col("scheduled_user_slots")].parse::<u64>().unwrap();
        if f[col("scheme")] == "ISNC"
            && f[col("lambda")] == "0.5"
            && f[col("L")] == "5"
            && f[col("omega")] == "0"
        {
            isnc_rates.push(f[col("avg_rate")].parse::<f64>().unwrap());
        }
    }
    assert_eq!(rows, 2 * 24, "24 runs per seed");
    assert_eq!(kv["leakage_violations"], leaks.to_string());
    let rate: f64 = kv["leakage_rate"].parse().unwrap();
    assert!(
        (rate - leaks as f64 / trials as f64).abs() <= 1e-3 * rate.max(1e-12),
        "{rate} vs {leaks}/{trials}"
    );
    assert_eq!(isnc_rates.len(), 2);
    let mean = (isnc_rates[0] + isnc_rates[1]) / 2.0;
    let isnc_rate: f64 = kv["isnc_rate"].parse().unwrap();
    assert!(
        (isnc_rate - mean).abs() < 1e-4,
        "{isnc_rate} vs mean of {isnc_rates:?}"
    );
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(
        md.contains("| 9 |") && md.contains("aligns perfectly"),
        "the paper's sentences are quoted"
    );
    assert!(md.contains("Claim 9, two readings"));
    for f in [
        "paper-tradeoff.png",
        "paper-tradeoff.svg",
        "paper-ccdf-lambda.png",
        "paper-margin.png",
        "runs.csv",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // One spelling of the run's name: runs.csv's `run`, the series' file names.
    let run = "paper-isnc-L5-lambda0.5-omega0-core";
    assert!(csv.lines().any(|l| l.contains(&format!(",{run},"))));
    let rows = |name: &str| -> Vec<Vec<String>> {
        let text = std::fs::read_to_string(dir.join("series").join(name)).unwrap();
        assert!(text.starts_with("# isnc reproduce: series/"), "{name}");
        text.lines()
            .filter(|l| !l.starts_with('#'))
            .map(csv_fields)
            .collect()
    };
    // The per-seed series holds both seeds' slots; their mean is the means file's column.
    let means = rows(&format!("{run}.csv"));
    let seeds = rows(&format!("{run}.seeds.csv"));
    let col = |t: &[Vec<String>], name: &str| t[0].iter().position(|h| h == name).unwrap();
    assert_eq!((means.len(), seeds.len()), (1 + 187, 1 + 2 * 187));
    let (m, r) = (col(&means, "rate_sum_mean"), col(&seeds, "rate_sum"));
    for (n, row) in means.iter().enumerate().skip(1) {
        let per_seed: Vec<f64> = seeds[1..]
            .iter()
            .filter(|f| f[1] == n.to_string())
            .map(|f| f[r].parse().unwrap())
            .collect();
        assert_eq!(per_seed.len(), 2);
        let mean: f64 = row[m].parse().unwrap();
        assert!(
            (mean - (per_seed[0] + per_seed[1]) / 2.0).abs() <= 0.5e-4 + 1e-9,
            "slot {n}: {mean} vs {per_seed:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn one_run_as_json_and_csv_with_overrides() {
    let dir = tmp("run");
    std::fs::create_dir_all(&dir).unwrap();
    let csv_path = dir.join("run.csv");
    let out = isnc(&[
        "run",
        "--set",
        "system.slots=30",
        "--set",
        "system.noise_echo_dbm=-75",
        "--json",
        "--csv",
        s(&csv_path),
    ]);
    ok(&out);
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["run"], "paper-isnc-L5-lambda0.5-omega0-core");
    assert_eq!(doc["config"]["seed"], 2024);
    let slots = doc["slots"].as_array().unwrap();
    assert_eq!(slots.len(), 30, "system.slots=30 reached the run");
    // The CSV's rows are the JSON's slots, every real in full.
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(csv_fields)
        .collect();
    let rate = rows[0].iter().position(|h| h == "rate_sum").unwrap();
    let mut total = 0.0;
    for (row, slot) in rows[1..].iter().zip(slots) {
        let x: f64 = row[rate].parse().unwrap();
        assert_eq!(x, slot["rate_sum"].as_f64().unwrap());
        total += x;
    }
    let avg = doc["summary"]["avg_rate"].as_f64().unwrap();
    assert!(
        (avg - total / 30.0 / 10.0).abs() < 1e-12,
        "{avg} vs {total}"
    );
    // -75 dBm is not the preset's -85: the tracking differs from the preset's run.
    let base: serde_json::Value =
        serde_json::from_slice(&isnc(&["run", "--set", "system.slots=30", "--json"]).stdout)
            .unwrap();
    assert_ne!(
        base["summary"]["mean_nmse_lin"],
        doc["summary"]["mean_nmse_lin"]
    );
    // Bad overrides: the key and the reason, exit code 2.
    for (set, why) in [
        ("system.rcs=-0.1", "system.rcs"),
        ("system.g_mff=1", "g_mff"),
        ("system.slots", "expected key=value"),
        ("system.slots=[1,", "not a TOML value"),
        ("system=1", "a table"),
    ] {
        let out = isnc(&["run", "--set", set]);
        assert_eq!(out.status.code(), Some(2), "{set}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{set}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_shards_and_a_merge_equal_one_unsharded_run() {
    let (a, b) = (tmp("shard-a"), tmp("shard-b"));
    let args = |out: &std::path::Path, shard: Option<&str>| {
        let mut v: Vec<String> = [
            "reproduce",
            "--scenarios",
            "paper",
            "--seeds",
            "2",
            "--out",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        if let Some(sh) = shard {
            v.push("--shard".into());
            v.push(sh.into());
        }
        v
    };
    // Two shards in two processes at once, on one output folder.
    let spawn = |sh: &str| {
        Command::new(env!("CARGO_BIN_EXE_isnc"))
            .args(args(&a, Some(sh)))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (p0, p1) = (spawn("0/2"), spawn("1/2"));
    let (o0, o1) = (
        p0.wait_with_output().unwrap(),
        p1.wait_with_output().unwrap(),
    );
    ok(&o0);
    ok(&o1);
    let ran = |o: &std::process::Output| summary(o)["ran"].parse::<usize>().unwrap();
    assert_eq!(
        ran(&o0) + ran(&o1),
        2 * 32,
        "every run in exactly one shard"
    );
    assert!(ran(&o0) > 0 && ran(&o1) > 0);
    assert!(
        !a.join("summary.md").exists(),
        "a shard writes only the cache"
    );
    let merge = isnc(
        &args(&a, None)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    ok(&merge);
    let err = String::from_utf8_lossy(&merge.stderr);
    assert!(err.contains("(0 runs run, 64 from the cache)"), "{err}");
    let one = isnc(
        &args(&b, None)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    ok(&one);
    let (ma, mb) = (
        std::fs::read_to_string(a.join("summary.md")).unwrap(),
        std::fs::read_to_string(b.join("summary.md")).unwrap(),
    );
    assert!(ma == mb, "sharded and unsharded summaries differ");
    let strip = |o: &std::process::Output| {
        let mut kv = summary(o);
        kv.remove("wall_s");
        kv
    };
    assert_eq!(strip(&merge), strip(&one));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn cache_entries_are_checked_against_their_request() {
    let dir = tmp("cache-check");
    let run = || {
        isnc(&[
            "reproduce",
            "--scenarios",
            "paper",
            "--seeds",
            "1",
            "--out",
            s(&dir),
        ])
    };
    ok(&run());
    let before = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    let entry = |prefix: &str| {
        std::fs::read_dir(dir.join("cache"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.file_name().unwrap().to_string_lossy().starts_with(prefix))
            .unwrap()
    };
    // GS's result copied onto SCSS's entry; another code version on WNS's.
    let gs = entry("paper-gs-L5-lambda0.5-omega0-");
    let scss = entry("paper-scss-L5-lambda0.5-omega0-");
    std::fs::copy(&gs, &scss).unwrap();
    let wns = entry("paper-wns-L5-lambda0.5-omega0-");
    let text = std::fs::read_to_string(&wns).unwrap();
    let i = text.find("\"code_version\":\"").unwrap() + 16;
    let j = i + text[i..].find('"').unwrap();
    let forged = format!("{}forged{}", &text[..i], &text[j..]);
    std::fs::write(&wns, forged).unwrap();
    // Stale temporary files of an interrupted run, in the output and the cache folders.
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    let stale = [
        dir.join(".summary.md.tmp1-0"),
        dir.join("cache").join(".x.json.tmp1-0"),
    ];
    for p in &stale {
        std::fs::write(p, b"half").unwrap();
        std::fs::File::options()
            .write(true)
            .open(p)
            .unwrap()
            .set_modified(old)
            .unwrap();
    }
    let out = run();
    ok(&out);
    // stderr is a pipe here, not a terminal: the warnings must still be there.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning") && err.contains("instead of paper-scss-L5-lambda0.5-omega0-core"),
        "{err}"
    );
    assert!(err.contains("another code version"), "{err}");
    assert!(err.contains("(2 runs run, 30 from the cache)"), "{err}");
    let after = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(
        before == after,
        "the rerun results must be the requested runs"
    );
    for p in &stale {
        assert!(!p.exists(), "{} left behind", p.display());
    }
    let names: Vec<String> = walk(&dir);
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn walk(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p.to_string_lossy().into_owned());
        }
    }
    out
}

/// Fields of a CSV line with "quoted, fields".
fn csv_fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

fn paper_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper.toml"
    ))
    .unwrap()
}

#[test]
fn scenario_names_are_unique_and_safe_and_the_hash_is_of_the_content() {
    let dir = tmp("names");
    std::fs::create_dir_all(&dir).unwrap();
    let named = |file: &str, name: &str, extra: &str| {
        let p = dir.join(file);
        let text = paper_text().replace("name = \"paper\"", &format!("name = \"{name}\"")) + extra;
        std::fs::write(&p, text).unwrap();
        p
    };
    // Two scenarios named alike (also after sanitising) are refused, nothing run.
    let a = named("a.toml", "twin", "");
    let b = named("b.toml", "twin", "\n# another file\n");
    let out_dir = dir.join("out");
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        &format!("{},{}", s(&a), s(&b)),
        "--seeds",
        "1",
        "--out",
        s(&out_dir),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("both named") && err.contains("twin"), "{err}");
    let c = named("c.toml", "x.y", "");
    let d = named("d.toml", "x_y", "");
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        &format!("{},{}", s(&c), s(&d)),
        "--seeds",
        "1",
        "--out",
        s(&out_dir),
    ]);
    assert_eq!(out.status.code(), Some(2), "x.y and x_y share file names");
    // Hostile and dotted names stay inside --out and keep their own figures.
    let evil = named("evil.toml", "../../x", "");
    let dotted = named("dotted.toml", "paper.v2", "");
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        &format!("{},{}", s(&evil), s(&dotted)),
        "--seeds",
        "1",
        "--out",
        s(&out_dir),
    ]);
    ok(&out);
    for f in [
        "______x-tradeoff.png",
        "paper_v2-tradeoff.png",
        "paper_v2-rate-lambda.png",
        "paper_v2-trajectory-L5.svg",
    ] {
        assert!(out_dir.join(f).exists(), "{f}");
    }
    assert!(!dir.parent().unwrap().join("x-tradeoff.png").exists());
    assert!(!out_dir.join("paper.png").exists());
    let files = walk(&dir);
    assert!(files.iter().all(|f| f.starts_with(s(&dir))), "{files:?}");
    // A comment does not change the scenario's hash (its runs are reused); a value does.
    let e = named("e.toml", "paper.v2", "\n# only a comment\n");
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        s(&e),
        "--seeds",
        "1",
        "--out",
        s(&out_dir),
    ]);
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("(0 runs run,"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f = dir.join("f.toml");
    std::fs::write(
        &f,
        std::fs::read_to_string(&e)
            .unwrap()
            .replace("rcs = 0.1", "rcs = 0.2"),
    )
    .unwrap();
    let out = isnc(&[
        "reproduce",
        "--scenarios",
        s(&f),
        "--seeds",
        "1",
        "--out",
        s(&out_dir),
    ]);
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("(32 runs run, 0 from the cache)"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn calibrate_writes_the_map_and_shares_runs_with_reproduce() {
    let (rep, cal) = (tmp("cal-rep"), tmp("cal"));
    ok(&isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--seeds",
        "2",
        "--out",
        s(&rep),
    ]));
    let cache = rep.join("cache");
    let out = isnc(&[
        "calibrate",
        "--echo-dbm",
        "-85,-80",
        "--q-scale",
        "1",
        "--tracker-model",
        "cv",
        "--seeds",
        "2",
        "--out",
        s(&cal),
        "--cache",
        s(&cache),
    ]);
    ok(&out);
    let kv = summary(&out);
    assert_eq!(kv["cells"], "2");
    assert!(
        kv.contains_key("best_cell") && kv.contains_key("best_claims") && kv.contains_key("wall_s"),
        "{kv:?}"
    );
    // The -85 dBm, Q x 1 cell is the paper preset itself: its 2 x 24 runs come from reproduce's cache.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("(48 runs run, 48 from the cache)"), "{err}");
    let csv = std::fs::read_to_string(cal.join("map.csv")).unwrap();
    assert!(
        csv.starts_with("# isnc calibrate: map.csv"),
        "the schema heads the file"
    );
    let csv: String = csv
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(csv.lines().count(), 1 + 2 * 9, "a row per cell and claim");
    // The paper cell's claim counts agree with reproduce's summary line.
    let rep_kv = summary(&isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--seeds",
        "2",
        "--out",
        s(&rep),
    ]));
    let header = csv_fields(csv.lines().next().unwrap());
    let held_col = header.iter().position(|h| h == "claims_held").unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(csv_fields)
        .filter(|f| f[0] == "-85" && f[1] == "1" && f[2] == "cv")
        .collect();
    assert_eq!(rows.len(), 9);
    assert!(rows.iter().all(|f| f.len() == header.len()));
    assert_eq!(rows[0][held_col], rep_kv["claims_hold"]);
    let verdict_col = header.iter().position(|h| h == "verdict").unwrap();
    let holds = rows.iter().filter(|f| f[verdict_col] == "holds").count();
    assert_eq!(holds.to_string(), rep_kv["claims_hold"]);
    assert!(
        cal.join("map.png").exists() && cal.join("map.svg").exists() && cal.join("map.md").exists()
    );
    let out = isnc(&[
        "calibrate",
        "--tracker-model",
        "bogus",
        "--seeds",
        "1",
        "--out",
        s(&cal),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tracker-model"));
    let _ = std::fs::remove_dir_all(&rep);
    let _ = std::fs::remove_dir_all(&cal);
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
    // The whole grid (issue 16): >= 20 kinds x 3 severities x 5 seeds plus the fault-free runs,
    // and no leakage where the bound covered the true prediction error.
    let kinds: usize = kv["kinds"].parse().unwrap();
    assert!(kinds >= 20, "{kinds}");
    assert_eq!(kv["runs"].parse::<usize>().unwrap(), (kinds * 3 + 1) * 5);
    assert_eq!(kv["leakage_violations_covered"], "0");
    assert!(dir.join("stress.md").exists() && dir.join("stress-error.png").exists());
    // stress.csv: its schema in `#` lines, then a header and a row per run of as many fields.
    let csv = std::fs::read_to_string(dir.join("stress.csv")).unwrap();
    assert!(
        csv.starts_with("# isnc stress: stress.csv"),
        "the schema heads the file"
    );
    let rows: Vec<Vec<String>> = csv
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(csv_fields)
        .collect();
    assert_eq!(rows[0][0], "fault", "the header follows the schema lines");
    assert_eq!(rows.len() - 1, kv["runs"].parse::<usize>().unwrap());
    assert!(rows.iter().all(|r| r.len() == rows[0].len()));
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
