//! The paper's nine claims of Section IV, each judged on the paper's own sentence (quoted with
//! its test) over the Monte Carlo seeds of a scenario.
//!
//! Every claim is a conjunction of inequalities ("parts") on per-seed values; a comparison of runs
//! uses the per-seed *paired* difference (the same world-noise seed for every run). Each part
//! gets the Student-t 95 % interval and a verdict ([`crate::paper::stats`]): "holds" when the interval
//! lies on the claim's side, "not significant" when only the mean does, "does not hold"
//! otherwise; the claim takes its worst part's verdict. A claim that does not hold is reported
//! as measured, never tuned.
//!
//! Where the paper's words need a number, the number and its reason are stated next to the test
//! ([`FOLLOWS_M`], [`SIMILAR_FACTOR`], [`SMALL_GAP`], [`CLAIM9_RATE_RATIO`], [`CLAIM9_NMSE`]).

use crate::paper::runs::{RunSet, Setting};
use crate::paper::stats::{Interval, Relation, Verdict};
use crate::sim::metrics::RunSummary;
use crate::sim::schemes::{GS, ISNC, SCSS, WNS};

mod why;

/// Position error below which "the estimated trajectory aligns perfectly" (m): the trajectory
/// figures span 500 m, where 1 m is below a line's width.
pub const FOLLOWS_M: f64 = 1.0;
/// "Similar" sensing (and its opposite, "much worse"): within (beyond) a factor 2 of the NMSE,
/// 0.3 on the log10 NMSE axis of the figures, which span ~3 decades across the lambdas.
pub const SIMILAR_FACTOR: f64 = 2.0;
/// "A small gap" to GS (claim 6): at most 10 % of GS's rate. The paper's one quantified instance
/// of this gap is 1 % (4.95 vs 5, Section IV-D), and the same sentence calls SCSS, which gives
/// away 30 % of its rate by its time split (delta_Com = 0.7), "outperformed": a small gap is
/// well below that 30 %; 10 % is a third of it and ten times the paper's instance.
pub const SMALL_GAP: f64 = 0.10;
/// Claim 9's rate: ISNC at least 95 % of GS (the paper's 4.95 / 5 = 99 %, its 1 % gap allowed
/// to grow five-fold: our world, layout and bound are not the paper's).
pub const CLAIM9_RATE_RATIO: f64 = 0.95;
/// Claim 9's NMSE: at most 0.26, twice the paper's 0.13 (the same factor as "similar").
pub const CLAIM9_NMSE: f64 = 0.26;

/// One inequality of a claim, judged.
#[derive(Debug, Clone)]
pub struct Part {
    /// What is compared, e.g. "NMSE(lambda 0.5) - NMSE(lambda 0.95), L = 5".
    pub label: String,
    /// Its mean and 95 % interval over the seeds (None for an exact, per-seed test).
    pub interval: Option<Interval>,
    /// The relation the claim asserts, as text ("> 0").
    pub relation: String,
    /// Mean +/- half width (or the exact count), as shown.
    pub shown: String,
    /// Its verdict.
    pub verdict: Verdict,
}

/// One claim, judged.
#[derive(Debug, Clone)]
pub struct Claim {
    /// 1..=9.
    pub id: usize,
    /// Short name.
    pub claim: &'static str,
    /// The section of the paper.
    pub section: &'static str,
    /// The paper's sentence(s), quoted.
    pub quote: &'static str,
    /// How the sentence is tested (and why, where a word needed a number).
    pub test: &'static str,
    /// The inequalities.
    pub parts: Vec<Part>,
    /// The key numbers, in a line.
    pub measured: String,
    /// The worst part's verdict.
    pub verdict: Verdict,
    /// When it does not hold with confidence: the measured mechanism that breaks it, in a line
    /// with its numbers (the mechanism function of its [`ClaimSpec`]).
    pub why: Option<String>,
}

impl Claim {
    /// Whether it holds with 95 % confidence.
    pub fn holds(&self) -> bool {
        self.verdict == Verdict::Holds
    }

    /// The part that decides the verdict: the first with the claim's verdict.
    pub fn deciding(&self) -> Option<&Part> {
        self.parts.iter().find(|p| p.verdict == self.verdict)
    }
}

struct Builder<'s, 'a> {
    set: &'s RunSet<'a>,
    parts: Vec<Part>,
}

impl<'s, 'a> Builder<'s, 'a> {
    fn new(set: &'s RunSet<'a>) -> Self {
        Self {
            set,
            parts: Vec::new(),
        }
    }

    /// A part on per-seed values `f` of the paired runs `settings`, at confidence `level`.
    fn at(
        &mut self,
        label: impl Into<String>,
        settings: &[Setting],
        f: impl Fn(&[&RunSummary]) -> f64,
        rel: Relation,
        digits: usize,
        level: f64,
    ) -> Option<Interval> {
        let values = self.set.paired(settings, f);
        let (interval, verdict, shown) = match &values {
            Some(v) => {
                let iv = Interval::at(v, level);
                (Some(iv), rel.judge(&iv), iv.show(digits))
            }
            None => (None, Verdict::NotMeasured, "runs missing".into()),
        };
        self.parts.push(Part {
            label: label.into(),
            interval,
            relation: rel.show(),
            shown,
            verdict,
        });
        interval
    }

    fn test(
        &mut self,
        label: impl Into<String>,
        settings: &[Setting],
        f: impl Fn(&[&RunSummary]) -> f64,
        rel: Relation,
        digits: usize,
    ) -> Option<Interval> {
        self.at(label, settings, f, rel, digits, 0.95)
    }

    fn exact(&mut self, label: impl Into<String>, relation: &str, shown: String, verdict: Verdict) {
        self.parts.push(Part {
            label: label.into(),
            interval: None,
            relation: relation.into(),
            shown,
            verdict,
        });
    }
}

fn mean_of(set: &RunSet, s: Setting, f: impl Fn(&RunSummary) -> f64) -> f64 {
    let v: Vec<f64> = set.seeds(s).values().map(|r| f(&r.summary)).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn nmse(s: &RunSummary) -> f64 {
    s.mean_nmse_lin
}

fn rate(s: &RunSummary) -> f64 {
    s.avg_rate
}

/// The lambdas of the paper's sensing / service figures, in the order of "decreasing lambda".
const LAMBDAS: [f64; 4] = [0.95, 0.5, 0.1, -0.95];
/// The lambdas of the trade-off figure at omega = 1 for which "WNS performs worst" is claimed.
const LAMBDAS_LE_HALF: [f64; 4] = [-0.95, -0.5, 0.1, 0.5];
/// omega of the paper's trade-off sweep at lambda = 0.5.
const OMEGAS: [f64; 5] = [0.0, 0.5, 1.0, 2.0, 5.0];

/// One of the paper's claims as a specification: the paper's sentence, its section, how it is
/// tested (the thresholds with their reasons: the constants above) and the function that
/// states its inequalities on the runs. Every claim is judged by one function,
/// [`ClaimSpec::judge`].
pub struct ClaimSpec {
    /// 1..=9.
    pub id: usize,
    /// Short name.
    pub claim: &'static str,
    /// The section of the paper.
    pub section: &'static str,
    /// The paper's sentence(s), quoted.
    pub quote: &'static str,
    /// How the sentence is tested (and why, where a word needed a number).
    pub test: &'static str,
    /// The claim's inequalities on the runs (added to the builder); returns the line of key
    /// numbers.
    judge: fn(&mut Builder) -> String,
    /// The mechanism that breaks the claim, measured on the runs (None: the deciding
    /// inequality's own numbers say it).
    why: Option<fn(&RunSet) -> String>,
}

impl ClaimSpec {
    /// The claim judged on the runs of `set`: every inequality with its interval and verdict,
    /// the key numbers, and the worst part's verdict.
    pub fn judge(&self, set: &RunSet) -> Claim {
        let mut b = Builder::new(set);
        let measured = (self.judge)(&mut b);
        let verdict = Verdict::all(b.parts.iter().map(|p| p.verdict));
        let why = (verdict != Verdict::Holds).then(|| match self.why {
            Some(why) => why(set),
            None => b.parts.iter().find(|p| p.verdict == verdict).map_or_else(
                || "runs missing".to_string(),
                |p| {
                    format!(
                        "{}: {} where the claim needs {}",
                        p.label, p.shown, p.relation
                    )
                },
            ),
        });
        Claim {
            id: self.id,
            claim: self.claim,
            section: self.section,
            quote: self.quote,
            test: self.test,
            parts: b.parts,
            measured,
            verdict,
            why,
        }
    }
}

/// Judges the nine claims ([`CLAIMS`]) on the runs of one scenario.
pub fn evaluate(set: &RunSet) -> Vec<Claim> {
    CLAIMS.iter().map(|c| c.judge(set)).collect()
}

/// The nine claims of Section IV, in the paper's order.
pub const CLAIMS: [ClaimSpec; 9] = [
    ClaimSpec {
        id: 1,
        claim: "lambda = 0.95: the estimate follows the truth (L = 1, 5)",
        section: "IV-A",
        quote: "\"As can be observed, the estimated trajectory aligns perfectly with the unknown trajectory of the E-UAV for both L=1 and L=5.\" (lambda = 0.95)",
        test: "mean position error over slots 20..N below 1 m (FOLLOWS_M: invisible at the figures' 500 m scale), for L = 1 and L = 5",
        judge: judge_1,
        why: None,
    },
    ClaimSpec {
        id: 2,
        claim: "L = 1 has infeasible navigation slots, L = 5 none",
        section: "IV-A",
        quote: "\"when L=1, the navigation design problem in (NavProblemFormulationII) is infeasible for n = [99, 169, 170] [...] In contrast, the proposed multi-step navigation design [...] is always valid\" (lambda = 0.95)",
        test: "L = 1: the mean count of infeasible slots is above 0; L = 5: none in any seed (\"always\" is universal: one infeasible slot contradicts it)",
        judge: judge_2,
        why: Some(why::claim_2),
    },
    ClaimSpec {
        id: 3,
        claim: "sensing degrades as lambda goes 0.95 -> 0.5 -> 0.1 -> -0.95",
        section: "IV-A",
        quote: "\"Yet, decreasing lambda degrades the sensing performance, as evident from Figs. (estimate, NMSE and error for different L and lambda)\"",
        test: "mean linear tracking NMSE rises at every step of the lambda sweep, paired per seed, for L = 1 and L = 5 (the cited NMSE figure shows both)",
        judge: judge_3,
        why: None,
    },
    ClaimSpec {
        id: 4,
        claim: "lambda = 0.5 serves best; lambda = +-0.95 worse than lambda in {0.5, 0.1}",
        section: "IV-B",
        quote: "\"it can be seen that the secure communication performances for both lambda = 0.95 and lambda = -0.95 are worse than that for lambda = {0.5, 0.1}. [...] Moreover, it can be seen that the secure communication performance of the proposed ISNC scheme is higher for lambda = 0.5 than for lambda = 0.1.\"",
        test: "average rate per user (the rate figure), paired per seed: 0.5 > 0.1 > {0.95, -0.95} and 0.5 > {0.95, -0.95}, for L = 1 and L = 5 (the figure shows both)",
        judge: judge_4,
        why: None,
    },
    ClaimSpec {
        id: 5,
        claim: "WNS is worst in sensing and service",
        section: "IV-C, IV-D",
        quote: "IV-C: \"the sensing performance of WNS is much worse than that of ISNC and SCSS [...] WNS performs worst in terms of secure communication\"; IV-D: \"for lambda <= 0.5, it can be seen that WNS performs worst which indicates that integrating navigation into the considered system is crucial and yields a significant gain in terms of both sensing and communication.\"",
        test: "IV-C (lambda = 0.5, omega = 0): WNS's NMSE more than a factor 2 (SIMILAR_FACTOR: \"much\") above ISNC's and SCSS's, its rate below ISNC's, SCSS's and GS's; IV-D (the trade-off figure, omega = 1): for every lambda <= 0.5 of the sweep (-0.95, -0.5, 0.1, 0.5) ISNC has a lower NMSE and a higher rate than WNS, and WNS is below SCSS and GS; all paired per seed",
        judge: judge_5,
        why: Some(why::claim_5),
    },
    ClaimSpec {
        id: 6,
        claim: "ISNC ~ SCSS in sensing, ISNC > SCSS in service, close to GS",
        section: "IV-C",
        quote: "\"the proposed ISNC scheme can achieve similar sensing performance as SCSS. In contrast, [...] the proposed ISNC scheme outperforms SCSS in terms of secure communication performance and approaches that of GS with a small gap.\" (L = 5, lambda = 0.5)",
        test: "NMSE within a factor 2 of SCSS's (SIMILAR_FACTOR; both ends of the interval of the per-seed log ratio inside +-0.301); rate above SCSS's; rate at least 90 % of GS's (SMALL_GAP = 10 %: a third of the 30 % SCSS gives away by its time split, which the same sentence calls outperformed, and ten times the paper's own 1 % instance); paired per seed",
        judge: judge_6,
        why: Some(why::served),
    },
    ClaimSpec {
        id: 7,
        claim: "raising omega lowers the NMSE slightly and the rate markedly",
        section: "IV-D",
        quote: "\"for lambda = 0.5, increasing the resource allocation parameter omega reduces the average tracking NMSE slightly but degrades the average data rate significantly\"",
        test: "from omega = 0 to 5 (the sweep's ends, lambda = 0.5, L = 5), paired per seed: the NMSE falls, the rate falls, and the rate's relative loss exceeds the NMSE's relative reduction (\"slightly\" vs \"significantly\")",
        judge: judge_7,
        why: None,
    },
    ClaimSpec {
        id: 8,
        claim: "SCSS inside ISNC's trade-off region",
        section: "IV-D",
        quote: "\"Also, the performance of SCSS is strictly within the sensing and communication trade-off region achieved by the proposed ISNC scheme owing to the dual use of AN.\"",
        test: "some ISNC run of the trade-off figure (L = 5: the lambda sweeps at omega = 0 and 1, the omega sweep) has both a lower NMSE and a higher rate than SCSS (lambda = 0.5, omega = 0), paired per seed; a union over the candidate runs, so each candidate's intervals are Bonferroni-adjusted (level 1 - 0.05 / candidates); the best candidate is shown",
        judge: judge_8,
        why: None,
    },
    ClaimSpec {
        id: 9,
        claim: "lambda = 0.5, omega = 0: ISNC 4.95 vs GS 5 bit/s/Hz, NMSE 0.13 vs 0",
        section: "IV-D",
        quote: "\"For instance, for lambda = 0.5 and omega = 0, the proposed ISNC scheme can achieve an average data rate of 4.95 bit/s/Hz and an average tracking NMSE of 0.13 (not in dB), which is close to the optimal performance of GS with an average data rate of 5 bit/s/Hz and an average tracking NMSE of 0 (not in dB).\"",
        test: "judged on reading (a), the per-user average over K (the quantity of the trade-off figure the sentence reads from): ISNC's rate at least 95 % of GS's (CLAIM9_RATE_RATIO: the paper's 99 % with its 1 % gap allowed to grow five-fold) and ISNC's NMSE below 0.26 (twice 0.13), paired per seed. The absolute 4.95 is unreachable in either reading: (a) with F(9) = 0 at most 9 of 10 users are served, 4.5 bit/s/Hz at R_min; (b) the rate per served user is at least R_min = 5 by the definition of securely served",
        judge: judge_9,
        why: Some(why::claim_9),
    },
];

/// ISNC at (lambda, L, omega).
fn isnc(chase: f64, look_ahead: usize, omega: f64) -> Setting {
    Setting::isnc(chase, look_ahead, omega)
}

/// A baseline at lambda = 0.5, L = 5 and `omega`.
fn base(scheme: &'static crate::sim::schemes::Scheme, omega: f64) -> Setting {
    Setting::baseline(scheme, omega)
}

/// log10(a / b).
fn log_ratio(a: f64, b: f64) -> f64 {
    (a / b).log10()
}

/// The comparisons of Section IV-C: ISNC, GS, WNS and SCSS at lambda = 0.5, L = 5, omega = 0.
fn baselines() -> (Setting, Setting, Setting, Setting) {
    (
        base(&ISNC, 0.0),
        base(&GS, 0.0),
        base(&WNS, 0.0),
        base(&SCSS, 0.0),
    )
}

/// ISNC's rate over GS's, per seed (claims 6 and 9).
fn rate_ratio(set: &RunSet) -> Option<Interval> {
    let (i0, g0, _, _) = baselines();
    set.paired(&[i0, g0], |s| rate(s[0]) / rate(s[1]))
        .map(|v| Interval::of(&v))
}

/// Claim 1's inequalities; returns its key numbers.
fn judge_1(b: &mut Builder) -> String {
    for l in [1, 5] {
        b.test(
            format!("mean position error (m), lambda = 0.95, L = {l}"),
            &[isnc(0.95, l, 0.0)],
            |s| s[0].mean_pos_err_m,
            Relation::Below(FOLLOWS_M),
            3,
        );
    }
    let m = format!(
        "{} m (L = 1), {} m (L = 5)",
        b.parts[0].shown, b.parts[1].shown
    );
    m
}

/// Claim 2's inequalities; returns its key numbers.
fn judge_2(b: &mut Builder) -> String {
    let set = b.set;
    let l1 = b.test(
        "infeasible strict navigation slots, L = 1",
        &[isnc(0.95, 1, 0.0)],
        |s| s[0].invalid_nav_slots.len() as f64,
        Relation::Above(0.0),
        2,
    );
    let l5: Vec<usize> = set
        .seeds(isnc(0.95, 5, 0.0))
        .values()
        .map(|r| r.summary.invalid_nav_slots.len())
        .collect();
    let (shown, verdict) = if l5.is_empty() {
        ("runs missing".to_string(), Verdict::NotMeasured)
    } else {
        let bad = l5.iter().filter(|c| **c > 0).count();
        (
            format!(
                "{} slots in {bad} of {} seeds",
                l5.iter().sum::<usize>(),
                l5.len()
            ),
            if bad == 0 {
                Verdict::Holds
            } else {
                Verdict::DoesNotHold
            },
        )
    };
    b.exact(
        "infeasible strict navigation slots, L = 5",
        "= 0 in every seed",
        shown.clone(),
        verdict,
    );
    let m = format!(
        "L = 1: {} slots per run (paper: 3); L = 5: {shown}",
        l1.map_or("-".into(), |iv| iv.show(2))
    );
    m
}

/// "L = l: a / b / c / d": the means of `f` over the lambda sweep [`LAMBDAS`] at L = `l`.
fn sweep(set: &RunSet, l: usize, f: fn(&RunSummary) -> f64) -> String {
    let means: Vec<String> = LAMBDAS
        .iter()
        .map(|&x| format!("{:.3}", mean_of(set, isnc(x, l, 0.0), f)))
        .collect();
    format!("L = {l}: {}", means.join(" / "))
}

/// The test "`name`(lambda `hi`) - `name`(lambda `lo`) > 0" of ISNC at look-ahead `l` (claims 3
/// and 4).
fn above(
    b: &mut Builder,
    (name, f): (&str, fn(&RunSummary) -> f64),
    l: usize,
    (hi, lo): (f64, f64),
) {
    b.test(
        format!("{name}(lambda {hi}) - {name}(lambda {lo}), L = {l}"),
        &[isnc(hi, l, 0.0), isnc(lo, l, 0.0)],
        |s| f(s[0]) - f(s[1]),
        Relation::Above(0.0),
        3,
    );
}

/// Claim 3's inequalities; returns its key numbers.
fn judge_3(b: &mut Builder) -> String {
    let set = b.set;
    let mut shown = Vec::new();
    for l in [1, 5] {
        for w in LAMBDAS.windows(2) {
            above(b, ("NMSE", nmse), l, (w[1], w[0]));
        }
        shown.push(sweep(set, l, nmse));
    }
    format!(
        "NMSE (lambda 0.95 / 0.5 / 0.1 / -0.95) {}",
        shown.join("; ")
    )
}

/// Claim 4's inequalities; returns its key numbers.
fn judge_4(b: &mut Builder) -> String {
    let set = b.set;
    let mut shown = Vec::new();
    for l in [1, 5] {
        for (hi, lo) in [
            (0.5, 0.1),
            (0.5, 0.95),
            (0.5, -0.95),
            (0.1, 0.95),
            (0.1, -0.95),
        ] {
            above(b, ("rate", rate), l, (hi, lo));
        }
        shown.push(sweep(set, l, rate));
    }
    format!(
        "rate (lambda 0.95 / 0.5 / 0.1 / -0.95) {} bit/s/Hz",
        shown.join("; ")
    )
}

/// Claim 5's inequalities; returns its key numbers.
fn judge_5(b: &mut Builder) -> String {
    let set = b.set;
    let (i0, g0, w0, s0) = baselines();
    for (name, other) in [("ISNC", i0), ("SCSS", s0)] {
        b.test(
            format!("log10(NMSE WNS / NMSE {name}), lambda = 0.5, omega = 0"),
            &[w0, other],
            |s| log_ratio(nmse(s[0]), nmse(s[1])),
            Relation::Above(SIMILAR_FACTOR.log10()),
            3,
        );
    }
    for (name, other) in [("ISNC", i0), ("SCSS", s0), ("GS", g0)] {
        b.test(
            format!("rate {name} - rate WNS, lambda = 0.5, omega = 0"),
            &[other, w0],
            |s| rate(s[0]) - rate(s[1]),
            Relation::Above(0.0),
            3,
        );
    }
    let w1 = base(&WNS, 1.0);
    for lam in LAMBDAS_LE_HALF {
        b.test(
            format!("NMSE WNS - NMSE ISNC(lambda {lam}), omega = 1"),
            &[w1, isnc(lam, 5, 1.0)],
            |s| nmse(s[0]) - nmse(s[1]),
            Relation::Above(0.0),
            3,
        );
        b.test(
            format!("rate ISNC(lambda {lam}) - rate WNS, omega = 1"),
            &[isnc(lam, 5, 1.0), w1],
            |s| rate(s[0]) - rate(s[1]),
            Relation::Above(0.0),
            3,
        );
    }
    let s1 = base(&SCSS, 1.0);
    b.test(
        "NMSE WNS - NMSE SCSS, omega = 1",
        &[w1, s1],
        |s| nmse(s[0]) - nmse(s[1]),
        Relation::Above(0.0),
        3,
    );
    for (name, other) in [("SCSS", s1), ("GS", base(&GS, 1.0))] {
        b.test(
            format!("rate {name} - rate WNS, omega = 1"),
            &[other, w1],
            |s| rate(s[0]) - rate(s[1]),
            Relation::Above(0.0),
            3,
        );
    }
    let m = format!(
        "omega = 0: NMSE ISNC {:.3}, SCSS {:.3}, WNS {:.3}; rate ISNC {:.3}, GS {:.3}, SCSS {:.3}, WNS {:.3}; omega = 1: WNS NMSE {:.3}, rate {:.3}",
        mean_of(set, i0, nmse),
        mean_of(set, s0, nmse),
        mean_of(set, w0, nmse),
        mean_of(set, i0, rate),
        mean_of(set, g0, rate),
        mean_of(set, s0, rate),
        mean_of(set, w0, rate),
        mean_of(set, w1, nmse),
        mean_of(set, w1, rate),
    );
    m
}

/// Claim 6's inequalities; returns its key numbers.
fn judge_6(b: &mut Builder) -> String {
    let set = b.set;
    let (i0, g0, _, s0) = baselines();
    b.test(
        "log10(NMSE ISNC / NMSE SCSS)",
        &[i0, s0],
        |s| log_ratio(nmse(s[0]), nmse(s[1])),
        Relation::Within(-SIMILAR_FACTOR.log10(), SIMILAR_FACTOR.log10()),
        3,
    );
    b.test(
        "rate ISNC - rate SCSS",
        &[i0, s0],
        |s| rate(s[0]) - rate(s[1]),
        Relation::Above(0.0),
        3,
    );
    let gap = b.test(
        "rate ISNC - 0.9 rate GS",
        &[i0, g0],
        |s| rate(s[0]) - (1.0 - SMALL_GAP) * rate(s[1]),
        Relation::Above(0.0),
        3,
    );
    let _ = gap;
    let ratio = rate_ratio(set);
    let m = format!(
        "NMSE ISNC {:.3} vs SCSS {:.3}; rate ISNC {:.3} vs SCSS {:.3} vs GS {:.3} (ISNC/GS {})",
        mean_of(set, i0, nmse),
        mean_of(set, s0, nmse),
        mean_of(set, i0, rate),
        mean_of(set, s0, rate),
        mean_of(set, g0, rate),
        ratio.map_or("-".into(), |r| r.show(3))
    );
    m
}

/// Claim 7's inequalities; returns its key numbers.
fn judge_7(b: &mut Builder) -> String {
    let set = b.set;
    let (o0, o5) = (
        isnc(0.5, 5, OMEGAS[0]),
        isnc(0.5, 5, OMEGAS[OMEGAS.len() - 1]),
    );
    let dn = b.test(
        "relative NMSE reduction 1 - NMSE(omega 5) / NMSE(omega 0)",
        &[o0, o5],
        |s| 1.0 - nmse(s[1]) / nmse(s[0]),
        Relation::Above(0.0),
        4,
    );
    let dr = b.test(
        "relative rate loss 1 - rate(omega 5) / rate(omega 0)",
        &[o0, o5],
        |s| 1.0 - rate(s[1]) / rate(s[0]).max(1e-12),
        Relation::Above(0.0),
        4,
    );
    b.test(
        "rate loss - NMSE reduction (relative)",
        &[o0, o5],
        |s| (1.0 - rate(s[1]) / rate(s[0]).max(1e-12)) - (1.0 - nmse(s[1]) / nmse(s[0])),
        Relation::Above(0.0),
        4,
    );
    let m = format!(
        "omega 0 -> 5: NMSE {:.3} -> {:.3} (reduction {}), rate {:.3} -> {:.3} (loss {})",
        mean_of(set, o0, nmse),
        mean_of(set, o5, nmse),
        dn.map_or("-".into(), |i| format!(
            "{:.1} ± {:.1} %",
            100.0 * i.mean,
            100.0 * i.half()
        )),
        mean_of(set, o0, rate),
        mean_of(set, o5, rate),
        dr.map_or("-".into(), |i| format!(
            "{:.1} ± {:.1} %",
            100.0 * i.mean,
            100.0 * i.half()
        )),
    );
    m
}

/// Claim 8's inequalities; returns its key numbers.
fn judge_8(b: &mut Builder) -> String {
    let set = b.set;
    let (_, _, _, s0) = baselines();
    let mut cands: Vec<Setting> = Vec::new();
    for l in LAMBDAS {
        cands.push(isnc(l, 5, 0.0));
    }
    for o in OMEGAS {
        cands.push(isnc(0.5, 5, o));
    }
    for l in [-0.95, -0.5, 0.1, 0.5, 0.95] {
        cands.push(isnc(l, 5, 1.0));
    }
    cands.dedup_by(|a, b| a == b);
    let mut uniq: Vec<Setting> = Vec::new();
    for c in cands {
        if !uniq.contains(&c) && !set.seeds(c).is_empty() {
            uniq.push(c);
        }
    }
    let level = 1.0 - 0.05 / uniq.len().max(1) as f64;
    let mut best: Option<(f64, Setting, Interval, Interval, Verdict)> = None;
    for c in &uniq {
        let dn = set
            .paired(&[s0, *c], |s| nmse(s[0]) - nmse(s[1]))
            .map(|v| Interval::at(&v, level));
        let dr = set
            .paired(&[*c, s0], |s| rate(s[0]) - rate(s[1]))
            .map(|v| Interval::at(&v, level));
        if let (Some(dn), Some(dr)) = (dn, dr) {
            let v = Verdict::all([
                Relation::Above(0.0).judge(&dn),
                Relation::Above(0.0).judge(&dr),
            ]);
            // Rank by verdict, then by the weaker of the two standardised margins.
            let z = |i: &Interval| {
                if i.half() > 0.0 {
                    i.mean / i.half()
                } else {
                    i.mean.signum() * f64::INFINITY
                }
            };
            let score = z(&dn).min(z(&dr));
            let better = match &best {
                None => true,
                Some((bs, _, _, _, bv)) => v < *bv || (v == *bv && score > *bs),
            };
            if better {
                best = Some((score, *c, dn, dr, v));
            }
        }
    }
    let m = match &best {
        Some((_, c, dn, dr, _)) => {
            let who = format!("ISNC lambda = {}, omega = {}", c.chase, c.omega);
            b.parts.push(Part {
                label: format!(
                    "NMSE SCSS - NMSE {who} (Bonferroni over {} runs)",
                    uniq.len()
                ),
                interval: Some(*dn),
                relation: "> 0".into(),
                shown: dn.show(3),
                verdict: Relation::Above(0.0).judge(dn),
            });
            b.parts.push(Part {
                label: format!(
                    "rate {who} - rate SCSS (Bonferroni over {} runs)",
                    uniq.len()
                ),
                interval: Some(*dr),
                relation: "> 0".into(),
                shown: dr.show(3),
                verdict: Relation::Above(0.0).judge(dr),
            });
            format!(
                "SCSS ({:.3}, {:.3}) [NMSE, rate]; best candidate {who} ({:.3}, {:.3})",
                mean_of(set, s0, nmse),
                mean_of(set, s0, rate),
                mean_of(set, *c, nmse),
                mean_of(set, *c, rate)
            )
        }
        None => {
            b.exact(
                "SCSS vs the ISNC runs",
                "dominated",
                "runs missing".into(),
                Verdict::NotMeasured,
            );
            "runs missing".into()
        }
    };
    m
}

/// Claim 9's inequalities; returns its key numbers.
fn judge_9(b: &mut Builder) -> String {
    let set = b.set;
    let (i0, g0, _, _) = baselines();
    let ratio = rate_ratio(set);
    b.test(
        "rate ISNC - 0.95 rate GS (per-user average over K)",
        &[i0, g0],
        |s| rate(s[0]) - CLAIM9_RATE_RATIO * rate(s[1]),
        Relation::Above(0.0),
        3,
    );
    b.test(
        "NMSE ISNC (linear)",
        &[i0],
        |s| nmse(s[0]),
        Relation::Below(CLAIM9_NMSE),
        3,
    );
    let per_served = |s: Setting| {
        set.paired(&[s], |x| x[0].rate_per_served())
            .map(|v| Interval::of(&v).show(3))
            .unwrap_or_else(|| "-".into())
    };
    let m = format!(
        "(a) per-user average over K: ISNC {:.3} vs GS {:.3} bit/s/Hz (ratio {}); (b) per served user: ISNC {} vs GS {}; NMSE ISNC {:.3} vs GS {:.3}",
        mean_of(set, i0, rate),
        mean_of(set, g0, rate),
        ratio.map_or("-".into(), |r| r.show(3)),
        per_served(i0),
        per_served(g0),
        mean_of(set, i0, nmse),
        mean_of(set, g0, nmse),
    );
    m
}
