//! `isnc results`: docs/results.md from a reproduction. The document is a function of the
//! reproduction's `summary.md` and `runs.csv` only (a committed fixture gives a committed
//! document, byte for byte), and its numbers are those `isnc reproduce` prints.

use isnc_host::paper::results::Reproduction;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A small reproduction (`isnc reproduce --scenarios paper --seeds 2`) and the document made
/// from it. `ISNC_BLESS=1 cargo test --release --test results` rewrites `expected.md` after an
/// intended change of the generator.
fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/results")
}

#[test]
fn the_document_of_a_committed_reproduction_is_stable() {
    let dir = fixture();
    let md = Reproduction::load(&dir)
        .expect("the fixture parses")
        .markdown("out/reproduce");
    let expected_path = dir.join("expected.md");
    if std::env::var_os("ISNC_BLESS").is_some() {
        std::fs::write(&expected_path, &md).unwrap();
    }
    let expected = std::fs::read_to_string(&expected_path).unwrap();
    assert!(
        md == expected,
        "isnc results changed its output for the fixture; if intended, rerun with ISNC_BLESS=1\n\
         --- made ---\n{md}"
    );
    // What a reader needs is there: the commands, the key numbers, every scheme, the claims.
    for needle in [
        "isnc reproduce --scenarios paper --seeds 2",
        "isnc results --from out/reproduce > docs/results.md",
        "## Key numbers",
        "| ISNC |",
        "| GS |",
        "| WNS |",
        "| SCSS |",
        "## Scenario `paper`",
        "### Leakage against the true wiretap channel",
    ] {
        assert!(md.contains(needle), "{needle:?} missing");
    }
}

#[test]
fn malformed_inputs_are_refused_naming_the_file() {
    let err = Reproduction::parse("# title\n\nsome text\n", "scenario\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("summary.md"), "{err}");
    let summary = std::fs::read_to_string(fixture().join("summary.md")).unwrap();
    let err = Reproduction::parse(&summary, "scenario,variant\npaper,paper\n")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("runs.csv") && err.contains("no column"),
        "{err}"
    );
    let missing = std::env::temp_dir().join("isnc-results-no-such-folder");
    let err = Reproduction::load(&missing).unwrap_err().to_string();
    assert!(err.contains("summary.md"), "{err}");
}

fn isnc(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_isnc"))
        .args(args)
        .output()
        .expect("run isnc");
    assert!(
        out.status.success(),
        "isnc {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn last_line(out: &std::process::Output) -> std::collections::HashMap<String, String> {
    let stdout = String::from_utf8_lossy(&out.stdout);
    stdout
        .lines()
        .last()
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
        })
        .collect()
}

/// The leading number of a table cell ("2.562 ± 0.004" -> 2.562).
fn number(cell: &str) -> f64 {
    cell.split_whitespace()
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("{cell:?} is not a number"))
}

#[test]
fn the_key_numbers_are_those_reproduce_prints() {
    let dir = std::env::temp_dir().join(format!("isnc-results-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let line = last_line(&isnc(&[
        "reproduce",
        "--scenarios",
        "paper",
        "--seeds",
        "2",
        "--out",
        d,
    ]));
    let file = dir.join("results.md");
    let written = last_line(&isnc(&[
        "results",
        "--from",
        d,
        "--out",
        file.to_str().unwrap(),
    ]));
    assert_eq!(written["scenarios"], "1");
    let md = std::fs::read_to_string(&file).unwrap();
    let row: Vec<&str> = md
        .lines()
        .find(|l| l.starts_with("| `paper` |"))
        .expect("the key-numbers row")
        .split(" | ")
        .collect();
    // | scenario | claims | ISNC rate | GS rate | ISNC / GS | NMSE | leakage | covered | NEES | bound / error |
    let close = |cell: &str, key: &str, tol: f64| {
        let v: f64 = line[key].parse().unwrap();
        assert!(
            (number(cell) - v).abs() <= tol,
            "{key}: results.md {cell:?}, reproduce {v}"
        );
    };
    assert!(
        row[1].starts_with(&format!("{} of 9", line["claims_hold"])),
        "{row:?}"
    );
    close(row[2], "isnc_rate", 6e-4);
    close(row[3], "gs_rate", 6e-4);
    close(row[5], "isnc_nmse_lin", 1.1e-4);
    assert!(
        row[6].contains(&format!("({}/", line["leakage_violations"])),
        "{row:?}"
    );
    assert_eq!(row[7], line["leakage_violations_covered"]);
    let (straight, turn) = row[8].split_once(" / ").unwrap();
    close(straight, "nees_straight", 6e-3);
    close(turn, "nees_turn", 6e-3);
    close(row[9].trim_end_matches(" |"), "bound_over_error", 1e-9);
    // The same reproduction gives the same document.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_isnc"))
        .args(["results", "--from", d])
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&again.stdout), md);
    let _ = std::fs::remove_dir_all(&dir);
}
