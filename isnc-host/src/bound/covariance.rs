//! The position covariances the error-bound DNN is trained and checked on (eq. TrainingData with
//! correlated draws, docs/design.md §3 "The error-bound DNN"), and the factor that draws from
//! them.
//!
//! The paper draws the three variances independently and uniformly in \[0, var_max\]: a diagonal
//! covariance. The tracker's is not diagonal: measured on `paper` (ISNC, lambda = 0.5, L = 5, 4
//! seeds, 748 slots), its predicted position covariance is thin along the line of sight and wide
//! across it (smallest eigenvalue 0.10-0.6 m^2 with its eigenvector within 13 degrees of the line
//! of sight in 99 % of the slots, median 1.4 degrees; the two transverse eigenvalues 1.2-38 m^2
//! and nearly equal, ratio 0.64-1; the largest correlation coefficient 0.86 median, 0.98 at the
//! 99th percentile). The training covariances are a mix of four [`Kind`]s that cover the paper's
//! diagonal draw, diagonal covariances across decades, every orientation, and the tracker's
//! shape in particular ([`Kind::LineOfSight`]); every draw has its largest eigenvalue at most
//! var_max, so its variances lie in the paper's range.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Smallest eigenvalue (or variance) of the log-uniform draws, relative to var_max.
pub const LOG_VARIANCE_MIN: f64 = 1e-4;
/// Tilt of the radial eigenvector of [`Kind::LineOfSight`] off the line of sight: the direction
/// is n + `LOS_TILT` g normalized, g ~ N(0, I) (a mean tilt of 7 degrees, 99.8 % below 20;
/// the tracker's line of sight is that of the echo, from the I-UAV's previous position).
pub const LOS_TILT: f64 = 0.1;
/// Range of the ratio radial / largest transverse eigenvalue of [`Kind::LineOfSight`]
/// (log-uniform): thin along the line of sight (the tracker: 0.004-0.23) to elongated along it
/// (the range sphere's curvature, a prediction after a turn).
pub const LOS_RADIAL_RATIO: (f64, f64) = (1e-3, 10.0);
/// Range of the ratio of the two transverse eigenvalues of [`Kind::LineOfSight`] (log-uniform;
/// the tracker: 0.64-1).
pub const LOS_TRANSVERSE_RATIO: (f64, f64) = (0.1, 1.0);

/// A family of covariances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The paper's: diagonal, the variances independent and uniform in \[0, var_max\].
    Diagonal,
    /// Diagonal, the variances independent and log-uniform in \[[`LOG_VARIANCE_MIN`] var_max,
    /// var_max\] (small variances and unequal axes, which uniform draws rarely give).
    LogDiagonal,
    /// R diag(lambda) R^T with R a uniform random rotation and the eigenvalues independent and
    /// log-uniform as [`Kind::LogDiagonal`]'s variances: every orientation and conditioning.
    Rotated,
    /// The tracker's shape: one eigenvector near the line of sight q_e - q_b ([`LOS_TILT`]), the
    /// largest transverse eigenvalue log-uniform as [`Kind::LogDiagonal`]'s variances, the other
    /// transverse one and the radial one in ratios to it ([`LOS_TRANSVERSE_RATIO`],
    /// [`LOS_RADIAL_RATIO`]), the transverse pair at a uniform angle; scaled down if an
    /// eigenvalue exceeds var_max.
    LineOfSight,
}

/// The kinds, in the order of the training strata (`super::data::Sampling::Stratified`).
pub const KINDS: [Kind; 4] = [
    Kind::Diagonal,
    Kind::LogDiagonal,
    Kind::Rotated,
    Kind::LineOfSight,
];

fn log_uniform(r: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    r.gen_range(lo.ln()..hi.ln()).exp()
}

fn normal3(r: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::from_fn(|_, _| StandardNormal.sample(r))
}

/// A uniform random rotation (a normalized Gaussian quaternion is uniform on the sphere S^3).
pub fn rotation(r: &mut ChaCha8Rng) -> Matrix3<f64> {
    let v: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(r));
    let q = nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]);
    UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner()
}

impl Kind {
    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Diagonal => "diagonal",
            Kind::LogDiagonal => "log-diagonal",
            Kind::Rotated => "rotated",
            Kind::LineOfSight => "line-of-sight",
        }
    }

    /// A covariance of this kind with eigenvalues at most `var_max`, for the E-UAV at `q_e` seen
    /// from `q_b` (the line of sight of [`Kind::LineOfSight`]).
    pub fn draw(
        self,
        r: &mut ChaCha8Rng,
        var_max: f64,
        q_e: &Vector3<f64>,
        q_b: &Vector3<f64>,
    ) -> Matrix3<f64> {
        let lo = LOG_VARIANCE_MIN * var_max;
        match self {
            Kind::Diagonal => {
                Matrix3::from_diagonal(&Vector3::from_fn(|_, _| r.gen_range(0.0..var_max)))
            }
            Kind::LogDiagonal => {
                Matrix3::from_diagonal(&Vector3::from_fn(|_, _| log_uniform(r, lo, var_max)))
            }
            Kind::Rotated => {
                let rot = rotation(r);
                let l = Vector3::from_fn(|_, _| log_uniform(r, lo, var_max));
                rot * Matrix3::from_diagonal(&l) * rot.transpose()
            }
            Kind::LineOfSight => {
                let los = (q_e - q_b).try_normalize(1e-9).unwrap_or(Vector3::z());
                let n = (los + normal3(r) * LOS_TILT).normalize();
                // Any unit vector across n, then turned by a uniform angle about it.
                let a = if n.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let t0 = n.cross(&a).normalize();
                let phi = r.gen_range(0.0..std::f64::consts::TAU);
                let t1 = t0 * phi.cos() + n.cross(&t0) * phi.sin();
                let t2 = n.cross(&t1);
                let top = log_uniform(r, lo, var_max);
                let second = top * log_uniform(r, LOS_TRANSVERSE_RATIO.0, LOS_TRANSVERSE_RATIO.1);
                let radial = top * log_uniform(r, LOS_RADIAL_RATIO.0, LOS_RADIAL_RATIO.1);
                let c = t1 * t1.transpose() * top
                    + t2 * t2.transpose() * second
                    + n * n.transpose() * radial;
                let largest = top.max(radial);
                if largest > var_max {
                    c * (var_max / largest)
                } else {
                    c
                }
            }
        }
    }
}

/// The lower-triangular factor L with L L^T = `c` of a positive semidefinite `c` (Cholesky, a
/// pivot <= 0 taken as 0 with its column: a zero variance or an exactly singular direction), so
/// that L z, z ~ N(0, I), is a draw of N(0, c). For a diagonal `c`, L = diag(sqrt(c_kk)) exactly
/// (the paper's per-axis draws, bit for bit).
pub fn factor(c: &Matrix3<f64>) -> Matrix3<f64> {
    let mut l = Matrix3::zeros();
    for j in 0..3 {
        let mut pivot = c[(j, j)];
        for k in 0..j {
            pivot -= l[(j, k)] * l[(j, k)];
        }
        if pivot <= 0.0 {
            continue;
        }
        let d = pivot.sqrt();
        l[(j, j)] = d;
        for i in j + 1..3 {
            let mut s = c[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    l
}

/// `c` scaled so that its largest variance is `s` (0 stays 0).
pub fn with_largest_variance(c: &Matrix3<f64>, s: f64) -> Matrix3<f64> {
    let top = c.diagonal().max();
    if top > 0.0 {
        c * (s / top)
    } else {
        *c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn every_kind_draws_covariances_in_the_range() {
        let mut r = ChaCha8Rng::seed_from_u64(4);
        let (q_e, q_b) = (
            Vector3::new(300.0, 100.0, 60.0),
            Vector3::new(250.0, 250.0, 90.0),
        );
        let los = (q_e - q_b).normalize();
        for kind in KINDS {
            let mut aligned = 0;
            for _ in 0..500 {
                let c = kind.draw(&mut r, 10.0, &q_e, &q_b);
                assert!((c - c.transpose()).norm() <= 1e-12 * c.norm(), "{kind:?}");
                let e = c.symmetric_eigen();
                assert!(e.eigenvalues.min() >= -1e-12, "{kind:?}: {c}");
                assert!(e.eigenvalues.max() <= 10.0 + 1e-9, "{kind:?}: {c}");
                if kind == Kind::LineOfSight {
                    // The radial direction is an eigenvector (up to the tilt): the quadratic
                    // form along the line of sight matches one eigenvalue.
                    let i = (0..3)
                        .min_by(|a, b| {
                            let f = |k: usize| e.eigenvectors.column(k).dot(&los).abs();
                            f(*b).total_cmp(&f(*a))
                        })
                        .unwrap_or(0);
                    aligned += usize::from(
                        e.eigenvectors.column(i).dot(&los).abs() > 20f64.to_radians().cos(),
                    );
                }
                let diagonal = c.map_with_location(|i, j, x| if i == j { 0.0 } else { x });
                let off = diagonal.norm();
                match kind {
                    Kind::Diagonal | Kind::LogDiagonal => assert_eq!(off, 0.0),
                    _ => assert!(off > 0.0),
                }
            }
            if kind == Kind::LineOfSight {
                assert!(aligned >= 490, "{aligned} of 500 within 20 degrees");
            }
        }
    }

    #[test]
    fn the_factor_draws_the_covariance() {
        // L L^T = C for definite, singular and diagonal covariances, and the diagonal factor is
        // the per-axis square roots exactly.
        let mut r = ChaCha8Rng::seed_from_u64(9);
        let u = Vector3::new(0.3, -0.8, 0.5);
        let cases = [
            Kind::Rotated.draw(&mut r, 10.0, &Vector3::zeros(), &Vector3::x()),
            u * u.transpose(),
            Matrix3::from_diagonal(&Vector3::new(2.0, 0.0, 7.0)),
        ];
        for c in cases {
            let l = factor(&c);
            assert!(
                (l * l.transpose() - c).norm() < 1e-12 * (1.0 + c.norm()),
                "{c}"
            );
        }
        let d = Vector3::new(2.0, 3.0, 0.5);
        assert_eq!(
            factor(&Matrix3::from_diagonal(&d)),
            Matrix3::from_diagonal(&d.map(f64::sqrt))
        );
        // The sample covariance of L z is C (Monte Carlo, 40 000 draws: within 3 %).
        let c = Matrix3::new(4.0, -3.0, 0.5, -3.0, 4.0, 0.2, 0.5, 0.2, 1.0);
        let l = factor(&c);
        let n = 40_000;
        let mut s = Matrix3::zeros();
        for _ in 0..n {
            let v = l * normal3(&mut r);
            s += v * v.transpose() / n as f64;
        }
        assert!((s - c).norm() < 0.03 * c.norm(), "{s}");
    }
}
