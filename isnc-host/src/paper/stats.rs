//! Confidence intervals and verdicts over Monte Carlo seeds.
//!
//! * A mean over seeds: the **Student-t** interval on the per-seed values,
//!   mean +/- t(0.975, n - 1) s / sqrt(n) (two-sided 95 %); for a comparison of runs the values
//!   are the per-seed *paired differences* (the same world-noise seed for every scheme).
//! * A rate of events among trials (leakage violations per scheduled user-slot): the **Wilson**
//!   score interval (95 %), which stays inside [0, 1] and is informative at 0 events.
//! * A verdict on an inequality: "holds" when the whole 95 % interval lies on the claim's side,
//!   "not significant" when only the mean does, "does not hold" otherwise. A claim made of
//!   several inequalities (all must hold) takes the worst verdict of its parts (an
//!   intersection-union test: every part at level 5 % gives the whole level 5 %).

use serde::Serialize;

/// z of the two-sided 95 % normal interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// P(|T| < t) for Student's t with `df` (>= 1, integer) degrees of freedom, in closed form
/// (the finite series in theta = atan(t / sqrt(df)) of Abramowitz & Stegun 26.7.3-4).
pub fn t_two_sided_prob(t: f64, df: usize) -> f64 {
    if df == 0 || t.is_nan() {
        return f64::NAN;
    }
    let t = t.abs();
    if t.is_infinite() {
        return 1.0;
    }
    let theta = (t / (df as f64).sqrt()).atan();
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if df % 2 == 1 {
        // 2/pi [theta + sin(theta) (cos + 2/3 cos^3 + 2*4/(3*5) cos^5 + ...)], df - 2 the last power.
        let mut sum = 0.0;
        if df > 1 {
            let mut term = c;
            sum = term;
            let mut k = 1;
            while k + 2 < df {
                term *= c2 * (k as f64 + 1.0) / (k as f64 + 2.0);
                sum += term;
                k += 2;
            }
        }
        (2.0 / std::f64::consts::PI) * (theta + s * sum)
    } else {
        // sin(theta) [1 + 1/2 cos^2 + 1*3/(2*4) cos^4 + ...], df - 2 the last power.
        let mut term = 1.0;
        let mut sum = 1.0;
        let mut k = 0;
        while k + 2 < df {
            term *= c2 * (k as f64 + 1.0) / (k as f64 + 2.0);
            sum += term;
            k += 2;
        }
        s * sum
    }
}

/// The two-sided quantile t with P(|T| < t) = `level` for `df` degrees of freedom (bisection on
/// [`t_two_sided_prob`]); infinite for `df` = 0.
pub fn t_quantile(level: f64, df: usize) -> f64 {
    if df == 0 {
        return f64::INFINITY;
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while t_two_sided_prob(hi, df) < level {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_two_sided_prob(mid, df) < level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A mean over seeds with its two-sided 95 % Student-t interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// Sample mean.
    pub mean: f64,
    /// Lower end of the interval (-inf with one value).
    pub lo: f64,
    /// Upper end (+inf with one value).
    pub hi: f64,
    /// Number of values (seeds).
    pub n: usize,
}

impl Interval {
    /// The Student-t 95 % interval of the mean of `values` (NaN mean when empty; infinite ends
    /// with a single value, where the spread is unknown).
    pub fn of(values: &[f64]) -> Self {
        Self::at(values, 0.95)
    }

    /// The Student-t interval of the mean at confidence `level` (e.g. 0.95, or a
    /// Bonferroni-adjusted 1 - 0.05 / m).
    pub fn at(values: &[f64], level: f64) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                lo: f64::NAN,
                hi: f64::NAN,
                n,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Self {
                mean,
                lo: f64::NEG_INFINITY,
                hi: f64::INFINITY,
                n,
            };
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let half = t_quantile(level, n - 1) * (var / n as f64).sqrt();
        Self {
            mean,
            lo: mean - half,
            hi: mean + half,
            n,
        }
    }

    /// Half width of the interval.
    pub fn half(&self) -> f64 {
        0.5 * (self.hi - self.lo)
    }

    /// "mean +/- half" with `digits` decimals.
    pub fn show(&self, digits: usize) -> String {
        if self.n <= 1 {
            format!("{:.digits$}", self.mean)
        } else {
            format!("{:.digits$} ± {:.digits$}", self.mean, self.half())
        }
    }
}

/// A proportion of events among trials with its Wilson 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Proportion {
    /// Events.
    pub events: u64,
    /// Trials.
    pub trials: u64,
    /// events / trials (NaN without trials).
    pub rate: f64,
    /// Wilson lower end.
    pub lo: f64,
    /// Wilson upper end.
    pub hi: f64,
}

impl Proportion {
    /// The Wilson score interval (95 %) of `events` among `trials`.
    pub fn wilson(events: u64, trials: u64) -> Self {
        if trials == 0 {
            return Self {
                events,
                trials,
                rate: f64::NAN,
                lo: f64::NAN,
                hi: f64::NAN,
            };
        }
        let n = trials as f64;
        let p = events as f64 / n;
        let z2 = Z95 * Z95;
        let denom = 1.0 + z2 / n;
        let centre = (p + z2 / (2.0 * n)) / denom;
        let half = Z95 / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
        Self {
            events,
            trials,
            rate: p,
            // Exact ends at 0 and all events (the formula's rounding leaves ~1e-21).
            lo: if events == 0 {
                0.0
            } else {
                (centre - half).max(0.0)
            },
            hi: if events == trials {
                1.0
            } else {
                (centre + half).min(1.0)
            },
        }
    }

    /// "rate [lo, hi] (events / trials)".
    pub fn show(&self) -> String {
        format!(
            "{:.2e} [{:.2e}, {:.2e}] ({}/{})",
            self.rate, self.lo, self.hi, self.events, self.trials
        )
    }
}

/// The verdict on a claim or one of its inequalities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Verdict {
    /// The inequality holds with 95 % confidence.
    Holds,
    /// The mean agrees with the claim but the interval straddles its threshold.
    NotSignificant,
    /// The mean contradicts the claim.
    DoesNotHold,
    /// A run the test needs is missing.
    NotMeasured,
}

impl Verdict {
    /// As written in summary.md and map.csv.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::NotSignificant => "not significant",
            Verdict::DoesNotHold => "does not hold",
            Verdict::NotMeasured => "not measured",
        }
    }

    /// The verdict of a conjunction: the worst of its parts ("holds" for none).
    pub fn all(parts: impl IntoIterator<Item = Verdict>) -> Verdict {
        parts.into_iter().max().unwrap_or(Verdict::Holds)
    }
}

/// The relation a claim asserts about a mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Relation {
    /// mean > threshold.
    Above(f64),
    /// mean < threshold.
    Below(f64),
    /// lo < mean < hi (an equivalence: both ends of the interval inside).
    Within(f64, f64),
}

impl Relation {
    /// The verdict of this relation on `iv`.
    pub fn judge(self, iv: &Interval) -> Verdict {
        if iv.n == 0 || iv.mean.is_nan() {
            return Verdict::NotMeasured;
        }
        let (mean_ok, all_ok) = match self {
            Relation::Above(t) => (iv.mean > t, iv.lo > t),
            Relation::Below(t) => (iv.mean < t, iv.hi < t),
            Relation::Within(a, b) => (iv.mean > a && iv.mean < b, iv.lo > a && iv.hi < b),
        };
        if all_ok {
            Verdict::Holds
        } else if mean_ok {
            Verdict::NotSignificant
        } else {
            Verdict::DoesNotHold
        }
    }

    /// "> 0", "< 0.26", "in (-0.3, 0.3)".
    pub fn show(self) -> String {
        let f = |x: f64| {
            let s = format!("{x:.3}");
            let s = s.trim_end_matches('0').trim_end_matches('.');
            if s == "-0" {
                "0".to_string()
            } else {
                s.to_string()
            }
        };
        match self {
            Relation::Above(t) => format!("> {}", f(t)),
            Relation::Below(t) => format!("< {}", f(t)),
            Relation::Within(a, b) => format!("in ({}, {})", f(a), f(b)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % quantiles from any t table.
        for (df, t) in [
            (1, 12.7062),
            (2, 4.3027),
            (3, 3.1824),
            (4, 2.7764),
            (9, 2.2622),
            (19, 2.0930),
            (30, 2.0423),
        ] {
            let q = t_quantile(0.95, df);
            assert!((q - t).abs() < 1e-4, "df {df}: {q} vs {t}");
        }
        // df = 1 is the Cauchy distribution: P(|T| < 1) = 1/2; df = 2: t / sqrt(2 + t^2).
        assert!((t_two_sided_prob(1.0, 1) - 0.5).abs() < 1e-12);
        assert!((t_two_sided_prob(1.5, 2) - 1.5 / (2.0f64 + 2.25).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn interval_by_hand() {
        // 1..=5: mean 3, s^2 = 10/4 = 2.5, se = sqrt(2.5/5) = 0.70711, t(0.975, 4) = 2.77645:
        // half width 1.96324.
        let iv = Interval::of(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(iv.n, 5);
        assert!((iv.mean - 3.0).abs() < 1e-12);
        assert!((iv.half() - 1.963_24).abs() < 1e-4, "{iv:?}");
        assert!((iv.lo - 1.036_76).abs() < 1e-4);
        // Paired differences (4, 6) - (1, 2) = (3, 4): mean 3.5, s = 0.70711, se = 0.5,
        // t(0.975, 1) = 12.7062: 3.5 +/- 6.3531, so "> 0" is only "not significant".
        let d = Interval::of(&[3.0, 4.0]);
        assert!((d.half() - 6.3531).abs() < 1e-3);
        assert_eq!(Relation::Above(0.0).judge(&d), Verdict::NotSignificant);
        assert_eq!(Relation::Above(0.0).judge(&iv), Verdict::Holds);
        assert_eq!(Relation::Above(3.5).judge(&iv), Verdict::DoesNotHold);
        assert_eq!(Relation::Below(5.0).judge(&iv), Verdict::Holds);
        assert_eq!(
            Relation::Within(0.0, 4.0).judge(&iv),
            Verdict::NotSignificant
        );
        assert_eq!(Relation::Within(1.0, 5.0).judge(&iv), Verdict::Holds);
        // One value: no spread, never "holds".
        let one = Interval::of(&[2.0]);
        assert_eq!(Relation::Above(0.0).judge(&one), Verdict::NotSignificant);
        assert_eq!(
            Relation::Above(0.0).judge(&Interval::of(&[])),
            Verdict::NotMeasured
        );
        assert_eq!(
            Verdict::all([Verdict::Holds, Verdict::NotSignificant]),
            Verdict::NotSignificant
        );
        assert_eq!(
            Verdict::all([Verdict::NotSignificant, Verdict::DoesNotHold]),
            Verdict::DoesNotHold
        );
    }

    #[test]
    fn wilson_by_hand() {
        // 0 of 1000: centre = (z^2/2n)/(1 + z^2/n), upper = z^2/(n + z^2) = 3.8415/1003.8415.
        let p = Proportion::wilson(0, 1000);
        assert_eq!(p.rate, 0.0);
        assert!(p.lo.abs() < 1e-15);
        assert!((p.hi - 3.841_459 / 1_003.841_459).abs() < 1e-9, "{p:?}");
        // 5 of 100: p = 0.05, the Wilson interval is [0.02154, 0.11175].
        let p = Proportion::wilson(5, 100);
        assert!(
            (p.lo - 0.021_54).abs() < 1e-4 && (p.hi - 0.111_75).abs() < 1e-4,
            "{p:?}"
        );
        assert!(Proportion::wilson(0, 0).rate.is_nan());
        assert_eq!(Proportion::wilson(0, 65_360).lo, 0.0);
        assert_eq!(Proportion::wilson(7, 7).hi, 1.0);
    }
}
