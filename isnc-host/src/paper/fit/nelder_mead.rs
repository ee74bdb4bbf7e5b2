//! Derivative-free minimisation in a box: the Nelder-Mead simplex (reflection 1, expansion 2,
//! contraction 1/2, shrink 1/2; Lagarias et al., SIAM J. Optim. 9 (1998)), every trial point
//! projected onto the box, restarted from its best vertex until a restart no longer improves.
//! The replayed likelihood is not smooth in the parameters (the gate's decisions switch), which
//! is why no gradient is used.

use crate::error::Result;

/// Stopping rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Initial simplex: the start plus `step` along each coordinate (toward the box's inside).
    pub step: f64,
    /// Converged when the vertices' values lie within `f_tol` of the best ...
    pub f_tol: f64,
    /// ... and every vertex lies within `x_tol` of the best in every coordinate.
    pub x_tol: f64,
    /// Largest number of evaluations over all restarts.
    pub max_evals: usize,
}

/// What the minimisation found.
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    /// The best point.
    pub x: Vec<f64>,
    /// Its value.
    pub f: f64,
    /// Evaluations made.
    pub evals: usize,
    /// Whether the last restart converged (else the evaluation budget ran out).
    pub converged: bool,
}

/// Minimises `f` over the box [`lo`, `hi`] from `x0` (projected onto it). `f` may return +inf
/// for a point it cannot evaluate; an error stops the minimisation.
pub fn minimize(
    f: &mut dyn FnMut(&[f64]) -> Result<f64>,
    x0: &[f64],
    lo: &[f64],
    hi: &[f64],
    opts: &Options,
) -> Result<Minimum> {
    let n = x0.len();
    let clamp = |x: &mut Vec<f64>| {
        for i in 0..n {
            x[i] = x[i].clamp(lo[i], hi[i]);
        }
    };
    let mut evals = 0usize;
    let mut eval = |x: &[f64], evals: &mut usize| -> Result<f64> {
        *evals += 1;
        let v = f(x)?;
        Ok(if v.is_nan() { f64::INFINITY } else { v })
    };
    let mut best = x0.to_vec();
    clamp(&mut best);
    let mut best_f = eval(&best, &mut evals)?;
    let mut converged;
    loop {
        // The simplex around the best point.
        let mut pts = vec![(best.clone(), best_f)];
        for i in 0..n {
            let mut x = best.clone();
            x[i] += if x[i] + opts.step <= hi[i] {
                opts.step
            } else {
                -opts.step
            };
            clamp(&mut x);
            let v = eval(&x, &mut evals)?;
            pts.push((x, v));
        }
        converged = false;
        while evals < opts.max_evals {
            pts.sort_by(|a, b| a.1.total_cmp(&b.1));
            let spread_f = pts[n].1 - pts[0].1;
            let spread_x = pts
                .iter()
                .flat_map(|(x, _)| x.iter().zip(&pts[0].0).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max);
            if spread_f <= opts.f_tol && spread_x <= opts.x_tol {
                converged = true;
                break;
            }
            let centroid: Vec<f64> = (0..n)
                .map(|i| pts[..n].iter().map(|(x, _)| x[i]).sum::<f64>() / n as f64)
                .collect();
            let along = |t: f64| -> Vec<f64> {
                let mut x: Vec<f64> = (0..n)
                    .map(|i| centroid[i] + t * (pts[n].0[i] - centroid[i]))
                    .collect();
                clamp(&mut x);
                x
            };
            let xr = along(-1.0);
            let fr = eval(&xr, &mut evals)?;
            if fr < pts[0].1 {
                let xe = along(-2.0);
                let fe = eval(&xe, &mut evals)?;
                pts[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
            } else if fr < pts[n - 1].1 {
                pts[n] = (xr, fr);
            } else {
                // Outside contraction (toward the reflection) when it beat the worst vertex,
                // inside (toward the worst) otherwise; accepted if it beats both.
                let t = if fr < pts[n].1 { -0.5 } else { 0.5 };
                let xc = along(t);
                let fc = eval(&xc, &mut evals)?;
                if fc <= fr.min(pts[n].1) {
                    pts[n] = (xc, fc);
                } else {
                    // Shrink toward the best vertex.
                    let x0 = pts[0].0.clone();
                    for p in pts.iter_mut().skip(1) {
                        let mut x: Vec<f64> =
                            (0..n).map(|i| x0[i] + 0.5 * (p.0[i] - x0[i])).collect();
                        clamp(&mut x);
                        let v = eval(&x, &mut evals)?;
                        *p = (x, v);
                    }
                }
            }
        }
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        let improved = pts[0].1 < best_f - opts.f_tol;
        if pts[0].1 < best_f {
            best = pts[0].0.clone();
            best_f = pts[0].1;
        }
        if !improved || !converged || evals >= opts.max_evals {
            break;
        }
    }
    Ok(Minimum {
        x: best,
        f: best_f,
        evals,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_a_valley_and_respects_the_box() {
        let opts = Options {
            step: 0.5,
            f_tol: 1e-10,
            x_tol: 1e-6,
            max_evals: 5000,
        };
        // Rosenbrock's valley, minimum 0 at (1, 1).
        let mut rosen = |x: &[f64]| Ok((1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2));
        let m = minimize(&mut rosen, &[-1.2, 1.0], &[-5.0, -5.0], &[5.0, 5.0], &opts).unwrap();
        assert!(m.converged, "{m:?}");
        assert!(
            (m.x[0] - 1.0).abs() < 1e-3 && (m.x[1] - 1.0).abs() < 1e-3,
            "{m:?}"
        );
        // A minimum outside the box: the box's corner nearest to it.
        let mut bowl = |x: &[f64]| Ok((x[0] - 3.0).powi(2) + (x[1] + 2.0).powi(2));
        let m = minimize(&mut bowl, &[0.0, 0.0], &[-1.0, -1.0], &[1.0, 1.0], &opts).unwrap();
        assert!(
            (m.x[0] - 1.0).abs() < 1e-6 && (m.x[1] + 1.0).abs() < 1e-6,
            "{m:?}"
        );
    }
}
