//! Closed-loop runs as content-addressed cache entries, and their lookup (what `reproduce`,
//! `calibrate` and `claims` share).
//!
//! * A [`Source`] is a scenario with its canonical text and its content hash (comments and
//!   formatting do not change it; any value does). Variants (another sigma_b^2, Q, margin, ...)
//!   are made by editing the parsed TOML ([`Source::with_edits`]), so the hash keys them too.
//! * A [`Job`] is (source, [`RunConfig`]): scenario, scheme, lambda, omega, L, allocator, seed.
//!   Its cache file is named by the hash of [`CODE_VERSION`], the scenario hash and the
//!   configuration; every loaded entry is checked against its request (configuration, scenario
//!   hash, code version) and run again, with a warning, when it does not match.
//! * [`run_jobs`] runs (or loads) jobs in parallel, optionally only a shard `I/N` of them, so a
//!   campaign can be split over processes or machines sharing the cache folder; a later run
//!   without a shard loads every finished entry and runs the rest.

use crate::error::{Error, Result};
use crate::output::{ensure_dir, remove_stale_temps, write_atomic};
use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::sim::closed_loop::{self, RunConfig};
use crate::sim::metrics::{RunSummary, SlotMetrics};
use crate::sim::schemes::{Scheme, ISNC};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The code version that keys the cache: a hash of the core's and the host's run-determining
/// source files and of `Cargo.lock`, computed at build time by `isnc-host/build.rs` (never
/// bumped by hand).
pub const CODE_VERSION: &str = env!("ISNC_CODE_VERSION");

/// A 128-bit content hash (two FNV-1a streams), as 32 hex digits. Not cryptographic: it names
/// cache entries, and every entry is checked against its request on load.
pub fn content_hash(bytes: &[u8]) -> String {
    let mut a = 0xcbf2_9ce4_8422_2325_u64;
    let mut b = 0x6c62_272e_07bb_0142_u64;
    for x in bytes {
        a ^= u64::from(*x);
        a = a.wrapping_mul(0x0100_0000_01b3);
        b ^= u64::from(*x);
        b = b.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{a:016x}{b:016x}")
}

pub use crate::scenario::safe_name;

/// A scenario with the text that determines it.
#[derive(Debug, Clone)]
pub struct Source {
    /// The parsed scenario.
    pub scenario: Scenario,
    /// Its TOML, parsed and re-serialised (sorted keys, no comments): what the hash covers.
    pub canonical: String,
    /// [`content_hash`] of `canonical`.
    pub hash: String,
    /// A label for this variant in outputs (the scenario name for a preset or file; with the
    /// edits for a variant, e.g. `paper margin=2`).
    pub label: String,
}

fn canonical_text(value: &toml::Value, path: &Path) -> Result<String> {
    toml::to_string(value).map_err(|e| Error::Scenario {
        file: path.to_path_buf(),
        message: format!("cannot re-serialise: {e}"),
    })
}

impl Source {
    /// A scenario by spec: a `.toml` file or a preset name ([`crate::scenario::resolve`]); the
    /// hash covers the content, wherever it came from.
    pub fn load(spec: &str) -> Result<Self> {
        let (text, origin) = crate::scenario::resolve(spec)?;
        Self::from_text(&text, &origin)
    }

    /// A scenario by spec with `overrides` applied ([`Scenario::resolve_with`]); without
    /// overrides the same source as [`Source::load`] (the same hash: the same cache entries).
    pub fn load_with(spec: &str, overrides: &[crate::scenario::Override]) -> Result<Self> {
        if overrides.is_empty() {
            return Self::load(spec);
        }
        Self::of(&Scenario::resolve_with(spec, overrides)?)
    }

    /// The source of a loaded scenario (its own text).
    pub fn of(scenario: &Scenario) -> Result<Self> {
        Self::from_text(&scenario.text, &scenario.file)
    }

    /// A source from scenario text; `path` names it in errors.
    pub fn from_text(text: &str, path: &Path) -> Result<Self> {
        // Parse the text as written first: its errors name the key and the line.
        let scenario = Scenario::parse(text, path)?;
        let value: toml::Value = toml::from_str(text).map_err(|e| Error::Scenario {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let canonical = canonical_text(&value, path)?;
        Ok(Self {
            label: scenario.name.clone(),
            hash: content_hash(canonical.as_bytes()),
            scenario,
            canonical,
        })
    }

    /// A variant: `edits` are (dotted key, value) pairs set in the TOML (tables created when
    /// missing), e.g. `("system.noise_echo_dbm", -75.0)`. The variant keeps the scenario's name
    /// (runs of the same settings share cache entries whatever asked for them); `label` names
    /// it in outputs. Values the scenario rejects are errors naming the key.
    pub fn with_edits(
        &self,
        edits: &[(&str, toml::Value)],
        label: impl Into<String>,
    ) -> Result<Self> {
        let mut value: toml::Value =
            toml::from_str(&self.canonical).map_err(|e| Error::Scenario {
                file: self.scenario.file.clone(),
                message: e.to_string(),
            })?;
        for (key, v) in edits {
            let mut table = value.as_table_mut().ok_or_else(|| Error::Scenario {
                file: self.scenario.file.clone(),
                message: "not a table".into(),
            })?;
            let parts: Vec<&str> = key.split('.').collect();
            for p in &parts[..parts.len() - 1] {
                table = table
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(Default::default()))
                    .as_table_mut()
                    .ok_or_else(|| Error::Scenario {
                        file: self.scenario.file.clone(),
                        message: format!("{key}: {p} is not a table"),
                    })?;
            }
            table.insert(parts[parts.len() - 1].to_string(), v.clone());
        }
        let canonical = canonical_text(&value, &self.scenario.file)?;
        let mut scenario = Scenario::parse(&canonical, &self.scenario.file)?;
        scenario.file = self.scenario.file.clone();
        Ok(Self {
            hash: content_hash(canonical.as_bytes()),
            scenario,
            canonical,
            label: label.into(),
        })
    }

    /// The value at a dotted key of the scenario's TOML, if present.
    pub fn get(&self, key: &str) -> Option<toml::Value> {
        let mut v: toml::Value = toml::from_str(&self.canonical).ok()?;
        for p in key.split('.') {
            v = v.as_table_mut()?.remove(p)?;
        }
        Some(v)
    }
}

/// Refuses two sources whose names collide (equal, or equal as file names): their runs, figures
/// and summaries would overwrite each other.
pub fn check_unique_names(sources: &[Source]) -> Result<()> {
    for (i, a) in sources.iter().enumerate() {
        for b in &sources[..i] {
            if safe_name(&a.scenario.name) == safe_name(&b.scenario.name) {
                return Err(Error::Argument {
                    name: "scenarios",
                    message: format!(
                        "scenarios {} and {} are both named {:?}{}: give each scenario its own `name`",
                        b.scenario.file.display(),
                        a.scenario.file.display(),
                        a.scenario.name,
                        if a.scenario.name == b.scenario.name {
                            String::new()
                        } else {
                            format!(" / {:?} (the same file name)", b.scenario.name)
                        }
                    ),
                });
            }
        }
    }
    Ok(())
}

/// One run to do: a configuration of a scenario source.
#[derive(Debug, Clone)]
pub struct Job {
    /// Index into the sources.
    pub source: usize,
    /// The run.
    pub config: RunConfig,
}

/// A finished run: what a cache entry holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// What was run.
    pub config: RunConfig,
    /// Content hash of the scenario it was run on ([`Source::hash`]).
    #[serde(default)]
    pub scenario_hash: String,
    /// [`CODE_VERSION`] of the code that ran it.
    #[serde(default)]
    pub code_version: String,
    /// Per slot (emptied by [`RunOptions::keep_slots`] = false after summarising).
    pub slots: Vec<SlotMetrics>,
    /// Averages.
    pub summary: RunSummary,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// The cache key of `config` on the scenario with hash `scenario_hash`.
pub fn cache_key(scenario_hash: &str, config: &RunConfig) -> String {
    content_hash(format!("{CODE_VERSION}|{scenario_hash}|{}", config.key()).as_bytes())
}

/// The cache file of `config` on `source`.
pub fn entry_path(cache: &Path, source: &Source, config: &RunConfig) -> PathBuf {
    cache.join(format!(
        "{}-s{}-{}.json",
        config.slug(),
        config.seed,
        cache_key(&source.hash, config)
    ))
}

/// A shard `I/N`: this process runs the jobs whose index (in cache-key order) is I mod N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 0-based index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected I/N, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: I is not a number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: N is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("{s:?}: need 0 <= I < N"));
        }
        Ok(Self { index, count })
    }
}

/// How [`run_jobs`] runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Run only this share of the jobs (the others are neither run nor loaded).
    pub shard: Option<Shard>,
    /// Keep the per-slot metrics in memory (false: only the summaries, for large campaigns).
    pub keep_slots: bool,
    /// Prefix of the progress bar and of warnings.
    pub label: String,
}

/// What [`run_jobs`] did.
#[derive(Debug, Default)]
pub struct Outcome {
    /// One entry per job, in the jobs' order; None for jobs outside the shard.
    pub results: Vec<Option<RunResult>>,
    /// Jobs run now.
    pub ran: usize,
    /// Jobs loaded from the cache.
    pub loaded: usize,
    /// Cache entries that did not match their request or could not be read (run again).
    pub rejected: usize,
}

/// Why a loaded entry does not answer the request (None: it does).
fn mismatch(r: &RunResult, source: &Source, config: &RunConfig) -> Option<String> {
    if r.config != *config {
        Some(format!(
            "holds the run {} (seed {}) instead of {} (seed {})",
            r.config.slug(),
            r.config.seed,
            config.slug(),
            config.seed
        ))
    } else if r.scenario_hash != source.hash {
        Some(format!(
            "was run on another scenario text (hash {:?}, requested {})",
            r.scenario_hash, source.hash
        ))
    } else if r.code_version != CODE_VERSION {
        Some(format!(
            "was run by another code version ({:?}, this is {CODE_VERSION})",
            r.code_version
        ))
    } else {
        None
    }
}

/// Ticks the progress once per simulated slot of run `id`.
struct Tick<'a> {
    progress: &'a Progress,
    id: usize,
}

impl closed_loop::Observer<f64> for Tick<'_> {
    fn finished(
        &mut self,
        _n: usize,
        _rx: &isnc_core::pipeline::Reception<f64>,
        _decision: &isnc_core::pipeline::Decision<f64, Error>,
        _metrics: &SlotMetrics,
    ) {
        self.progress.slot(self.id);
    }
}

/// Runs (or loads from `cache`) every job, in parallel, with progress on stderr counted in slots
/// (per-slot ticks, a steady tick, ETA from the slot rate). Warnings are printed as
/// plain lines outside the bar, so they survive a stderr that is not a terminal. On SIGINT
/// the command stops saying where; a rerun resumes per run.
pub fn run_jobs(
    sources: &[Source],
    jobs: &[Job],
    cache: &Path,
    opts: &RunOptions,
) -> Result<Outcome> {
    // Canonical order (cache keys) for the shard assignment, independent of the plan's order.
    let keys: Vec<String> = jobs
        .iter()
        .map(|j| cache_key(&sources[j.source].hash, &j.config))
        .collect();
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by(|&a, &b| keys[a].cmp(&keys[b]));
    let mut mine = vec![true; jobs.len()];
    if let Some(sh) = opts.shard {
        for (rank, &j) in order.iter().enumerate() {
            mine[j] = rank % sh.count == sh.index;
        }
    }
    let todo = mine.iter().filter(|m| **m).count();
    let slots: u64 = jobs
        .iter()
        .zip(&mine)
        .filter(|(_, m)| **m)
        .map(|(j, _)| sources[j.source].scenario.params().slots as u64)
        .sum();
    let progress = Progress::new(
        &opts.label,
        todo,
        slots,
        format!(
            "the finished runs are in {}; run the same command again to resume (finished runs \
             load from the cache, the runs in progress start again from slot 1)",
            cache.display()
        ),
    );
    // After the progress exists: from here on, SIGINT reports where the campaign is.
    ensure_dir(cache)?;
    remove_stale_temps(cache);
    crate::interrupt::watch_dir(cache);
    let ran = std::sync::atomic::AtomicUsize::new(0);
    let loaded = std::sync::atomic::AtomicUsize::new(0);
    let rejected = std::sync::atomic::AtomicUsize::new(0);
    let warn = |msg: String| progress.warn(&msg);
    let results: Vec<Result<Option<RunResult>>> = jobs
        .par_iter()
        .zip(mine.par_iter())
        .enumerate()
        .map(|(index, (job, &mine))| {
            if !mine {
                return Ok(None);
            }
            let src = &sources[job.source];
            let path = entry_path(cache, src, &job.config);
            if let Ok(bytes) = std::fs::read(&path) {
                match serde_json::from_slice::<RunResult>(&bytes) {
                    Ok(mut r) => match mismatch(&r, src, &job.config) {
                        None => {
                            if !opts.keep_slots {
                                r.slots = Vec::new();
                            }
                            loaded.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            progress.loaded(src.scenario.params().slots as u64);
                            return Ok(Some(r));
                        }
                        Some(why) => {
                            rejected.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            warn(format!(
                                "cache entry {} {why}; running it again",
                                path.display()
                            ))
                        }
                    },
                    Err(e) => {
                        rejected.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        warn(format!(
                            "cache entry {} unreadable ({e}); running it again",
                            path.display()
                        ))
                    }
                }
            }
            let start = std::time::Instant::now();
            progress.started(
                index,
                format!("{} s{}", job.config.slug(), job.config.seed),
                src.scenario.params().slots as u64,
            );
            let slots = closed_loop::run_observed(
                &src.scenario,
                &job.config,
                &mut Tick {
                    progress: &progress,
                    id: index,
                },
            );
            progress.finished(index);
            let slots = slots?;
            let summary = crate::sim::metrics::summarize(&slots, src.scenario.params().users);
            let mut r = RunResult {
                config: job.config.clone(),
                scenario_hash: src.hash.clone(),
                code_version: CODE_VERSION.to_string(),
                slots,
                summary,
                wall_s: start.elapsed().as_secs_f64(),
            };
            let json = serde_json::to_vec(&r).map_err(|e| Error::Argument {
                name: "cache",
                message: e.to_string(),
            })?;
            write_atomic(&path, &json)?;
            if !opts.keep_slots {
                r.slots = Vec::new();
            }
            ran.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            Ok(Some(r))
        })
        .collect();
    progress.finish();
    Ok(Outcome {
        results: results.into_iter().collect::<Result<_>>()?,
        ran: ran.into_inner(),
        loaded: loaded.into_inner(),
        rejected: rejected.into_inner(),
    })
}

/// The settings of a run within a scenario, seed aside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    /// Scheme.
    pub scheme: &'static Scheme,
    /// lambda.
    pub chase: f64,
    /// L.
    pub look_ahead: usize,
    /// omega.
    pub omega: f64,
}

impl Setting {
    /// ISNC at (lambda, L, omega).
    pub fn isnc(chase: f64, look_ahead: usize, omega: f64) -> Self {
        Self {
            scheme: &ISNC,
            chase,
            look_ahead,
            omega,
        }
    }

    /// A baseline at the paper's lambda = 0.5, L = 5 and `omega`.
    pub fn baseline(scheme: &'static Scheme, omega: f64) -> Self {
        Self {
            scheme,
            chase: 0.5,
            look_ahead: 5,
            omega,
        }
    }

    /// Whether `c` has these settings.
    pub fn matches(&self, c: &RunConfig) -> bool {
        c.scheme == self.scheme
            && (c.chase - self.chase).abs() < 1e-12
            && c.look_ahead == self.look_ahead
            && (c.omega - self.omega).abs() < 1e-12
    }
}

/// The runs of one scenario variant over its seeds (what claims and figures read).
#[derive(Debug, Clone, Default)]
pub struct RunSet<'a> {
    /// The runs.
    pub runs: Vec<&'a RunResult>,
}

impl<'a> RunSet<'a> {
    /// The runs of `results` made on the scenario with hash `scenario_hash`.
    pub fn of(results: &'a [RunResult], scenario_hash: &str) -> Self {
        Self {
            runs: results
                .iter()
                .filter(|r| r.scenario_hash == scenario_hash)
                .collect(),
        }
    }

    /// The runs with `setting`, by seed.
    pub fn seeds(&self, setting: Setting) -> BTreeMap<u64, &'a RunResult> {
        self.runs
            .iter()
            .filter(|r| setting.matches(&r.config))
            .map(|r| (r.config.seed, *r))
            .collect()
    }

    /// The run with `setting` at the smallest seed (the one shown in per-run figures).
    pub fn first(&self, setting: Setting) -> Option<&'a RunResult> {
        self.seeds(setting).into_values().next()
    }

    /// Per-seed values of `f` over the seeds where every setting of `settings` has a run (the
    /// pairing of a comparison); None when some setting has no run at all.
    pub fn paired(
        &self,
        settings: &[Setting],
        f: impl Fn(&[&RunSummary]) -> f64,
    ) -> Option<Vec<f64>> {
        let maps: Vec<BTreeMap<u64, &RunResult>> =
            settings.iter().map(|s| self.seeds(*s)).collect();
        if maps.iter().any(|m| m.is_empty()) {
            return None;
        }
        let values: Vec<f64> = maps[0]
            .keys()
            .filter(|seed| maps.iter().all(|m| m.contains_key(seed)))
            .map(|seed| {
                let s: Vec<&RunSummary> = maps.iter().map(|m| &m[seed].summary).collect();
                f(&s)
            })
            .collect();
        (!values.is_empty()).then_some(values)
    }

    /// The distinct seeds of the set.
    pub fn seed_list(&self) -> Vec<u64> {
        let mut s: Vec<u64> = self.runs.iter().map(|r| r.config.seed).collect();
        s.sort_unstable();
        s.dedup();
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_safe_file_names() {
        assert_eq!(safe_name("paper"), "paper");
        assert_eq!(safe_name("table-literal"), "table-literal");
        assert_eq!(safe_name("../../x"), "______x");
        assert_eq!(safe_name("paper.v2"), "paper_v2");
        assert_eq!(safe_name("a/b\\c d"), "a_b_c_d");
        assert_eq!(safe_name(""), "scenario");
    }

    #[test]
    fn shards_parse_and_refuse_nonsense() {
        assert_eq!(
            "1/4".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 4 }
        );
        for bad in ["4/4", "0/0", "x/2", "1", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_hash_covers_values_not_comments_and_edits_key_variants() {
        let base = Source::load("paper").unwrap();
        let text = base.scenario.text.to_string();
        let commented =
            Source::from_text(&format!("# a comment\n{text}\n"), Path::new("c.toml")).unwrap();
        assert_eq!(commented.hash, base.hash);
        // Setting a value to what it is keeps the hash; another value changes it and the
        // scenario.
        let same = base
            .with_edits(
                &[("system.noise_echo_dbm", toml::Value::Float(-85.0))],
                "same",
            )
            .unwrap();
        assert_eq!(same.hash, base.hash);
        let v = base
            .with_edits(&[("system.noise_echo_dbm", toml::Value::Float(-75.0))], "v")
            .unwrap();
        assert_ne!(v.hash, base.hash);
        assert!((v.scenario.params().noise_echo / 10f64.powf(-10.5) - 1.0).abs() < 1e-9);
        assert_eq!(v.scenario.name, "paper");
        let m = base
            .with_edits(&[("bound.margin", toml::Value::Float(2.0))], "m")
            .unwrap();
        assert_eq!(m.scenario.mission().bound_margin, 2.0);
        // A bad value is the scenario's error, naming the key.
        let e = base
            .with_edits(&[("bound.margin", toml::Value::Float(-1.0))], "bad")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bound.margin"), "{e}");
        // The cache key separates scenario texts, configurations and seeds.
        let c = crate::paper::reproduce::plan("paper", crate::sim::closed_loop::Allocator::Core, 1)
            .remove(0);
        let mut c2 = c.clone();
        c2.seed = 2;
        assert_ne!(cache_key(&base.hash, &c), cache_key(&v.hash, &c));
        assert_ne!(cache_key(&base.hash, &c), cache_key(&base.hash, &c2));
        assert_eq!(CODE_VERSION.len(), 32);
    }
}
