//! Scenario files: every Table I value, the GU layout, the E-UAV and tracker settings and the
//! seed, as TOML (`scenarios/paper.toml`, `scenarios/table-literal.toml`). Unknown keys and bad
//! values are errors naming the key and the file.
//!
//! Powers are given as in Table I (dB / dBm) and converted to SI on load: `beta0_sq_db` is the
//! channel power gain at 1 m, noise powers and `p_max` are in dBm.
//!
//! **Presets.** The shipped scenarios are embedded in the binary ([`PRESETS`]): a copied `isnc`
//! finds `paper` wherever it runs. Every command names its scenario through [`resolve`]: a path
//! to an existing file, else a preset name.
//!
//! **Bounds.** Sizes the simulation allocates or loops over have documented maxima, checked on
//! load with an error naming the key: [`MAX_SLOTS`] slots, [`MAX_ITERATIONS`] Gauss-Newton
//! iterations, [`MAX_REJECTIONS`] consecutive gate rejections. Every GU must lie inside the
//! flight area's horizontal extent `[q_min, q_max]` (the paper's GUs are on the ground below the
//! area the UAVs fly in), and the flight box must lie above the ground (`q_min.z > 0`, the GUs
//! being at z = 0).

use crate::error::{Error, Result};
use isnc_core::params::Params;
use isnc_core::sensing::AzimuthModel;
use isnc_core::tracking::{ImmConfig, NoiseGeometry, TrackerConfig, TrackerModel};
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

/// Largest `tracker.iterations` accepted (Gauss-Newton iterations of the update per slot; the
/// shipped scenarios use 3, and the on-board budget is measured at that).
pub const MAX_ITERATIONS: u32 = 20;

/// Largest `tracker.max_rejections` accepted (consecutive gate rejections before a measurement
/// is re-admitted): [`MAX_SLOTS`], beyond which the value cannot matter.
pub const MAX_REJECTIONS: u32 = MAX_SLOTS as u32;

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
    let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
    Err(Error::Scenario {
        file: path.to_path_buf(),
        message: format!(
            "no such file, and not a preset (the presets are {})",
            names.join(", ")
        ),
    })
}

/// The file as written: Table I in the paper's units.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    seed: u64,
    system: System,
    users: Users,
    eve: Eve,
    tracker: Tracker,
    #[serde(default)]
    bound: Bound,
}

/// The error bound's coverage setting (optional table).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Bound {
    /// Factor on the DNN's sigma_h^2 (1 = the network as trained).
    margin: f64,
}

impl Default for Bound {
    fn default() -> Self {
        Self { margin: 1.0 }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct System {
    users: usize,
    slot_s: f64,
    slots: usize,
    v_max: f64,
    a_max: [f64; 3],
    beta0_sq_db: f64,
    q_min: [f64; 3],
    q_max: [f64; 3],
    rcs: f64,
    r_min: f64,
    r_leak: f64,
    mse_max: f64,
    d_min: f64,
    noise_user_dbm: f64,
    noise_eve_dbm: f64,
    noise_echo_dbm: f64,
    carrier_hz: f64,
    light_speed: f64,
    p_max_dbm: f64,
    g_mf: f64,
    c_tau_us2: f64,
    c_nu_hz2: f64,
    c_theta: f64,
    c_phi: f64,
    chase: f64,
    omega: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Users {
    layout_seed: u64,
    positions: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Eve {
    initial_sd: [f64; 6],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Tracker {
    /// `"cv"` (default when absent), `"imm"` or `"gpb1"` (the IMM's model in one filter).
    #[serde(default)]
    model: Model,
    /// The IMM's quiet-mode process noise (default [`ImmConfig::matched`]).
    imm_quiet_noise: Option<[f64; 6]>,
    /// The IMM's per-axis velocity-jump variance (m^2/s^2).
    imm_jump_variance: Option<[f64; 3]>,
    /// The IMM's P(quiet -> jump) per slot.
    imm_switch: Option<f64>,
    /// The IMM's P(jump -> jump).
    imm_stay: Option<f64>,
    process_noise: [f64; 6],
    azimuth: Azimuth,
    noise_geometry: NoiseAt,
    gate_nis: Option<f64>,
    /// Threshold of the innovation test ratio that widens the prediction (absent: none).
    nis_widening: Option<f64>,
    inflation: f64,
    max_rejections: u32,
    iterations: u32,
    lost_position_trace: Option<f64>,
    reinit_snr: f64,
}

#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Model {
    #[default]
    Cv,
    Imm,
    Gpb1,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Azimuth {
    Full,
    PrintedSine,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum NoiseAt {
    Predicted,
    MeasuredClamped,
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
    /// Table I, validated.
    pub params: Params<f64>,
    /// GU positions (z = 0); entries past `params.users` are zero.
    pub users: [Vector3<f64>; K_MAX],
    /// Seed the GU layout was generated from ([`random_users`]), as recorded in the file.
    pub layout_seed: u64,
    /// Standard deviations of the initial E-UAV estimate error (also the initial covariance).
    pub initial_sd: Vector6<f64>,
    /// The EKF configuration.
    pub tracker: TrackerConfig<f64>,
    /// Factor on the DNN error bound sigma_h^2 (`[bound] margin`, default 1): a coverage
    /// setting, traded against securely served users.
    pub bound_margin: f64,
}

fn dbm_to_w(x: f64) -> f64 {
    10f64.powf((x - 30.0) / 10.0)
}

/// TOML key of a core parameter field (for error messages).
fn key_of(field: &str) -> String {
    let key = match field {
        "beta0" => "beta0_sq_db",
        "noise_user" => "noise_user_dbm",
        "noise_eve" => "noise_eve_dbm",
        "noise_echo" => "noise_echo_dbm",
        "p_max" => "p_max_dbm",
        f => f.split('.').next().unwrap_or(f),
    };
    format!("system.{key}")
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
            file: preset_origin(name),
            message: "no such preset".into(),
        })?;
        Self::parse(text, &preset_origin(name))
    }

    /// A scenario by spec: a file path or a preset name ([`resolve`]).
    pub fn resolve(spec: &str) -> Result<Self> {
        let (text, origin) = resolve(spec)?;
        Self::parse(&text, &origin)
    }

    /// Parses and validates scenario text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let err = |message: String| Error::Scenario {
            file: path.to_path_buf(),
            message,
        };
        let f: File =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let s = &f.system;
        let v3 = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
        let params = Params {
            users: s.users,
            slot_s: s.slot_s,
            slots: s.slots,
            v_max: s.v_max,
            a_max: v3(s.a_max),
            beta0: 10f64.powf(s.beta0_sq_db / 20.0),
            q_min: v3(s.q_min),
            q_max: v3(s.q_max),
            rcs: s.rcs,
            r_min: s.r_min,
            r_leak: s.r_leak,
            mse_max: s.mse_max,
            d_min: s.d_min,
            noise_user: dbm_to_w(s.noise_user_dbm),
            noise_eve: dbm_to_w(s.noise_eve_dbm),
            noise_echo: dbm_to_w(s.noise_echo_dbm),
            carrier_hz: s.carrier_hz,
            light_speed: s.light_speed,
            p_max: dbm_to_w(s.p_max_dbm),
            g_mf: s.g_mf,
            c_tau_us2: s.c_tau_us2,
            c_nu_hz2: s.c_nu_hz2,
            c_theta: s.c_theta,
            c_phi: s.c_phi,
            chase: s.chase,
            omega: s.omega,
        };
        params.validate().map_err(|e| match e {
            isnc_core::Error::InvalidParameter { field, reason } => {
                err(format!("{}: {reason}", key_of(field)))
            }
            other => err(other.to_string()),
        })?;
        if s.slots > MAX_SLOTS {
            return Err(err(format!(
                "system.slots: {} slots, the maximum is {MAX_SLOTS}",
                s.slots
            )));
        }
        if s.q_min[2] <= 0.0 {
            return Err(err(format!(
                "system.q_min: the flight box must lie above the GUs on the ground (z = 0), \
                 got a lowest altitude of {} m",
                s.q_min[2]
            )));
        }
        if f.users.positions.len() != s.users {
            return Err(err(format!(
                "users.positions: {} positions for system.users = {}",
                f.users.positions.len(),
                s.users
            )));
        }
        let mut users = [Vector3::zeros(); K_MAX];
        for (i, p) in f.users.positions.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(err(format!("users.positions[{i}]: must be finite")));
            }
            let inside = (0..2).all(|a| (s.q_min[a]..=s.q_max[a]).contains(&p[a]));
            if !inside {
                return Err(err(format!(
                    "users.positions[{i}]: ({}, {}) lies outside the area [{}, {}] x [{}, {}] \
                     (system.q_min / system.q_max)",
                    p[0], p[1], s.q_min[0], s.q_max[0], s.q_min[1], s.q_max[1]
                )));
            }
            users[i] = Vector3::new(p[0], p[1], 0.0);
        }
        if f.eve.initial_sd.iter().any(|x| !x.is_finite() || *x <= 0.0) {
            return Err(err("eve.initial_sd: must be positive and finite".into()));
        }
        let t = &f.tracker;
        if t.iterations > MAX_ITERATIONS {
            return Err(err(format!(
                "tracker.iterations: {}, the maximum is {MAX_ITERATIONS}",
                t.iterations
            )));
        }
        if t.max_rejections > MAX_REJECTIONS {
            return Err(err(format!(
                "tracker.max_rejections: {}, the maximum is {MAX_REJECTIONS}",
                t.max_rejections
            )));
        }
        let matched = ImmConfig::<f64>::matched();
        let imm = ImmConfig {
            quiet_noise: t
                .imm_quiet_noise
                .map_or(matched.quiet_noise, |q| Vector6::from_row_slice(&q)),
            jump_variance: t
                .imm_jump_variance
                .map_or(matched.jump_variance, |q| Vector3::from_row_slice(&q)),
            switch_prob: t.imm_switch.unwrap_or(matched.switch_prob),
            stay_prob: t.imm_stay.unwrap_or(matched.stay_prob),
        };
        let tracker = TrackerConfig {
            model: match t.model {
                Model::Cv => TrackerModel::ConstantVelocity,
                Model::Imm => TrackerModel::Imm(imm),
                Model::Gpb1 => TrackerModel::Gpb1(imm),
            },
            process_noise: Vector6::from_row_slice(&t.process_noise),
            azimuth: match t.azimuth {
                Azimuth::Full => AzimuthModel::Full,
                Azimuth::PrintedSine => AzimuthModel::PrintedSine,
            },
            noise_geometry: match t.noise_geometry {
                NoiseAt::Predicted => NoiseGeometry::Predicted,
                NoiseAt::MeasuredClamped => NoiseGeometry::MeasuredClamped,
            },
            gate: t.gate_nis,
            nis_widening: t.nis_widening,
            inflation: t.inflation,
            max_rejections: t.max_rejections,
            iterations: t.iterations,
            lost_position_trace: t.lost_position_trace,
            reinit_snr: t.reinit_snr,
        };
        // The tracker validates its config on construction; check it here to name the key.
        isnc_core::tracking::Tracker::new(
            tracker,
            s.slot_s,
            Vector6::zeros(),
            nalgebra::Matrix6::identity(),
        )
        .map_err(|e| match e {
            isnc_core::Error::InvalidParameter { field, reason } => {
                err(format!("tracker.{field}: {reason}"))
            }
            other => err(other.to_string()),
        })?;
        if !(f.bound.margin.is_finite() && f.bound.margin > 0.0) {
            return Err(err("bound.margin: must be positive and finite".into()));
        }
        Ok(Self {
            name: f.name,
            file: path.to_path_buf(),
            text: Arc::from(text),
            seed: f.seed,
            params,
            users,
            layout_seed: f.users.layout_seed,
            initial_sd: Vector6::from_row_slice(&f.eve.initial_sd),
            tracker,
            bound_margin: f.bound.margin,
        })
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
            let expect = random_users(s.layout_seed, s.params.users);
            for (a, b) in expect.iter().zip(f.users.positions.iter()) {
                assert!(
                    (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
                    "{name}: layout is stale"
                );
            }
        }
        let p = Scenario::preset("paper").unwrap().params;
        let t = Scenario::preset("table-literal").unwrap().params;
        let i = Scenario::preset("ideal-sic").unwrap().params;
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
            (s.params.slots, s.tracker.iterations),
            (MAX_SLOTS, MAX_ITERATIONS)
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
}
