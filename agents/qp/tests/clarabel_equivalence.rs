//! The active-set solver against clarabel (interior point, tight tolerances) on seeded random
//! strictly convex QPs with bounds, general rows, infinite sides, equality rows and dependent
//! rows: same optimum (objective within 1e-7 relative, x within 1e-5 of its scale), a KKT
//! certificate ≤ 1e-9 on every solve, cold and warm-started, and the same infeasibility verdict.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vigna_qp::{ActiveSet, DenseQp, QpError, QpSettings, kkt_residuals};

const INF: f64 = f64::INFINITY;

struct Instance {
    h: DMatrix<f64>,
    a: DMatrix<f64>,
    f: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller, enough for test data
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A random instance that is feasible by construction (a random point satisfies every row):
/// ill-conditioned Hessians, sparse rows, scaled copies of rows, infinite sides and equality
/// rows. With `infeasible`, row 1 is a copy of row 0 with crossed bounds instead.
fn instance(n: usize, m: usize, seed: u64, infeasible: bool) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let b = DMatrix::from_fn(n, n, |_, _| normal(&mut rng));
    let cond = 10f64.powf(rng.random_range(-3.0..0.0));
    let h = b.transpose() * &b + DMatrix::identity(n, n) * (cond * n as f64);
    let mut a = DMatrix::from_fn(m, n, |_, _| {
        if rng.random_bool(0.4) {
            0.0
        } else {
            normal(&mut rng)
        }
    });
    // some rows repeat or scale an earlier row (linearly dependent rows); the infeasible
    // instances have one such pair only, with crossed bounds
    let mut copy = vec![false; m];
    for j in 1..m {
        if !infeasible && rng.random_bool(0.15) {
            let src = rng.random_range(0..j);
            let s = rng.random_range(0.5..2.0);
            let row = a.row(src) * s;
            a.set_row(j, &row);
            copy[j] = true;
            copy[src] = true;
        }
    }
    if infeasible && m >= 2 {
        let row = a.row(0).clone_owned();
        a.set_row(1, &row);
    }
    let xf: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
    let nr = n + m;
    let mut lower = vec![-INF; nr];
    let mut upper = vec![INF; nr];
    for i in 0..nr {
        let v: f64 = if i < n {
            xf[i]
        } else {
            (0..n).map(|c| a[(i - n, c)] * xf[c]).sum()
        };
        let r: f64 = rng.random_range(0.0..1.0);
        // (no equality on a copied row: clarabel, the reference, cannot take dependent
        // equality rows without its presolve; the unit tests cover them)
        if r < 0.05 && !infeasible && !(i >= n && copy[i - n]) {
            lower[i] = v;
            upper[i] = v;
        } else {
            if r < 0.8 {
                lower[i] = v - rng.random_range(0.0..1.5);
            }
            if r > 0.25 {
                upper[i] = v + rng.random_range(0.0..1.5);
            }
        }
    }
    if infeasible && m >= 2 {
        let v: f64 = (0..n).map(|c| a[(0, c)] * xf[c]).sum();
        lower[n] = v + 1.0;
        upper[n] = INF;
        lower[n + 1] = -INF;
        upper[n + 1] = v;
    }
    let scale = 10f64.powf(rng.random_range(-1.0..2.0));
    let f: Vec<f64> = (0..n).map(|_| scale * normal(&mut rng)).collect();
    Instance {
        h,
        a,
        f,
        lower,
        upper,
    }
}

/// clarabel on the same QP: `Cx ≤ u`, `−Cx ≤ −l` for every finite side, equalities as zero
/// cones, at the gap and feasibility tolerance `tol`. Returns its status, x and objective.
fn clarabel(p: &Instance, tol: f64) -> (SolverStatus, Vec<f64>, f64) {
    let n = p.h.nrows();
    let m = p.a.nrows();
    let row = |i: usize| -> Vec<f64> {
        if i < n {
            (0..n).map(|c| if c == i { 1.0 } else { 0.0 }).collect()
        } else {
            (0..n).map(|c| p.a[(i - n, c)]).collect()
        }
    };
    let mut eq_rows = Vec::new();
    let mut eq_b = Vec::new();
    let mut in_rows = Vec::new();
    let mut in_b = Vec::new();
    for i in 0..n + m {
        let (l, u) = (p.lower[i], p.upper[i]);
        if l == u {
            eq_rows.push(row(i));
            eq_b.push(u);
            continue;
        }
        if u.is_finite() {
            in_rows.push(row(i));
            in_b.push(u);
        }
        if l.is_finite() {
            in_rows.push(row(i).iter().map(|v| -v).collect());
            in_b.push(-l);
        }
    }
    let rows: Vec<Vec<f64>> = eq_rows.iter().chain(&in_rows).cloned().collect();
    let b: Vec<f64> = eq_b.iter().chain(&in_b).copied().collect();
    let nrows = rows.len();
    let mut colptr = vec![0];
    let (mut ri, mut vals) = (Vec::new(), Vec::new());
    for c in 0..n {
        for (r, rv) in rows.iter().enumerate() {
            if rv[c] != 0.0 {
                ri.push(r);
                vals.push(rv[c]);
            }
        }
        colptr.push(ri.len());
    }
    let a_csc = CscMatrix::new(nrows, n, colptr, ri, vals);
    let mut colptr = vec![0];
    let (mut ri, mut vals) = (Vec::new(), Vec::new());
    for c in 0..n {
        for r in 0..=c {
            ri.push(r);
            vals.push(p.h[(r, c)]);
        }
        colptr.push(ri.len());
    }
    let p_csc = CscMatrix::new(n, n, colptr, ri, vals);
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if !eq_rows.is_empty() {
        cones.push(ZeroConeT(eq_rows.len()));
    }
    if !in_rows.is_empty() {
        cones.push(NonnegativeConeT(in_rows.len()));
    }
    let settings = DefaultSettings::<f64> {
        verbose: false,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        tol_ktratio: tol * 10.0,
        max_iter: 400,
        ..DefaultSettings::default()
    };
    let Ok(mut s) = DefaultSolver::new(&p_csc, &p.f, &a_csc, &b, &cones, settings) else {
        return (SolverStatus::NumericalError, vec![], f64::NAN);
    };
    s.solve();
    (s.solution.status, s.solution.x.clone(), s.solution.obj_val)
}

fn check_optimum(p: &Instance, qp: &DenseQp, objective: f64) -> Result<(), TestCaseError> {
    let k = kkt_residuals(
        &p.h,
        &p.f,
        &p.a,
        &p.lower,
        &p.upper,
        qp.x(),
        qp.multipliers(),
    );
    prop_assert!(k.max() <= 1e-9, "KKT {:?}", k);
    // the tightest tolerance clarabel reaches on this instance (at 1e-11 it sometimes stops
    // short, on its iteration cap or for lack of progress)
    let mut reference = None;
    for tol in [1e-11, 1e-9, 1e-8] {
        let (status, xc, oc) = clarabel(p, tol);
        if matches!(status, SolverStatus::Solved) {
            reference = Some((xc, oc));
            break;
        }
    }
    let Some((xc, oc)) = reference else {
        return Err(TestCaseError::fail("clarabel solved it at no tolerance"));
    };
    prop_assert!(
        (objective - oc).abs() <= 1e-7 * oc.abs().max(1.0),
        "objective {} vs clarabel {}",
        objective,
        oc
    );
    let scale = xc.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    for (a, b) in qp.x().iter().zip(&xc) {
        prop_assert!((a - b).abs() <= 1e-5 * scale, "x {} vs clarabel {}", a, b);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 400,
        rng_seed: proptest::test_runner::RngSeed::Fixed(19),
        ..ProptestConfig::default()
    })]

    #[test]
    fn same_optimum_as_clarabel(n in 1usize..24, m in 0usize..40, seed in any::<u64>()) {
        let p = instance(n, m, seed, false);
        let mut qp = DenseQp::new(&p.h, &p.a, QpSettings::default()).expect("setup");
        let info = qp.solve(&p.f, &p.lower, &p.upper, &ActiveSet::new());
        let info = match info {
            Ok(i) => i,
            Err(e) => return Err(TestCaseError::fail(format!("cold solve: {e}"))),
        };
        check_optimum(&p, &qp, info.objective)?;
        // warm start from the optimum: no iteration; from the optimum of a perturbed problem:
        // the same optimum
        let warm = qp.active_set().clone();
        let again = qp.solve(&p.f, &p.lower, &p.upper, &warm).expect("warm");
        prop_assert_eq!(again.iterations, 0);
        let q = Instance { f: p.f.iter().map(|v| -0.7 * v + 0.3).collect(), ..p };
        let info = qp.solve(&q.f, &q.lower, &q.upper, &warm).expect("perturbed");
        check_optimum(&q, &qp, info.objective)?;
    }
}

/// Seeded infeasible instances (row 1 repeats row 0 with crossed bounds): the solver never
/// returns a solution, and reports dual unboundedness (`Infeasible`) on nearly all of them.
/// The rest end in `Numerical` or `IterationLimit` (near-dependent rows make the working set
/// ill-conditioned on the way to the unbounded direction), on which the MPCs fall back to
/// clarabel, which then reports the infeasibility; clarabel agrees on every instance.
#[test]
fn infeasible_as_clarabel_says() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (mut infeasible, mut other, total) = (0, 0, 500);
    for _ in 0..total {
        let n = rng.random_range(1..12);
        let m = rng.random_range(2..20);
        let p = instance(n, m, rng.random(), true);
        let mut qp = DenseQp::new(&p.h, &p.a, QpSettings::default()).expect("setup");
        match qp.solve(&p.f, &p.lower, &p.upper, &ActiveSet::new()) {
            Err(QpError::Infeasible) => infeasible += 1,
            Err(QpError::Numerical(_) | QpError::IterationLimit(_)) => other += 1,
            r => panic!("n {n} m {m}: {r:?} on an infeasible instance"),
        }
        if p.a.row(0).iter().any(|v| *v != 0.0) {
            // clarabel's infeasibility test at its default tolerance
            let (status, _, _) = clarabel(&p, 1e-8);
            assert!(
                matches!(
                    status,
                    SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
                ),
                "clarabel {status:?}"
            );
        }
    }
    println!("infeasible {infeasible}, numerical or iteration cap {other}, of {total}");
    assert!(
        infeasible * 100 >= 97 * total,
        "infeasible {infeasible} other {other}"
    );
}

/// An MPC-like sequence: a slowly drifting linear term, each solve warm-started from the last
/// one's active set. Every step matches a cold solve, and the warm starts need fewer
/// iterations in total.
#[test]
fn warm_started_sequence_matches_cold_solves() {
    let p = instance(30, 40, 11, false);
    let mut warm_qp = DenseQp::new(&p.h, &p.a, QpSettings::default()).expect("setup");
    let mut cold_qp = warm_qp.clone();
    let mut warm = ActiveSet::new();
    let (mut it_warm, mut it_cold) = (0, 0);
    for k in 0..200 {
        let t = k as f64 * 0.05;
        let f: Vec<f64> =
            p.f.iter()
                .enumerate()
                .map(|(i, v)| v * (1.0 + 0.5 * (t + i as f64).sin()))
                .collect();
        let a = warm_qp
            .solve(&f, &p.lower, &p.upper, &warm)
            .expect("warm solve");
        let b = cold_qp
            .solve(&f, &p.lower, &p.upper, &ActiveSet::new())
            .expect("cold solve");
        warm.copy_from(warm_qp.active_set());
        it_warm += a.iterations;
        it_cold += b.iterations;
        assert!((a.objective - b.objective).abs() <= 1e-9 * b.objective.abs().max(1.0));
        for (x, y) in warm_qp.x().iter().zip(cold_qp.x()) {
            assert!((x - y).abs() < 1e-8, "step {k}: {x} vs {y}");
        }
        let kkt = kkt_residuals(
            &p.h,
            &f,
            &p.a,
            &p.lower,
            &p.upper,
            warm_qp.x(),
            warm_qp.multipliers(),
        );
        assert!(kkt.max() <= 1e-9, "step {k}: {kkt:?}");
    }
    assert!(it_warm * 2 < it_cold, "warm {it_warm} cold {it_cold}");
}
