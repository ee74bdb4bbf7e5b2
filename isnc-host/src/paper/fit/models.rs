//! The candidate motion models of the fit and their parameters (eq. StateEvolution; the IMM of
//! `isnc_core::tracking`).
//!
//! * `cv`: the constant-velocity model with Q_alpha = diag(q_pos I, q_vel I), the shape the
//!   presets shipped (2 parameters).
//! * `cv-axes`: the same with the horizontal and vertical axes apart, Q_alpha = diag(q_pos_h,
//!   q_pos_h, q_pos_z, q_vel_h, q_vel_h, q_vel_z) (4): the E-UAV flies level legs at z_min, so
//!   the two need not share a value. Nested: its fit starts at `cv`'s optimum.
//! * `imm`: the two-mode IMM ([`ImmConfig`]): a quiet constant-velocity mode with
//!   Q_0 = diag(q0_pos I, q0_vel I), a velocity-jump mode (jumps of variance jump_h per
//!   horizontal axis and jump_z vertically at a time uniform in the slot), P(quiet -> jump) =
//!   switch and P(jump -> jump) = stay (6).
//! * `gpb1`: the same two-mode model in one filter (`TrackerModel::Gpb1`: the modes share the
//!   prediction's mean, one update from the mode-weighted prior), the firmware's cheaper
//!   estimator of it (6). Its fit starts at `imm`'s optimum.
//!
//! Each parameter is fitted in a transformed coordinate, unbounded in spirit and boxed in
//! practice: ln v for a variance v in [[`VARIANCE_MIN`], [`VARIANCE_MAX`]], logit p for a
//! probability in [[`PROBABILITY_MIN`], 1 - [`PROBABILITY_MIN`]]. A fitted value at its box's
//! edge is reported as such.

use isnc_core::tracking::{ImmConfig, TrackerConfig, TrackerModel};
use nalgebra::{Vector3, Vector6};

/// Smallest variance fitted (m^2, (m/s)^2).
pub const VARIANCE_MIN: f64 = 1e-8;
/// Largest variance fitted.
pub const VARIANCE_MAX: f64 = 1e4;
/// Smallest probability fitted (and 1 minus the largest).
pub const PROBABILITY_MIN: f64 = 1e-4;

/// How a parameter is transformed for the minimisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A variance, fitted as its logarithm.
    Variance,
    /// A probability, fitted as its logit.
    Probability,
}

impl Kind {
    /// The fitted coordinate of `value`.
    pub fn to_coordinate(self, value: f64) -> f64 {
        match self {
            Kind::Variance => value.ln(),
            Kind::Probability => (value / (1.0 - value)).ln(),
        }
    }

    /// The value of coordinate `c`.
    pub fn to_value(self, c: f64) -> f64 {
        match self {
            Kind::Variance => c.exp(),
            Kind::Probability => 1.0 / (1.0 + (-c).exp()),
        }
    }

    /// The box of the coordinate.
    pub fn bounds(self) -> (f64, f64) {
        match self {
            Kind::Variance => (VARIANCE_MIN.ln(), VARIANCE_MAX.ln()),
            Kind::Probability => {
                let lo = self.to_coordinate(PROBABILITY_MIN);
                (lo, -lo)
            }
        }
    }
}

/// One parameter of a family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameter {
    /// Its name in the report.
    pub name: &'static str,
    /// Its transform.
    pub kind: Kind,
}

/// A candidate motion model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Constant velocity, Q_alpha = diag(q_pos I, q_vel I).
    Cv,
    /// Constant velocity, horizontal and vertical apart.
    CvAxes,
    /// The two-mode IMM.
    Imm,
    /// The two-mode model in one filter (GPB1).
    Gpb1,
}

const fn variance(name: &'static str) -> Parameter {
    Parameter {
        name,
        kind: Kind::Variance,
    }
}

const fn probability(name: &'static str) -> Parameter {
    Parameter {
        name,
        kind: Kind::Probability,
    }
}

impl Family {
    /// Every family, in the order they are fitted (a nested family after its parent).
    pub const ALL: [Family; 4] = [Family::Cv, Family::CvAxes, Family::Imm, Family::Gpb1];

    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Family::Cv => "cv",
            Family::CvAxes => "cv-axes",
            Family::Imm => "imm",
            Family::Gpb1 => "gpb1",
        }
    }

    /// Its parameters.
    pub fn parameters(self) -> &'static [Parameter] {
        const CV: [Parameter; 2] = [variance("q_pos"), variance("q_vel")];
        const CV_AXES: [Parameter; 4] = [
            variance("q_pos_h"),
            variance("q_pos_z"),
            variance("q_vel_h"),
            variance("q_vel_z"),
        ];
        const IMM: [Parameter; 6] = [
            variance("q0_pos"),
            variance("q0_vel"),
            variance("jump_h"),
            variance("jump_z"),
            probability("switch"),
            probability("stay"),
        ];
        match self {
            Family::Cv => &CV,
            Family::CvAxes => &CV_AXES,
            Family::Imm | Family::Gpb1 => &IMM,
        }
    }

    /// The family whose fitted values this one starts from.
    pub fn parent(self) -> Option<Family> {
        match self {
            Family::CvAxes => Some(Family::Cv),
            Family::Gpb1 => Some(Family::Imm),
            Family::Cv | Family::Imm => None,
        }
    }

    /// The values the fit starts from: the shipped ones (`cv`: Q_alpha = diag(0.1 I, I);
    /// `imm`: [`ImmConfig::matched`]), or the [`Family::parent`]'s fitted values `parent`.
    pub fn start(self, parent: Option<&[f64]>) -> Vec<f64> {
        match (self, parent) {
            (Family::CvAxes, Some(p)) if p.len() == 2 => vec![p[0], p[0], p[1], p[1]],
            (Family::Gpb1, Some(p)) if p.len() == 6 => p.to_vec(),
            (Family::Cv | Family::CvAxes, _) => {
                let c = TrackerConfig::<f64>::paper().process_noise;
                let (p, v) = (c[0], c[3]);
                if self == Family::Cv {
                    vec![p, v]
                } else {
                    vec![p, p, v, v]
                }
            }
            (Family::Imm | Family::Gpb1, _) => {
                let m = ImmConfig::<f64>::matched();
                vec![
                    m.quiet_noise[0],
                    m.quiet_noise[3],
                    m.jump_variance[0],
                    m.jump_variance[2],
                    m.switch_prob,
                    m.stay_prob,
                ]
            }
        }
    }

    /// `base` with this family's motion model of parameter values `v` (the rest of the
    /// configuration, gate and update, kept).
    pub fn config(self, base: &TrackerConfig<f64>, v: &[f64]) -> TrackerConfig<f64> {
        let mut c = *base;
        match self {
            Family::Cv => {
                c.model = TrackerModel::ConstantVelocity;
                c.process_noise = Vector6::new(v[0], v[0], v[0], v[1], v[1], v[1]);
            }
            Family::CvAxes => {
                c.model = TrackerModel::ConstantVelocity;
                c.process_noise = Vector6::new(v[0], v[0], v[1], v[2], v[2], v[3]);
            }
            Family::Imm | Family::Gpb1 => {
                let m = ImmConfig {
                    quiet_noise: Vector6::new(v[0], v[0], v[0], v[1], v[1], v[1]),
                    jump_variance: Vector3::new(v[2], v[2], v[3]),
                    switch_prob: v[4],
                    stay_prob: v[5],
                };
                c.model = if self == Family::Imm {
                    TrackerModel::Imm(m)
                } else {
                    TrackerModel::Gpb1(m)
                };
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_invert_and_configs_carry_the_values() {
        for (k, v) in [(Kind::Variance, 0.37), (Kind::Probability, 0.07)] {
            assert!((k.to_value(k.to_coordinate(v)) - v).abs() < 1e-12);
            let (lo, hi) = k.bounds();
            assert!(lo < k.to_coordinate(v) && k.to_coordinate(v) < hi);
        }
        let base = TrackerConfig::<f64>::paper();
        for f in Family::ALL {
            let start = f.start(None);
            assert_eq!(start.len(), f.parameters().len());
            let c = f.config(&base, &start);
            // The starts are the shipped models.
            match f {
                Family::Imm => assert_eq!(c, TrackerConfig::paper_imm()),
                Family::Gpb1 => {
                    assert_eq!(c.model.modes(), TrackerConfig::paper_imm().model.modes())
                }
                _ => assert_eq!(c, base),
            }
        }
        assert_eq!(
            Family::CvAxes.start(Some(&[0.2, 3.0])),
            vec![0.2, 0.2, 3.0, 3.0]
        );
    }
}
