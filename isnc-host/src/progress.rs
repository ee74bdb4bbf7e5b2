//! Progress of a campaign of closed-loop runs, counted in slots.
//!
//! A run of the SDP allocator takes minutes, so runs are too coarse a unit: the bar counts
//! slots (one tick per simulated slot, a loaded run's slots at once) and its ETA is the slot
//! rate's; a steady tick keeps the elapsed time moving between slots. On a stderr that is not a
//! terminal (a log file, CI), where indicatif draws nothing, a plain line is printed every
//! [`PLAIN_EVERY`] instead, and warnings are printed as plain lines in either case.
//!
//! While it lives, a [`Progress`] is the status [`crate::interrupt`] reports on SIGINT: slots
//! and runs done, and each run in progress with its slot.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Interval of the plain progress lines on a non-terminal stderr.
pub(crate) const PLAIN_EVERY: Duration = Duration::from_secs(30);

/// Interval of the bar's steady tick.
const STEADY_TICK: Duration = Duration::from_millis(500);

/// Counters shared by the workers and the SIGINT status.
struct State {
    label: String,
    runs_total: usize,
    slots_total: u64,
    runs_done: AtomicUsize,
    slots_done: AtomicU64,
    /// Runs in progress: id -> (name, slots done, slots of the run).
    in_flight: Mutex<BTreeMap<usize, (String, u64, u64)>>,
    /// What a rerun does with the work (the resume hint of the SIGINT report).
    resume: String,
    start: Instant,
}

impl State {
    /// "35/4114 slots, 3/22 runs done, 1 m 20 s, about 2 h 15 m left".
    fn line(&self) -> String {
        let done = self.slots_done.load(Ordering::Relaxed);
        let elapsed = self.start.elapsed();
        let left = (done > 0 && done < self.slots_total)
            .then(|| elapsed.mul_f64((self.slots_total - done) as f64 / done as f64));
        format!(
            "{done}/{} slots, {}/{} runs done, {} elapsed{}",
            self.slots_total,
            self.runs_done.load(Ordering::Relaxed),
            self.runs_total,
            duration(elapsed),
            left.map(|l| format!(", about {} left", duration(l)))
                .unwrap_or_default()
        )
    }

    /// The SIGINT status: the line, the runs in progress, and how to resume.
    fn status(&self) -> String {
        let flight: Vec<String> = self
            .in_flight
            .lock()
            .map(|m| {
                m.values()
                    .map(|(name, n, of)| format!("{name} at slot {n}/{of}"))
                    .collect()
            })
            .unwrap_or_default();
        format!(
            "during {} at {}; {}; {}",
            self.label,
            self.line(),
            if flight.is_empty() {
                "no run in progress".to_string()
            } else {
                format!("in progress (discarded): {}", flight.join(", "))
            },
            self.resume
        )
    }
}

/// A duration as "1 h 02 m", "3 m 05 s" or "12 s".
pub(crate) fn duration(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{} h {:02} m", s / 3600, s / 60 % 60)
    } else if s >= 60 {
        format!("{} m {:02} s", s / 60, s % 60)
    } else {
        format!("{s} s")
    }
}

/// The progress of one campaign (see the module doc).
pub(crate) struct Progress {
    bar: ProgressBar,
    state: Arc<State>,
    plain: bool,
    last_plain: Mutex<Instant>,
    _status: crate::interrupt::Status,
}

/// The bar style of every command: `template` (indicatif's syntax), drawn with `=> `; the default
/// bar if the template does not parse.
pub(crate) fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

impl Progress {
    /// A campaign of `runs` runs, `slots` slots in all; `label` prefixes every line, `resume`
    /// says what a rerun does (reported on SIGINT).
    pub(crate) fn new(label: &str, runs: usize, slots: u64, resume: String) -> Self {
        let plain = !std::io::stderr().is_terminal();
        let bar = if plain {
            ProgressBar::with_draw_target(Some(slots), ProgressDrawTarget::hidden())
        } else {
            ProgressBar::new(slots)
        };
        bar.set_style(style(
            "{prefix} [{bar:30}] {pos}/{len} slots, {msg}, {elapsed} ({eta} left)",
        ));
        bar.set_prefix(label.to_string());
        bar.set_message(format!("0/{runs} runs"));
        if !plain {
            bar.enable_steady_tick(STEADY_TICK);
        }
        let state = Arc::new(State {
            label: label.to_string(),
            runs_total: runs,
            slots_total: slots,
            runs_done: AtomicUsize::new(0),
            slots_done: AtomicU64::new(0),
            in_flight: Mutex::new(BTreeMap::new()),
            resume,
            start: Instant::now(),
        });
        let shared = Arc::clone(&state);
        Self {
            bar,
            state,
            plain,
            last_plain: Mutex::new(Instant::now()),
            _status: crate::interrupt::Status::set(move || shared.status()),
        }
    }

    /// A warning, as a plain line (outside the bar, so it survives any stderr).
    pub(crate) fn warn(&self, msg: &str) {
        self.bar
            .suspend(|| eprintln!("{}: warning: {msg}", self.state.label));
    }

    fn add_slots(&self, n: u64) {
        self.state.slots_done.fetch_add(n, Ordering::Relaxed);
        self.bar.inc(n);
        if self.plain {
            let mut last = self.last_plain.lock().unwrap_or_else(|e| e.into_inner());
            if last.elapsed() >= PLAIN_EVERY {
                *last = Instant::now();
                eprintln!("{}: {}", self.state.label, self.state.line());
            }
        }
    }

    fn run_done(&self) {
        let done = self.state.runs_done.fetch_add(1, Ordering::Relaxed) + 1;
        self.bar
            .set_message(format!("{done}/{} runs", self.state.runs_total));
    }

    /// Run `id` (named `name`, `slots` slots) starts.
    pub(crate) fn started(&self, id: usize, name: String, slots: u64) {
        if let Ok(mut m) = self.state.in_flight.lock() {
            m.insert(id, (name, 0, slots));
        }
    }

    /// Run `id` finished a slot.
    pub(crate) fn slot(&self, id: usize) {
        if let Ok(mut m) = self.state.in_flight.lock() {
            if let Some(e) = m.get_mut(&id) {
                e.1 += 1;
            }
        }
        self.add_slots(1);
    }

    /// Run `id` ended (finished or failed): the slots it did not tick are counted now, so the
    /// bar ends at its length whatever a run ticked.
    pub(crate) fn finished(&self, id: usize) {
        let entry = self
            .state
            .in_flight
            .lock()
            .ok()
            .and_then(|mut m| m.remove(&id));
        if let Some((_, ticked, of)) = entry {
            self.add_slots(of.saturating_sub(ticked));
        }
        self.run_done();
    }

    /// A run of `slots` slots loaded from the cache.
    pub(crate) fn loaded(&self, slots: u64) {
        self.add_slots(slots);
        self.run_done();
    }

    /// Ends the display (the SIGINT status is cleared when `self` drops).
    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_are_counted_and_the_status_names_the_runs_in_progress() {
        let p = Progress::new("test", 3, 30, "rerun to resume".into());
        p.loaded(10);
        p.started(1, "isnc-l0.5 s7".into(), 10);
        for _ in 0..4 {
            p.slot(1);
        }
        p.started(2, "gs s7".into(), 10);
        let status = p.state.status();
        assert!(status.contains("14/30 slots, 1/3 runs done"), "{status}");
        assert!(
            status.contains("isnc-l0.5 s7 at slot 4/10, gs s7 at slot 0/10"),
            "{status}"
        );
        assert!(status.ends_with("rerun to resume"), "{status}");
        // A run that ticked fewer slots than it has is topped up when it ends.
        p.finished(1);
        p.finished(2);
        assert!(
            p.state.line().starts_with("30/30 slots, 3/3 runs done"),
            "{}",
            p.state.line()
        );
        p.finish();
        assert_eq!(duration(Duration::from_secs(3725)), "1 h 02 m");
        assert_eq!(duration(Duration::from_secs(185)), "3 m 05 s");
    }
}
