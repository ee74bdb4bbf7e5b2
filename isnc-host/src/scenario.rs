//! Scenario files: every Table I value, the GU layout, the E-UAV and tracker settings, the
//! default mission and the seed, as TOML (`scenarios/paper.toml`, ...). Unknown keys and bad
//! values are errors naming the key and the file.
//!
//! **One configuration.** A file deserialises into the core's own types, validated once by
//! [`Config::new`]: `[system]` is [`Params`] in its file form (powers in dB / dBm, converted on
//! load by the core's serde adapters, `isnc_core::params::db`) plus the default mission's
//! lambda (`chase`) and omega; `[tracker]` is [`TrackerConfig`]; the optional `[navigation]`
//! is [`NavConfig`] (absent: the paper's); `[bound]` holds the mission's bound settings,
//! `margin` (default 1) and `input` (`"covariance"`, the default, or `"paper"`); the
//! look-ahead L is a run setting (default 5, [`Mission::paper`]).
//!
//! **Presets.** The shipped scenarios are embedded in the binary ([`PRESETS`]): a copied `isnc`
//! finds `paper` wherever it runs. Every command names its scenario through [`resolve`]: a path
//! to an existing file, else a preset name.
//!
//! **Bounds.** [`MAX_SLOTS`] slots (the simulation keeps per-slot metrics); the core bounds the
//! rest ([`Config::new`]: every GU inside the flight area's horizontal extent `[q_min, q_max]`,
//! the flight box above the ground, the tracker's iterations and rejections).

use crate::error::{Error, Result};
use isnc_core::bound::BoundInput;
use isnc_core::config::Config;
use isnc_core::mission::Mission;
use isnc_core::navigation::NavConfig;
use isnc_core::params::Params;
use isnc_core::tracking::TrackerConfig;
use isnc_core::K_MAX;
use nalgebra::{Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The shipped scenarios, embedded in the binary at build time: (name, TOML text).
pub const PRESETS: [(&str, &str); 3] = [
    ("paper", include_str!("../../scenarios/paper.toml")),
    (
        "table-literal",
        include_str!("../../scenarios/table-literal.toml"),
    ),
    ("ideal-sic", include_str!("../../scenarios/ideal-sic.toml")),
];

/// The scenario every command uses by default.
pub const DEFAULT: &str = "paper";

/// Largest `system.slots` (N) accepted: 10 000 slots, 53 times the paper's N = 187 (a run keeps
/// its per-slot metrics, about 200 bytes a slot, and a campaign keeps many runs).
pub const MAX_SLOTS: usize = 10_000;

/// The label a preset's errors and outputs name it by (it has no file).
fn preset_origin(name: &str) -> PathBuf {
    PathBuf::from(format!("{name} (embedded preset)"))
}

/// The embedded text of preset `name`, if there is one.
pub fn preset_text(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Where a scenario spec points: the text and the name errors give it. `spec` is a path to an
/// existing file (read from disk), else the name of a preset ([`PRESETS`], embedded). The one
/// resolver of every command's `--scenario`.
pub fn resolve(spec: &str) -> Result<(Cow<'static, str>, PathBuf)> {
    let path = Path::new(spec);
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        return Ok((Cow::Owned(text), path.to_path_buf()));
    }
    if let Some(text) = preset_text(spec) {
        return Ok((Cow::Borrowed(text), preset_origin(spec)));
    }
    Err(Error::Scenario {
        file: path.to_path_buf(),
        message: format!("no such file, and not a preset ({})", preset_names()),
    })
}

/// "the presets are paper, table-literal, ideal-sic": what an unknown name's error lists.
fn preset_names() -> String {
    let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
    format!("the presets are {}", names.join(", "))
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    seed: u64,
    /// Table I in its file form, with the default mission's `chase` and `omega`.
    system: toml::Table,
    users: Users,
    eve: Eve,
    tracker: TrackerConfig<f64>,
    #[serde(default)]
    navigation: NavConfig<f64>,
    #[serde(default)]
    bound: Bound,
}

/// `[bound]`: the mission's bound settings (optional table, each key optional).
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Bound {
    /// Factor on the DNN's sigma_h^2 (1 = the network as trained).
    margin: f64,
    /// What the DNN is fed: `"covariance"` (the default) or `"paper"` (the diagonal, no
    /// calibrated margin).
    input: BoundInput,
}

impl Default for Bound {
    fn default() -> Self {
        let m = Mission::<f64>::paper();
        Self {
            margin: m.bound_margin,
            input: m.bound_input,
        }
    }
}

/// `[users]`: the GU layout on the ground.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Users {
    layout_seed: u64,
    positions: Vec<[f64; 2]>,
}

/// `[eve]`: the initial E-UAV estimate's error.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Eve {
    initial_sd: [f64; 6],
}

/// A loaded, validated scenario in SI units.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Preset name (`paper`, `table-literal`, ...).
    pub name: String,
    /// Where it was loaded from (a path, or `<name> (embedded preset)`).
    pub file: PathBuf,
    /// The TOML text it was parsed from (what the run cache hashes).
    pub text: Arc<str>,
    /// Seed of the world's random draws.
    pub seed: u64,
    /// Table I, the GUs, the default mission, the tracker and the navigator, validated.
    pub config: Config<f64>,
    /// Seed the GU layout was generated from ([`random_users`]), as recorded in the file.
    pub layout_seed: u64,
    /// Standard deviations of the initial E-UAV estimate error (also the initial covariance).
    pub initial_sd: Vector6<f64>,
}

/// A configuration error as the scenario file names it: the key (`system.<file key>` for
/// Table I, `system.chase` / `system.omega`, `bound.margin`, `tracker.<key>`,
/// `tracker.model.imm.<key>`, `users.positions[i]`) and the reason.
fn scenario_message(e: &isnc_core::Error) -> String {
    let (field, reason) = match *e {
        isnc_core::Error::InvalidParameter { field, reason } => (field, reason),
        isnc_core::Error::InvalidUser { index, reason } => {
            return format!("users.positions[{index}]: {reason}")
        }
        _ => return e.to_string(),
    };
    let key = match field {
        "bound_margin" => "bound.margin".into(),
        "chase" | "omega" => format!("system.{field}"),
        "users" => "users.positions".into(),
        "gate" => "tracker.gate_nis".into(),
        "process_noise"
        | "inflation"
        | "iterations"
        | "max_rejections"
        | "lost_position_trace"
        | "reinit_snr" => format!("tracker.{field}"),
        "quiet_noise" | "jump_variance" | "switch_prob" | "stay_prob" => {
            format!("tracker.model.imm.{field}")
        }
        "omega_c3" | "omega_c4" | "max_iterations" | "tolerance" => {
            format!("navigation.{field}")
        }
        f => format!("system.{}", Params::<f64>::file_key(f)),
    };
    format!("{key}: {reason}")
}

/// Takes `key` out of `table` as a float (an integer is accepted too).
fn take_real(table: &mut toml::Table, key: &str) -> std::result::Result<f64, String> {
    match table.remove(key) {
        Some(toml::Value::Float(x)) => Ok(x),
        Some(toml::Value::Integer(i)) => Ok(i as f64),
        Some(other) => Err(format!("system.{key}: expected a number, got {other}")),
        None => Err(format!("system: missing field `{key}`")),
    }
}

impl Scenario {
    /// Loads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// A shipped preset by name (`paper`, `table-literal`, `ideal-sic`), from the text embedded
    /// in the binary.
    pub fn preset(name: &str) -> Result<Self> {
        let text = preset_text(name).ok_or_else(|| Error::Scenario {
            file: PathBuf::from(name),
            message: format!("not a preset ({})", preset_names()),
        })?;
        Self::parse(text, &preset_origin(name))
    }

    /// A scenario by spec: a file path or a preset name ([`resolve`]).
    pub fn resolve(spec: &str) -> Result<Self> {
        let (text, origin) = resolve(spec)?;
        Self::parse(&text, &origin)
    }

    /// Table I.
    pub fn params(&self) -> &Params<f64> {
        self.config.params()
    }

    /// The default mission (lambda, omega, L = 5, the bound margin).
    pub fn mission(&self) -> &Mission<f64> {
        self.config.mission()
    }

    /// The GU positions (entries past `params.users` are zero).
    pub fn users(&self) -> &[Vector3<f64>; K_MAX] {
        self.config.users()
    }

    /// Parses and validates scenario text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let err = |message: String| Error::Scenario {
            file: path.to_path_buf(),
            message,
        };
        let f: File =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let mut system = f.system;
        let chase = take_real(&mut system, "chase").map_err(err)?;
        let omega = take_real(&mut system, "omega").map_err(err)?;
        let params: Params<f64> = toml::Value::Table(system)
            .try_into()
            .map_err(|e: toml::de::Error| err(format!("system: {}", e.message())))?;
        if params.slots > MAX_SLOTS {
            return Err(err(format!(
                "system.slots: {} slots, the maximum is {MAX_SLOTS}",
                params.slots
            )));
        }
        let users: Vec<Vector3<f64>> = f
            .users
            .positions
            .iter()
            .map(|p| Vector3::new(p[0], p[1], 0.0))
            .collect();
        if users.len() != params.users {
            return Err(err(format!(
                "users.positions: {} positions for system.users = {}",
                users.len(),
                params.users
            )));
        }
        let mission = Mission {
            chase,
            omega,
            bound_margin: f.bound.margin,
            bound_input: f.bound.input,
            ..Mission::paper()
        };
        let config = Config::new(params, &users, mission, f.tracker, f.navigation)
            .map_err(|e| err(scenario_message(&e)))?;
        if f.eve.initial_sd.iter().any(|x| !x.is_finite() || *x <= 0.0) {
            return Err(err("eve.initial_sd: must be positive and finite".into()));
        }
        Ok(Self {
            name: f.name,
            file: path.to_path_buf(),
            text: Arc::from(text),
            seed: f.seed,
            config,
            layout_seed: f.users.layout_seed,
            initial_sd: Vector6::from_row_slice(&f.eve.initial_sd),
        })
    }
}

/// A scenario name as a safe file-name stem: ASCII letters, digits, `-` and `_` kept, every other
/// character `_` (so `../../x` stays inside the output folder and `paper.v2` keeps its figures
/// apart from `paper`'s); empty names become `scenario`.
pub fn safe_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "scenario".into()
    } else {
        s
    }
}

/// One override of a scenario field, `key=value` (`isnc <command> --set key=value`,
/// `isnc.Scenario.__setitem__` in Python): `key` is the field's dotted path in the file
/// (`system.noise_echo_dbm`, `tracker.gate_nis`, `bound.margin`, ...), `value` a TOML value
/// (`-75`, `[0.0, 0.0, 60.0]`, `"paper"`; a bare word that is not TOML is taken as a string,
/// so `bound.input=paper` works unquoted).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted key, e.g. `system.noise_echo_dbm`.
    pub key: String,
    /// The new value.
    pub value: toml::Value,
}

impl Override {
    /// An override of dotted `key` (letters, digits and `_` between the dots) with `value`.
    pub fn new(key: &str, value: toml::Value) -> std::result::Result<Self, String> {
        let key = key.trim();
        let bad_key = key.is_empty()
            || key
                .split('.')
                .any(|p| p.is_empty() || !p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
        if bad_key {
            return Err(format!(
                "{key:?} is not a dotted scenario key (e.g. system.noise_echo_dbm)"
            ));
        }
        Ok(Self {
            key: key.to_string(),
            value,
        })
    }

    /// An override of `key` with a value given as TOML text (a bare word: a string).
    pub fn parse_value(key: &str, value: &str) -> std::result::Result<Self, String> {
        let value = value.trim();
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"));
        let value = match parsed {
            Some(v) => v,
            None if !value.is_empty() && !value.contains(['[', ']', '{', '}', '"', '\'']) => {
                toml::Value::String(value.to_string())
            }
            None => return Err(format!("{}: {value:?} is not a TOML value", key.trim())),
        };
        Self::new(key, value)
    }
}

impl std::str::FromStr for Override {
    type Err = String;

    /// Parses `key=value` ([`Override::parse_value`]).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("{s:?}: expected key=value, e.g. system.noise_echo_dbm=-75"))?;
        Self::parse_value(key, value)
    }
}

/// Sets `key` (dotted) to `value` in `table`, creating the optional tables (`[bound]`,
/// `[navigation]`) when missing; `origin` names the scenario in errors.
fn set_in(table: &mut toml::Table, o: &Override, origin: &Path) -> Result<()> {
    let err = |message: String| Error::Scenario {
        file: origin.to_path_buf(),
        message,
    };
    let parts: Vec<&str> = o.key.split('.').collect();
    let mut t = table;
    for (i, p) in parts[..parts.len() - 1].iter().enumerate() {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .ok_or_else(|| {
                err(format!(
                    "--set {}: {} is a value, not a table",
                    o.key,
                    parts[..=i].join(".")
                ))
            })?;
    }
    let leaf = parts[parts.len() - 1];
    if let Some(toml::Value::Table(_)) = t.get(leaf) {
        return Err(err(format!(
            "--set {}: a table; set one of its keys ({}.<key>)",
            o.key, o.key
        )));
    }
    // An integer for a real field reads as the real (`--set system.noise_echo_dbm=-75`).
    let value = match (t.get(leaf), &o.value) {
        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
        _ => o.value.clone(),
    };
    t.insert(leaf.to_string(), value);
    Ok(())
}

impl Scenario {
    /// The scenario with `overrides` applied to its file and validated as a file is (unknown
    /// keys and bad values are errors naming the key). The text becomes the edited TOML
    /// (re-serialised: comments are dropped), so the run cache tells the variant apart.
    pub fn with_overrides(&self, overrides: &[Override]) -> Result<Self> {
        if overrides.is_empty() {
            return Ok(self.clone());
        }
        let mut table: toml::Table = toml::from_str(&self.text).map_err(|e| Error::Scenario {
            file: self.file.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        for o in overrides {
            set_in(&mut table, o, &self.file)?;
        }
        let text = toml::to_string(&table).map_err(|e| Error::Scenario {
            file: self.file.clone(),
            message: format!("cannot re-serialise: {e}"),
        })?;
        Self::parse(&text, &self.file)
    }

    /// A scenario by spec ([`Scenario::resolve`]) with `overrides` applied
    /// ([`Scenario::with_overrides`]): what every command's `--scenario` and `--set` name.
    pub fn resolve_with(spec: &str, overrides: &[Override]) -> Result<Self> {
        Self::resolve(spec)?.with_overrides(overrides)
    }

    /// The value at dotted `key` of the scenario's file, in the file's form (powers in dB /
    /// dBm as written), if the file sets it.
    pub fn get(&self, key: &str) -> Option<toml::Value> {
        let mut v: toml::Value = toml::from_str(&self.text).ok()?;
        for p in key.split('.') {
            v = v.as_table_mut()?.remove(p)?;
        }
        Some(v)
    }
}

/// The GU layout of docs/design.md §3: `k` users uniform in [50, 450]^2 from a seeded ChaCha8
/// stream (what the shipped scenario files hold for their `users.layout_seed`).
pub fn random_users(seed: u64, k: usize) -> Vec<[f64; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k)
        .map(|_| [rng.gen_range(50.0..450.0), rng.gen_range(50.0..450.0)])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_load_and_hold_their_generated_layout() {
        for name in ["paper", "table-literal", "ideal-sic"] {
            let s = Scenario::preset(name).unwrap();
            assert_eq!(s.name, name);
            // The embedded text is the repository's file.
            let on_disk = std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml")),
            )
            .unwrap();
            assert_eq!(&*s.text, on_disk);
            let f: File = toml::from_str(&s.text).unwrap();
            let expect = random_users(s.layout_seed, s.params().users);
            for (a, b) in expect.iter().zip(f.users.positions.iter()) {
                assert!(
                    (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
                    "{name}: layout is stale"
                );
            }
        }
        let p = *Scenario::preset("paper").unwrap().params();
        let t = *Scenario::preset("table-literal").unwrap().params();
        let i = *Scenario::preset("ideal-sic").unwrap().params();
        // -85 dBm (the calibration map's cell), -50 dBm (Table I), -99 dBm (ideal SIC).
        assert!((p.noise_echo / 3.1623e-12 - 1.0).abs() < 1e-3);
        assert!((i.noise_echo / 1.2589e-13 - 1.0).abs() < 1e-3);
        assert!((t.noise_echo / 1e-8 - 1.0).abs() < 1e-9);
        assert!((p.beta0 - 10f64.powf(-2.5)).abs() < 1e-15);
    }

    fn paper_text() -> String {
        preset_text("paper").unwrap().to_string()
    }

    #[test]
    fn specs_resolve_to_files_or_presets() {
        let p = Scenario::resolve("paper").unwrap();
        assert_eq!(p.name, "paper");
        assert!(p.file.to_string_lossy().contains("embedded preset"));
        let dir = std::env::temp_dir().join(format!("isnc-resolve-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("mine.toml");
        std::fs::write(
            &f,
            paper_text().replace("name = \"paper\"", "name = \"mine\""),
        )
        .unwrap();
        let m = Scenario::resolve(f.to_str().unwrap()).unwrap();
        assert_eq!((m.name.as_str(), m.file.as_path()), ("mine", f.as_path()));
        let e = Scenario::resolve("papr").unwrap_err().to_string();
        assert!(
            e.contains("papr") && e.contains("not a preset") && e.contains("ideal-sic"),
            "{e}"
        );
        // The preset-only lookup words it the same way.
        let p = Scenario::preset("papr").unwrap_err().to_string();
        assert_eq!(
            p,
            "scenario papr: not a preset (the presets are paper, table-literal, ideal-sic)"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sizes_and_geometry_are_bounded() {
        let path = Path::new("big.toml");
        let cases = [
            (
                "slots = 187 ",
                "slots = 100000000 ",
                "system.slots",
                "maximum is 10000",
            ),
            (
                "iterations = 3 ",
                "iterations = 1000000 ",
                "tracker.iterations",
                "maximum is 20",
            ),
            (
                "max_rejections = 3 ",
                "max_rejections = 4000000000 ",
                "tracker.max_rejections",
                "maximum",
            ),
            (
                "q_min = [0.0, 0.0, 50.0]",
                "q_min = [0.0, 0.0, 0.0]",
                "system.q_min",
                "above",
            ),
        ];
        for (from, to, key, why) in cases {
            let text = paper_text();
            assert!(text.contains(from), "{from}");
            let e = Scenario::parse(&text.replace(from, to), path)
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains(why), "{e}");
        }
        // A GU outside the area: the first position moved to (-5000, 9000).
        let text = paper_text();
        let start = text.find("positions = [").unwrap();
        let open = start + text[start..].find("\n").unwrap() + 1;
        let close = open + text[open..].find("],").unwrap() + 2;
        let moved = format!("{}  [-5000.0, 9000.0],{}", &text[..open], &text[close..]);
        let e = Scenario::parse(&moved, path).unwrap_err().to_string();
        assert!(
            e.contains("users.positions[0]") && e.contains("outside the area"),
            "{e}"
        );
        // At the maxima, the scenario loads.
        let text = paper_text()
            .replace("slots = 187 ", "slots = 10000 ")
            .replace("iterations = 3 ", "iterations = 20 ");
        let s = Scenario::parse(&text, path).unwrap();
        assert_eq!(
            (s.params().slots, s.config.tracker().iterations),
            (MAX_SLOTS, isnc_core::tracking::MAX_ITERATIONS)
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_name_key_and_file() {
        let path = Path::new("bad.toml");
        let text = paper_text().replace("g_mf = ", "g_mff = ");
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("g_mff"), "{e}");

        let text = paper_text().replace("rcs = 0.1", "rcs = -0.1");
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("system.rcs") && e.contains("positive"),
            "{e}"
        );

        let text = paper_text().replace("p_max_dbm = 30.0", "p_max_dbm = nan");
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(e.contains("system.p_max_dbm"), "{e}");

        let text = paper_text().replace("inflation = 4.0", "inflation = 0.5");
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(e.contains("tracker.inflation"), "{e}");

        let e = Scenario::load("/nonexistent/x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/x.toml"), "{e}");
    }

    #[test]
    fn overrides_parse_set_and_validate_like_the_file() {
        let o: Override = "system.noise_echo_dbm=-75".parse().unwrap();
        assert_eq!(
            (o.key.as_str(), &o.value),
            ("system.noise_echo_dbm", &toml::Value::Integer(-75))
        );
        let word: Override = "bound.input=paper".parse().unwrap();
        assert_eq!(word.value, toml::Value::String("paper".into()));
        let arr: Override = "system.q_min=[0.0, 0.0, 60.0]".parse().unwrap();
        assert!(matches!(arr.value, toml::Value::Array(ref a) if a.len() == 3));
        for bad in ["system.slots", "a..b=1", "=1", "system.slots=[1,"] {
            assert!(bad.parse::<Override>().is_err(), "{bad}");
        }
        let p = Scenario::preset("paper").unwrap();
        let edited = p
            .with_overrides(&[o, word, "system.slots=40".parse().unwrap()])
            .unwrap();
        // -75 dBm = 10^-10.5 W (an integer for a real field reads as the real).
        assert!((edited.params().noise_echo / 10f64.powf(-10.5) - 1.0).abs() < 1e-9);
        assert_eq!(edited.params().slots, 40);
        assert_eq!(edited.mission().bound_input, BoundInput::Paper);
        assert_eq!(edited.get("system.slots"), Some(toml::Value::Integer(40)));
        assert_eq!(p.params().slots, 187, "the original is unchanged");
        for (o, why) in [
            ("system.rcs=-0.1", "system.rcs"),
            ("system.g_mff=1", "g_mff"),
            ("system=1", "a table"),
            ("seed.x=1", "not a table"),
        ] {
            let e = p
                .with_overrides(&[o.parse().unwrap()])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(why) && e.contains("paper (embedded preset)"),
                "{o}: {e}"
            );
        }
    }

    #[test]
    fn the_bound_input_is_read_with_its_default() {
        let path = Path::new("b.toml");
        let m = *Scenario::parse(&paper_text(), path).unwrap().mission();
        assert_eq!(
            (m.bound_input, m.bound_margin),
            (BoundInput::Covariance, 1.0)
        );
        let text = format!("{}\n[bound]\ninput = \"paper\"\n", paper_text());
        let m = *Scenario::parse(&text, path).unwrap().mission();
        assert_eq!((m.bound_input, m.bound_margin), (BoundInput::Paper, 1.0));
        let text = format!("{}\n[bound]\ninput = \"diagonal\"\n", paper_text());
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(e.contains("diagonal") && e.contains("b.toml"), "{e}");
        let text = format!("{}\n[bound]\nmargin = 0.0\n", paper_text());
        let e = Scenario::parse(&text, path).unwrap_err().to_string();
        assert!(e.contains("bound.margin"), "{e}");
    }
}
