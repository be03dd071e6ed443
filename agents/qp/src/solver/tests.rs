use super::*;
use crate::kkt_residuals;

const INF: f64 = f64::INFINITY;

fn qp(h: &[f64], n: usize, a: &[f64], m: usize) -> (DMatrix<f64>, DMatrix<f64>, DenseQp) {
    let h = DMatrix::from_row_slice(n, n, h);
    let a = DMatrix::from_row_slice(m, n, a);
    let q = DenseQp::new(&h, &a, QpSettings::default()).expect("setup");
    (h, a, q)
}

fn certify(h: &DMatrix<f64>, a: &DMatrix<f64>, q: &DenseQp, f: &[f64], l: &[f64], u: &[f64]) {
    let k = kkt_residuals(h, f, a, l, u, q.x(), q.multipliers());
    assert!(k.max() <= 1e-9, "{k:?}");
}

#[test]
fn one_variable_upper_and_lower_bounds() {
    // min ½x² − 3x, x ≤ 1  →  x = 1, λ = 2
    let (h, a, mut q) = qp(&[1.0], 1, &[], 0);
    let f = [-3.0];
    let info = q
        .solve(&f, &[-INF], &[1.0], &ActiveSet::new())
        .expect("solve");
    assert!((q.x()[0] - 1.0).abs() < 1e-14);
    assert!((q.multipliers()[0] - 2.0).abs() < 1e-14);
    assert_eq!((info.iterations, info.active), (1, 1));
    assert!((info.objective - (0.5 - 3.0)).abs() < 1e-14);
    certify(&h, &a, &q, &f, &[-INF], &[1.0]);
    // lower bound active: x ≥ 2 with f = 0 → λ = −2
    q.solve(&[0.0], &[2.0], &[INF], &ActiveSet::new())
        .expect("solve");
    assert!((q.x()[0] - 2.0).abs() < 1e-14);
    assert!((q.multipliers()[0] + 2.0).abs() < 1e-14);
    assert_eq!(q.active_set().rows(), &[(0, Side::Lower)]);
}

#[test]
fn dependent_and_degenerate_rows() {
    // min ½‖x − (2, 2)‖², rows x₁ + x₂ ≤ 1 three times (identical, so dependent), plus
    // 2x₁ + 2x₂ ≤ 2 (the same hyperplane scaled) and x₁ ≤ 0.5 through the same vertex
    let h = [1.0, 0.0, 0.0, 1.0];
    let a = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 1.0, 0.0];
    let (hm, am, mut q) = qp(&h, 2, &a, 5);
    let f = [-2.0, -2.0];
    let l = [-INF; 7];
    let u = [INF, INF, 1.0, 1.0, 1.0, 2.0, 0.5];
    q.solve(&f, &l, &u, &ActiveSet::new()).expect("solve");
    assert!((q.x()[0] - 0.5).abs() < 1e-12 && (q.x()[1] - 0.5).abs() < 1e-12);
    certify(&hm, &am, &q, &f, &l, &u);
    // warm-started from every row at once (dependent ones are skipped)
    let mut warm = ActiveSet::new();
    for r in 0..7 {
        warm.push(r, Side::Upper);
    }
    q.solve(&f, &l, &u, &warm).expect("warm");
    assert!((q.x()[0] - 0.5).abs() < 1e-12 && (q.x()[1] - 0.5).abs() < 1e-12);
    certify(&hm, &am, &q, &f, &l, &u);
    // a vertex where more rows pass than there are variables: x ≤ 0, y ≤ 0, x + y ≤ 0
    let (hm, am, mut q) = qp(&h, 2, &[1.0, 1.0], 1);
    let (l, u) = ([-INF; 3], [0.0, 0.0, 0.0]);
    let f = [-1.0, -3.0];
    q.solve(&f, &l, &u, &ActiveSet::new()).expect("solve");
    assert!(q.x()[0].abs() < 1e-12 && q.x()[1].abs() < 1e-12);
    certify(&hm, &am, &q, &f, &l, &u);
}

#[test]
fn equality_rows_hold_and_have_free_sign() {
    // min ½‖x‖² − x₁ s.t. x₁ + x₂ = 1, x₁ − x₂ = 0.2: unique point (0.6, 0.4)
    let (h, a, mut q) = qp(&[1.0, 0.0, 0.0, 1.0], 2, &[1.0, 1.0, 1.0, -1.0], 2);
    let f = [-1.0, 0.0];
    let l = [-INF, -INF, 1.0, 0.2];
    let u = [INF, INF, 1.0, 0.2];
    q.solve(&f, &l, &u, &ActiveSet::new()).expect("solve");
    assert!((q.x()[0] - 0.6).abs() < 1e-12 && (q.x()[1] - 0.4).abs() < 1e-12);
    certify(&h, &a, &q, &f, &l, &u);
}

#[test]
fn infeasible_problems_are_reported() {
    // x₁ + x₂ ≥ 2 and x₁ + x₂ ≤ 1 (as two rows), the dual is unbounded
    let (_, _, mut q) = qp(&[2.0, 0.5, 0.5, 1.0], 2, &[1.0, 1.0, 1.0, 1.0], 2);
    let l = [-INF, -INF, 2.0, -INF];
    let u = [INF, INF, INF, 1.0];
    assert_eq!(
        q.solve(&[0.3, -0.1], &l, &u, &ActiveSet::new()),
        Err(QpError::Infeasible)
    );
    // bounds that cross, and a zero row asked to be ≥ 1
    assert_eq!(
        q.solve(
            &[0.0, 0.0],
            &[-INF, 3.0, -INF, -INF],
            &[INF, 2.0, INF, INF],
            &ActiveSet::new()
        ),
        Err(QpError::Infeasible)
    );
    let (_, _, mut z) = qp(&[1.0], 1, &[0.0], 1);
    assert_eq!(
        z.solve(&[0.0], &[-INF, 1.0], &[INF, INF], &ActiveSet::new()),
        Err(QpError::Infeasible)
    );
    // and the solver still works afterwards
    assert!(
        z.solve(&[0.0], &[-INF, -1.0], &[INF, INF], &ActiveSet::new())
            .is_ok()
    );
}

#[test]
fn bad_input_and_the_iteration_cap_are_errors() {
    let h = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert_eq!(
        DenseQp::new(&h, &DMatrix::zeros(0, 2), QpSettings::default()).err(),
        Some(QpError::NotPositiveDefinite)
    );
    let (_, _, mut q) = qp(&[1.0, 0.0, 0.0, 1.0], 2, &[1.0, 1.0], 1);
    assert!(matches!(
        q.solve(&[0.0], &[0.0; 3], &[1.0; 3], &ActiveSet::new()),
        Err(QpError::Dimension { .. })
    ));
    assert!(matches!(
        q.solve(&[f64::NAN, 0.0], &[0.0; 3], &[1.0; 3], &ActiveSet::new()),
        Err(QpError::NonFinite(_))
    ));
    q.set_settings(QpSettings {
        max_iter: 1,
        ..QpSettings::default()
    });
    // needs two additions (both bounds) from a cold start
    assert_eq!(
        q.solve(
            &[-5.0, -5.0],
            &[-INF; 3],
            &[1.0, 1.0, INF],
            &ActiveSet::new()
        ),
        Err(QpError::IterationLimit(1))
    );
}

#[test]
fn a_wrong_warm_start_is_repaired() {
    // box 0 ≤ x ≤ 1 in 3-D, the unconstrained optimum (0.3, 2, −1): active x₂ ≤ 1, x₃ ≥ 0
    let (h, a, mut q) = qp(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3, &[], 0);
    let f = [-0.3, -2.0, 1.0];
    let (l, u) = ([0.0; 3], [1.0; 3]);
    let mut warm = ActiveSet::new();
    warm.push(0, Side::Lower);
    warm.push(1, Side::Lower);
    warm.push(2, Side::Upper);
    warm.push(17, Side::Upper); // out of range: ignored
    q.solve(&f, &l, &u, &warm).expect("solve");
    let x = q.x();
    assert!((x[0] - 0.3).abs() < 1e-14 && (x[1] - 1.0).abs() < 1e-14 && x[2].abs() < 1e-14);
    certify(&h, &a, &q, &f, &l, &u);
    // the right warm start needs no iteration
    let right = q.active_set().clone();
    let info = q.solve(&f, &l, &u, &right).expect("solve");
    assert_eq!(info.iterations, 0);
}
