//! Derives the code version that keys the run cache (`isnc_host::runs::CODE_VERSION`): a hash of
//! every source file that determines a closed-loop run, so a change of the code invalidates the
//! cached runs without anyone bumping a number by hand.
//!
//! Hashed: `isnc-core/src/**` (the on-board pipeline and the int8 weights of the bound DNN),
//! `isnc-core/Cargo.toml`, `isnc-host/src/**` except the files that only read finished runs
//! ([`PRESENTATION`]), `isnc-host/Cargo.toml` and the workspace's `Cargo.lock` (dependency
//! versions, e.g. libm, change numbers too). It also links the system OpenBLAS.

use std::path::{Path, PathBuf};

/// Files and folders under `isnc-host/src` that only plan, read or present finished runs
/// (figures, claims, summaries, the results document, the CLI): editing them must not
/// invalidate the cache. Each must exist (the build fails otherwise), so a move cannot silently
/// drop it from the list.
const PRESENTATION: [&str; 11] = [
    "figure.rs",
    "output.rs",
    "progress.rs",
    "main.rs",
    "cli",
    "paper/claims",
    "paper/reproduce",
    "paper/calibrate.rs",
    "paper/stats.rs",
    "paper/results.rs",
    "paper/bound_size.rs",
];

/// FNV-1a (64 bit) from `basis`.
fn fnv1a(basis: u64, bytes: &[u8]) -> u64 {
    let mut h = basis;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn collect(dir: &Path, skip: &[PathBuf], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if skip.iter().any(|s| s == &p) {
            continue;
        }
        if p.is_dir() {
            collect(&p, skip, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    // Clarabel's SDP cones call BLAS and LAPACK; Debian's libopenblas-dev provides both in
    // `libopenblas.so` (docs/design.md §4).
    println!("cargo:rustc-link-lib=dylib=openblas");
    let host = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let root = host.parent().map(Path::to_path_buf).unwrap_or_default();
    let skip: Vec<PathBuf> = PRESENTATION
        .iter()
        .map(|f| host.join("src").join(f))
        .collect();
    for p in &skip {
        assert!(
            p.exists(),
            "build.rs PRESENTATION names {} which does not exist",
            p.display()
        );
    }
    let mut files = Vec::new();
    collect(&root.join("isnc-core/src"), &[], &mut files);
    collect(&host.join("src"), &skip, &mut files);
    for f in [
        root.join("isnc-core/Cargo.toml"),
        host.join("Cargo.toml"),
        root.join("Cargo.lock"),
    ] {
        if f.exists() {
            files.push(f);
        }
    }
    files.sort();
    let (mut a, mut b) = (0xcbf2_9ce4_8422_2325_u64, 0x6c62_272e_07bb_0142_u64);
    for f in &files {
        let rel = f
            .strip_prefix(&root)
            .unwrap_or(f)
            .to_string_lossy()
            .into_owned();
        let content = std::fs::read(f).unwrap_or_default();
        for part in [rel.as_bytes(), &[0], &content, &[0]] {
            a = fnv1a(a, part);
            b = fnv1a(b, part);
        }
    }
    println!("cargo:rustc-env=ISNC_CODE_VERSION={a:016x}{b:016x}");
    for p in [
        root.join("isnc-core/src"),
        root.join("isnc-core/Cargo.toml"),
        host.join("src"),
        host.join("Cargo.toml"),
        root.join("Cargo.lock"),
    ] {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}
