use super::*;
use crate::model::{FixedWingAirframe, linearise, trim};
use crate::wind::{SurveyWindConfig, disturbance_box};
use nalgebra::{DMatrix, DVector};

fn design() -> TubeDesign {
    let af = FixedWingAirframe::mh900();
    let t = trim(&af, 12.0).expect("trim");
    let lm = linearise(&af, &t, 0.1).expect("lin");
    let cfg = TubeMpcConfig::default();
    let w = disturbance_box(
        &SurveyWindConfig::default(),
        12.0,
        0.1,
        cfg.w_n_sigma,
        cfg.w_model_margin,
    )
    .expect("w");
    TubeDesign::new(&lm, &w, &[0.0; NX], &cfg).expect("design")
}

#[test]
fn lqr_matches_scalar_riccati() {
    // x+ = a x + b u, cost q x² + r u²: P solves P = q + a²P − a²b²P²/(r + b²P)
    let (a, b, q, r) = (1.2, 0.5, 1.0, 2.0);
    let (k, p, _) = dlqr(
        &DMatrix::from_element(1, 1, a),
        &DMatrix::from_element(1, 1, b),
        &DMatrix::from_element(1, 1, q),
        &DMatrix::from_element(1, 1, r),
    )
    .expect("lqr");
    let p = p[(0, 0)];
    // closed form of the scalar DARE: b²P² + (r − a²r − q b²)P − q r = 0
    let (aa, bb, cc) = (b * b, r - a * a * r - q * b * b, -q * r);
    let p_exact = (-bb + (bb * bb - 4.0 * aa * cc).sqrt()) / (2.0 * aa);
    assert!((p - p_exact).abs() < 1e-8, "{p} vs {p_exact}");
    assert!((k[(0, 0)] + a * b * p / (r + b * b * p)).abs() < 1e-9);
}

#[test]
fn tube_design_is_consistent() {
    let d = design();
    let f = &d.figures;
    assert!(f.spectral_radius < 1.0);
    assert!(f.alpha <= 0.05 && f.s >= 1);
    // the Raković condition really holds: A_K^s W ⊆ α W, checked on every vertex direction
    let mut m = DMatrix::<f64>::identity(NX, NX);
    for _ in 0..f.s {
        m = &d.a_k * m;
    }
    for i in 0..NX {
        let h: f64 = (0..NX).map(|l| m[(i, l)].abs() * f.w_box[l]).sum();
        assert!(h <= f.alpha * f.w_box[i] * (1.0 + 1e-12));
    }
    // tightening is positive and leaves room
    for j in 0..3 {
        assert!(f.state_tightening[j] > 0.0);
        assert!(
            f.state_bounds_tightened[j] > 0.2 * f.state_bounds[j],
            "{f:?}"
        );
        assert!(f.input_tightening[j] > 0.0);
        assert!(f.input_bands_tightened[j] > 0.0);
    }
}

#[test]
fn tube_contains_simulated_error_trajectories() {
    // e+ = A_K e + w with w on the vertices of W (the worst case for a box): every
    // component stays inside the tube's bounding box
    let d = design();
    let f = &d.figures;
    let w = DVector::from_row_slice(&f.w_box);
    let mut rng_state: u64 = 12345;
    let mut e = DVector::<f64>::zeros(NX);
    let mut max_ratio: f64 = 0.0;
    for _ in 0..5000 {
        let mut wk = w.clone();
        for i in 0..NX {
            rng_state = rng_state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            if (rng_state >> 33) & 1 == 1 {
                wk[i] = -wk[i];
            }
        }
        e = &d.a_k * e + wk;
        for i in 0..NX {
            max_ratio = max_ratio.max(e[i].abs() / f.tube_box[i]);
        }
    }
    assert!(max_ratio <= 1.0, "{max_ratio}");
    // and the support is not absurdly loose: random vertices reach a good part of it
    assert!(max_ratio > 0.2, "{max_ratio}");
}

#[test]
fn nominal_mpc_tracks_a_heading_step_within_bounds() {
    let d = design();
    let cfg = TubeMpcConfig::default();
    let mut mpc = NominalMpc::new(&d, &cfg).expect("mpc");
    let n = mpc.horizon();
    // the nominal system starts 0.2 rad right of the reference heading
    let mut z = [0.0; NX];
    z[LinIdx::PSI] = 0.2;
    let targets = Targets {
        x: vec![[0.0; NX]; n + 1],
        u: vec![[0.0; NU]; n + 1],
        r: vec![[0.0; 3]; n + 1],
    };
    for _ in 0..100 {
        let out = mpc.solve(&z, &targets).expect("solve");
        let SolveOutcome::Solved { v0, .. } = out else {
            panic!("{out:?}");
        };
        for j in 0..NU {
            assert!(v0[j].abs() <= d.figures.input_bands_tightened[j] + 1e-6);
        }
        let zn =
            &d.model.a * DVector::from_row_slice(&z) + &d.model.b * DVector::from_row_slice(&v0);
        for i in 0..NX {
            z[i] = zn[i];
        }
        assert!(z[LinIdx::PSI].abs() <= d.figures.state_bounds_tightened[2] + 1e-6);
    }
    assert!(z[LinIdx::PSI].abs() < 0.01, "{}", z[LinIdx::PSI]);
    // bad targets are errors, not panics
    let bad = Targets {
        x: vec![],
        u: vec![],
        r: vec![],
    };
    assert!(mpc.solve(&z, &bad).is_err());
    let mut zz = z;
    zz[0] = f64::NAN;
    assert!(mpc.solve(&zz, &targets).is_err());
}

#[test]
fn active_set_matches_clarabel_on_random_nominal_problems() {
    // random nominal states and targets, from gentle to saturating: the same verdict and
    // the same optimum as clarabel at 1e-10 (objective of the condensed QP within 1e-7
    // relative, first input within 1e-4 of its band's width), and a KKT certificate
    // ≤ 1e-9 on every active-set solve
    use rand::{Rng, SeedableRng};
    let d = design();
    let cfg = TubeMpcConfig::default();
    let mut fast = NominalMpc::new(&d, &cfg).expect("active set");
    let mut reference = NominalMpc::new(
        &d,
        &TubeMpcConfig {
            solver: QpSolver::Clarabel,
            tol_gap: 1e-10,
            tol_feas: 1e-10,
            max_iter: 400,
            ..cfg.clone()
        },
    )
    .expect("clarabel");
    let n = fast.horizon();
    let vb = d.figures.input_bands_tightened;
    let zb = d.figures.state_bounds_tightened;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut solved, mut active, mut infeasible) = (0, 0, 0);
    for case in 0..300 {
        let scale: f64 = rng.random_range(0.05..1.5);
        let mut z = [0.0; NX];
        z[LinIdx::V] = scale * rng.random_range(-1.0..1.0) * zb[0];
        z[LinIdx::H] = scale * rng.random_range(-1.0..1.0) * zb[1];
        z[LinIdx::PSI] = scale * rng.random_range(-1.0..1.0) * zb[2];
        z[LinIdx::GAMMA] = scale * rng.random_range(-0.05..0.05);
        z[LinIdx::PHI] = scale * rng.random_range(-0.3..0.3);
        z[LinIdx::Q] = scale * rng.random_range(-0.2..0.2);
        let rate = rng.random_range(-0.2..0.2);
        let climb = rng.random_range(-1.0..1.0);
        let mut t = Targets {
            x: vec![[0.0; NX]; n + 1],
            u: vec![[0.0; NU]; n + 1],
            r: vec![[0.0; 3]; n + 1],
        };
        for i in 0..=n {
            let ti = i as f64 * 0.1;
            t.x[i][LinIdx::PSI] = rate * ti;
            t.x[i][LinIdx::H] = climb * ti;
            t.r[i] = [0.0, climb * ti, rate * ti];
            for j in 0..NU {
                t.u[i][j] = 0.5 * vb[j] * (rate / 0.2);
            }
        }
        let a = fast.solve(&z, &t).expect("solve");
        let b = reference.solve(&z, &t).expect("solve");
        match (a, b) {
            (
                SolveOutcome::Solved {
                    v0,
                    fallback,
                    active: na,
                    ..
                },
                SolveOutcome::Solved { v0: w0, .. },
            ) => {
                assert!(!fallback, "case {case}");
                let c = fast.cond.as_ref().expect("condensed");
                let k = fast.certificate().expect("certificate");
                assert!(k.max() <= 1e-9, "case {case}: {k:?}");
                // the condensed objective at clarabel's inputs
                let x = &reference.solver.solution.x;
                let obj = |v: &[f64]| -> f64 {
                    let hv = &c.hess * DVector::from_row_slice(v);
                    (0..v.len())
                        .map(|i| 0.5 * v[i] * hv[i] + c.f[i] * v[i])
                        .sum()
                };
                let (oa, ob) = (obj(c.qp.x()), obj(&x[..NU * n]));
                assert!(
                    (oa - ob).abs() <= 1e-7 * oa.abs().max(1.0),
                    "case {case}: objective {oa} vs {ob}"
                );
                for j in 0..NU {
                    assert!(
                        (v0[j] - w0[j]).abs() <= 1e-4 * 2.0 * vb[j],
                        "case {case} input {j}: {} vs {}",
                        v0[j],
                        w0[j]
                    );
                }
                solved += 1;
                active += usize::from(na > 0);
            }
            (SolveOutcome::Failed(_), SolveOutcome::Failed(_)) => infeasible += 1,
            (a, b) => panic!("case {case}: active set {a:?}, clarabel {b:?}"),
        }
    }
    println!("solved {solved} active {active} infeasible {infeasible}");
    assert!(
        solved > 150 && active > 30 && active < solved && infeasible > 0,
        "{solved} {active} {infeasible}"
    );
}

#[test]
fn infeasible_start_is_reported_not_panicking() {
    let d = design();
    let cfg = TubeMpcConfig::default();
    let mut mpc = NominalMpc::new(&d, &cfg).expect("mpc");
    let n = mpc.horizon();
    let mut z = [0.0; NX];
    z[LinIdx::H] = 100.0; // far outside the ±15 m altitude band
    let targets = Targets {
        x: vec![[0.0; NX]; n + 1],
        u: vec![[0.0; NU]; n + 1],
        r: vec![[0.0; 3]; n + 1],
    };
    let out = mpc.solve(&z, &targets).expect("solve");
    assert!(matches!(out, SolveOutcome::Failed(_)), "{out:?}");
}
