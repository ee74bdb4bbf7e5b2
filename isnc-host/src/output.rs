//! Result files: written atomically (a temporary file in the same folder, then a rename), so an
//! interrupted run never leaves a half-written result; temporary files an interrupted run left
//! behind are removed by the next one ([`remove_stale_temps`]).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::RwLock;

/// Creates `dir` (and parents) or says which folder could not be created.
pub(crate) fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// A temporary file next to `path`, unique to this process and call: `.<name>.tmp<pid>-<k><ext>`
/// (`ext` keeps the extension last, for writers that pick the format from it, e.g. `.png`).
pub(crate) fn temp_path(path: &Path, ext: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp{}-{k}{ext}", std::process::id()))
}

/// Moves a finished temporary file onto `path` (removing the temporary file on failure).
pub(crate) fn commit(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        Error::io(path, e)
    })
}

/// Held (shared) by every [`write_atomic`] from its temporary file to the rename; taken
/// exclusively, for good, by [`block_writes`].
static WRITES: RwLock<()> = RwLock::new(());

/// Waits for the atomic writes in progress to finish and blocks new ones for the rest of the
/// process (SIGINT, [`crate::interrupt`]: after this no temporary file of [`write_atomic`]
/// appears, so the ones removed next are all there are).
pub(crate) fn block_writes() {
    std::mem::forget(WRITES.write().unwrap_or_else(|e| e.into_inner()));
}

/// Writes `bytes` to `path` atomically.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let _writing = WRITES.read().unwrap_or_else(|e| e.into_inner());
    let tmp = temp_path(path, "");
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })?;
    commit(&tmp, path)
}

/// Age after which a temporary file is taken as left behind by an interrupted run. A write takes
/// milliseconds; the margin keeps the temporary files of other processes sharing the folder (a
/// sharded campaign) alive.
pub(crate) const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(600);

/// Whether `name` is one of our temporary files (`.<name>.tmp<digits>...`).
pub(crate) fn is_temp_name(name: &str) -> bool {
    name.starts_with('.')
        && name.find(".tmp").is_some_and(|i| {
            name[i + 4..]
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_digit())
        })
}

/// Removes the temporary files in `dir` older than [`STALE_AFTER`]; returns how many.
pub(crate) fn remove_stale_temps(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !is_temp_name(&name) {
            continue;
        }
        let old = e
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > STALE_AFTER);
        if old && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// A result number as printed on a summary line: `format(x)` when `x` is finite, `na` otherwise
/// (no summary line prints NaN or inf).
pub(crate) fn shown(x: Option<f64>, format: impl Fn(f64) -> String) -> String {
    match x {
        Some(v) if v.is_finite() => format(v),
        _ => "na".into(),
    }
}

/// Removes this process's temporary files in `dir` (whatever their age: what an interrupted
/// write of this process left, [`crate::interrupt`]); returns how many.
pub(crate) fn remove_own_temps(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mine = format!(".tmp{}-", std::process::id());
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            is_temp_name(&name) && name.contains(&mine)
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_are_recognised_and_stale_ones_removed() {
        assert!(is_temp_name(".summary.md.tmp123-0"));
        assert!(is_temp_name(".paper-tradeoff.png.tmp9-3.png"));
        assert!(!is_temp_name("summary.md"));
        assert!(!is_temp_name(".tmpfoo"));
        let dir = std::env::temp_dir().join(format!("isnc-output-{}", std::process::id()));
        ensure_dir(&dir).unwrap();
        write_atomic(&dir.join("a.txt"), b"x").unwrap();
        let old = dir.join(".a.txt.tmp1-0");
        let fresh = dir.join(".a.txt.tmp2-0");
        std::fs::write(&old, b"").unwrap();
        std::fs::write(&fresh, b"").unwrap();
        let f = std::fs::File::options().write(true).open(&old).unwrap();
        f.set_modified(std::time::SystemTime::now() - 2 * STALE_AFTER)
            .unwrap();
        assert_eq!(remove_stale_temps(&dir), 1);
        assert!(!old.exists() && fresh.exists() && dir.join("a.txt").exists());
        // This process's own temporary files go whatever their age; others' stay.
        let own = temp_path(&dir.join("b.txt"), "");
        std::fs::write(&own, b"").unwrap();
        assert_eq!(remove_own_temps(&dir), 1);
        assert!(!own.exists() && fresh.exists());
        let f = |x: f64| format!("{x:.2}");
        assert_eq!(shown(Some(1.0), f), "1.00");
        for bad in [None, Some(f64::NAN), Some(f64::INFINITY)] {
            assert_eq!(shown(bad, f), "na");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
