//! SIGINT (Ctrl-C): stop cleanly and say where.
//!
//! [`install`] sets a handler (the `ctrlc` crate) that, on the first SIGINT, prints what the
//! command was doing (the status a long step registered with [`Status::set`], e.g. "35/4114 slots,
//! 3/22 runs done"), removes this process's temporary files in the folders registered with
//! [`watch_dir`] (every result is written as temp + rename, [`crate::output`], so no result is
//! ever half-written; the writes in progress finish first and no new one starts), and exits
//! with code 130 (128 + SIGINT).
//!
//! **Resume.** Per run: a finished run is in the cache ([`crate::paper::runs`]) the moment it ends; a
//! rerun of the same command loads every finished run and runs the others, the runs that were
//! in progress starting again from slot 1.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Exit code after SIGINT (128 + signal 2).
pub(crate) const EXIT_CODE: i32 = 130;

type StatusFn = Arc<dyn Fn() -> String + Send + Sync>;

static STATUS: Mutex<Option<StatusFn>> = Mutex::new(None);
static DIRS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Installs the SIGINT handler (once per process; a second call is a no-op). A failure to
/// install it is a warning: the command then stops on SIGINT as a process does by default.
pub(crate) fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if let Err(e) = ctrlc::set_handler(on_interrupt) {
            eprintln!("isnc: warning: no SIGINT handler ({e}); Ctrl-C stops without a report");
        }
    });
}

/// What the handler prints and does (its own function, so a test can check the text).
fn on_interrupt() {
    eprintln!("\n{}", report());
    crate::output::block_writes();
    for dir in DIRS.lock().map(|d| d.clone()).unwrap_or_default() {
        crate::output::remove_own_temps(&dir);
    }
    std::process::exit(EXIT_CODE);
}

/// The interruption report: where the command was.
pub(crate) fn report() -> String {
    let status = STATUS.lock().ok().and_then(|s| s.as_ref().map(|f| f()));
    match status {
        Some(s) => format!("isnc: interrupted (SIGINT) {s}"),
        None => "isnc: interrupted (SIGINT)".into(),
    }
}

/// Registers `dir`: this process's temporary files in it are removed on SIGINT.
pub(crate) fn watch_dir(dir: impl Into<PathBuf>) {
    if let Ok(mut d) = DIRS.lock() {
        let dir = dir.into();
        if !d.contains(&dir) {
            d.push(dir);
        }
    }
}

/// The status of the long step in progress; cleared when dropped.
pub(crate) struct Status(());

impl Status {
    /// Registers `f`, called on SIGINT to say where the command is (e.g. "at 35/4114 slots:
    /// ..."), until the returned guard is dropped.
    pub(crate) fn set(f: impl Fn() -> String + Send + Sync + 'static) -> Self {
        if let Ok(mut s) = STATUS.lock() {
            *s = Some(Arc::new(f));
        }
        Self(())
    }
}

impl Drop for Status {
    fn drop(&mut self) {
        if let Ok(mut s) = STATUS.lock() {
            *s = None;
        }
    }
}
