//! Tests of the normal-equation interior point.

use super::*;

/// min -x0 - x1 s.t. x1 <= 2 (nonnegative), 3 >= |(x0, x1)| (second-order cone) and
/// [[1, x0], [x0, 1]] >= 0 (PSD triangle, |x0| <= 1): x = (1, 2) (|x| = sqrt 5 < 3).
#[test]
fn a_small_problem_with_every_cone_matches_its_known_optimum() {
    let sqrt2 = std::f64::consts::SQRT_2;
    // Rows: nonneg: 2 - x1 >= 0; SOC (3, x0, x1); PSD triangle of [[1, x0], [x0, 1]].
    let ti = vec![0, 2, 3, 5];
    let tj = vec![1, 0, 1, 0];
    let tv = vec![1.0, -1.0, -1.0, -sqrt2];
    let a = CscMatrix::new_from_triplets(7, 2, ti, tj, tv);
    let b = vec![2.0, 3.0, 0.0, 0.0, 1.0, 0.0, 1.0];
    let cones = vec![
        SupportedConeT::NonnegativeConeT(1),
        SupportedConeT::SecondOrderConeT(3),
        SupportedConeT::PSDTriangleConeT(2),
    ];
    let q = vec![-1.0, -1.0];
    let p = Blocks::new(&q, &a, &b, &cones).expect("cones it takes");
    let ans = solve(&p, 1e-8, 100);
    assert_eq!(ans.status, SolverStatus::Solved);
    assert!((ans.x[0] - 1.0).abs() < 1e-6, "{:?}", ans.x);
    assert!((ans.x[1] - 2.0).abs() < 1e-6, "{:?}", ans.x);
}

/// A problem shaped like the reference's at large K~ (groups of variables in shared PSD
/// blocks, every variable boxed, a budget row over all of them): the sparse normal
/// equations with the row as a low-rank term give the dense path's answer.
#[test]
fn sparse_normal_equations_with_a_low_rank_row_match_the_dense_ones() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let n = 360;
    let mut blocks = Vec::new();
    // |x_j| <= 1: [[1, x_j], [x_j, 1]] >= 0.
    for j in 0..n {
        blocks.push(Block {
            dim: 2,
            h: DMatrix::identity(2, 2),
            columns: vec![Column {
                var: j,
                entries: vec![(0, 1, -1.0)],
            }],
        });
    }
    // Groups of 12 variables in a 3 x 3 block I - sum x_j A_j >= 0.
    for g in 0..n / 12 {
        let columns = (0..12)
            .map(|i| Column {
                var: 12 * g + i,
                entries: vec![
                    (0, 0, rng.gen_range(-0.3..0.3)),
                    (0, 2, rng.gen_range(-0.3..0.3)),
                    (1, 1, rng.gen_range(-0.3..0.3)),
                ],
            })
            .collect();
        blocks.push(Block {
            dim: 3,
            h: DMatrix::identity(3, 3),
            columns,
        });
    }
    // The budget row: sum_j a_j x_j <= n / 10.
    blocks.push(Block {
        dim: 1,
        h: DMatrix::from_element(1, 1, n as f64 / 10.0),
        columns: (0..n)
            .map(|j| Column {
                var: j,
                entries: vec![(0, 0, rng.gen_range(0.5..1.5))],
            })
            .collect(),
    });
    let c: Vec<f64> = (0..n).map(|_| -rng.gen_range(0.1..1.0)).collect();
    let p = Blocks { n, c, blocks };
    let sparse = System::new(&p);
    assert!(matches!(&sparse, System::Sparse(sp) if sp.rows.len() == 1));
    let a = solve_scaled(&p, &sparse, 1e-8, 100);
    let b = solve_scaled(&p, &System::Dense, 1e-8, 100);
    assert_eq!(a.status, SolverStatus::Solved);
    assert_eq!(b.status, SolverStatus::Solved);
    let dx =
        a.x.iter()
            .zip(&b.x)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
    assert!(dx < 1e-6, "max |x_sparse - x_dense| = {dx}");
    // The budget binds (the objective pushes every x_j up).
    let used: f64 = p
        .blocks
        .last()
        .unwrap()
        .columns
        .iter()
        .map(|c| c.entries[0].2 * a.x[c.var])
        .sum();
    assert!((used - n as f64 / 10.0).abs() < 1e-6, "{used}");
}
