use super::*;
use crate::model::{G, QuadAirframeConfig};

fn af() -> QuadAirframe {
    QuadAirframe::new(&QuadAirframeConfig::default()).expect("airframe")
}

#[test]
fn zoh_matches_double_integrator_closed_form() {
    let a = af();
    let (ac, bc) = hover_linearisation(&a, 0.0);
    let dt = 0.05;
    let m = discretise(&ac, &bc, dt);
    // z chain: z+ = z + dt vz + dt²/2 δT/m
    assert!((m.a[(idx::Z, idx::VZ)] - dt).abs() < 1e-15);
    assert!((m.b[(idx::Z, 0)] - dt * dt / 2.0 / a.mass_kg).abs() < 1e-15);
    // x chain: x from pitch torque is a 4th-order integrator: g dt⁴/24 / Jyy
    let expect = G * dt.powi(4) / 24.0 / a.inertia[1];
    assert!(
        (m.b[(idx::X, 2)] - expect).abs() < 1e-15,
        "{}",
        m.b[(idx::X, 2)]
    );
    // disturbance: vx gains dt·d
    assert!((m.e[(idx::VX, 0)] - dt).abs() < 1e-15);
    // no coupling from yaw torque into x at ψ0 = 0
    assert_eq!(m.b[(idx::X, 3)], 0.0);
}

#[test]
fn dare_solution_satisfies_riccati_and_stabilises() {
    let a = af();
    let (ac, bc) = hover_linearisation(&a, 0.3);
    let m = discretise(&ac, &bc, 0.02);
    let cfg = MpcConfig::default();
    let q = Mat12::from_diagonal(&SMatrix::<f64, 12, 1>::from_row_slice(&cfg.q_diag));
    let r = SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::from_row_slice(&cfg.r_diag));
    let (p, k) = dare(&m.a, &m.b, &q, &r).expect("dare");
    let s = r + m.b.transpose() * p * m.b;
    let res = q + m.a.transpose() * p * m.a
        - m.a.transpose() * p * m.b * s.try_inverse().expect("inv") * m.b.transpose() * p * m.a
        - p;
    assert!(res.amax() < 1e-6 * p.amax(), "residual {}", res.amax());
    // closed loop spectral radius < 1 (power iteration on A - BK)
    let acl = m.a - m.b * k;
    let mut x = State12::from_element(1.0);
    for _ in 0..3000 {
        x = acl * x;
    }
    assert!(x.norm() < 1e-3, "closed loop not stable: {}", x.norm());
}

#[test]
fn unconstrained_step_matches_lqr_when_horizon_long_and_inactive() {
    // with terminal cost P from the DARE and inactive constraints, the MPC's first move
    // equals the LQR law u = -K x (principle of optimality)
    let a = af();
    let cfg = MpcConfig::default();
    let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let mut x0 = State12::zeros();
    x0[idx::X] = 0.05;
    x0[idx::Y] = -0.03;
    x0[idx::Z] = 0.02;
    x0[idx::PSI] = 0.01;
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    let sol = mpc
        .solve(&x0, &refs, &uff, &Vector3::zeros())
        .expect("solve");
    let lqr = -mpc.lqr_k * x0;
    for k in 0..4 {
        assert!(
            (sol.u0[k] - lqr[k]).abs() < 1e-3 * (1.0 + lqr[k].abs()),
            "k {k}: mpc {} lqr {}",
            sol.u0[k],
            lqr[k]
        );
    }
}

#[test]
fn sparse_and_condensed_formulations_agree() {
    // the same QP written two ways: the first move must match, also with active bounds
    let a = af();
    let sp = MpcConfig {
        solver: QpSolver::Clarabel,
        ..MpcConfig::default()
    };
    let co = MpcConfig {
        formulation: Formulation::Condensed,
        solver: QpSolver::Clarabel,
        ..MpcConfig::default()
    };
    let mut m1 = Mpc::new(&a, &sp, 0.0).expect("sparse");
    let mut m2 = Mpc::new(&a, &co, 0.0).expect("condensed");
    let (lo, hi) = m1.input_box();
    for (k, scale) in [0.05, 1.0, 6.0].into_iter().enumerate() {
        let mut x0 = State12::zeros();
        x0[idx::X] = scale;
        x0[idx::Y] = -0.5 * scale;
        x0[idx::Z] = 0.3 * scale;
        x0[idx::VX] = 0.2 * scale;
        x0[idx::PSI] = 0.05 * scale;
        let mut refs = vec![State12::zeros(); sp.horizon];
        for (i, r) in refs.iter_mut().enumerate() {
            r[idx::X] = 0.1 * i as f64;
        }
        let uff = vec![Vector4::new(1.0, 0.0, 0.0, 0.0); sp.horizon];
        let d = Vector3::new(0.2, -0.1, 0.05 * k as f64);
        let s1 = m1.solve(&x0, &refs, &uff, &d).expect("s1");
        let s2 = m2.solve(&x0, &refs, &uff, &d).expect("s2");
        for j in 0..4 {
            let tol = 2e-3 * (hi[j] - lo[j]);
            assert!(
                (s1.u0[j] - s2.u0[j]).abs() < tol,
                "case {k} input {j}: {} vs {}",
                s1.u0[j],
                s2.u0[j]
            );
        }
    }
}

#[test]
fn screening_keeps_the_full_problem_s_optimum() {
    let a = af();
    let cfg = MpcConfig {
        solver: QpSolver::Clarabel,
        ..MpcConfig::default()
    };
    let mut screened = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let mut full = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let (lo, hi) = screened.input_box();
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    // a small error: no box binds, the problem without boxes gives the answer
    let mut x0 = State12::zeros();
    x0[idx::X] = 0.5;
    x0[idx::VY] = 0.3;
    let s = screened
        .solve(&x0, &refs, &uff, &Vector3::zeros())
        .expect("solve");
    let f = full
        .solve_with_every_row(&x0, &refs, &uff, &Vector3::zeros())
        .expect("solve");
    assert!(s.screened && !f.screened);
    for j in 0..4 {
        assert!(
            (s.u0[j] - f.u0[j]).abs() < 1e-3 * (hi[j] - lo[j]),
            "input {j}: {} vs {}",
            s.u0[j],
            f.u0[j]
        );
    }
    // chasing a reference that runs away at 15 m/s from 7.5 m/s: the prediction without
    // boxes leaves the 8 m/s box on vx, so the full problem is solved
    let mut x0 = State12::zeros();
    x0[idx::VX] = 7.5;
    let fast: Vec<State12> = (0..cfg.horizon)
        .map(|i| {
            let mut r = State12::zeros();
            r[idx::X] = 15.0 * cfg.dt_s * (i + 1) as f64;
            r[idx::VX] = 15.0;
            r
        })
        .collect();
    let s = screened
        .solve(&x0, &fast, &uff, &Vector3::zeros())
        .expect("solve");
    assert!(!s.screened);
}

#[test]
fn constraints_hold_for_large_errors() {
    let a = af();
    let cfg = MpcConfig::default();
    let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let (lo, hi) = mpc.input_box();
    let mut x0 = State12::zeros();
    x0[idx::X] = 20.0;
    x0[idx::Z] = -10.0;
    x0[idx::PSI] = 1.0;
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    let sol = mpc
        .solve(&x0, &refs, &uff, &Vector3::zeros())
        .expect("solve");
    for k in 0..4 {
        assert!(sol.u0[k] <= hi[k] + 1e-5 * (hi[k] - lo[k]));
        assert!(sol.u0[k] >= lo[k] - 1e-5 * (hi[k] - lo[k]));
    }
    // saturated thrust (big climb needed), torques saturated
    assert!(
        (sol.u0[0] - hi[0]).abs() < 1e-3 * hi[0],
        "thrust {}",
        sol.u0[0]
    );
}

/// A random MPC problem: state, a reference running off at a random velocity, feed-forward
/// and disturbance (seeded).
fn random_problem(
    rng: &mut rand_chacha::ChaCha8Rng,
    n: usize,
    dt: f64,
) -> (State12, Vec<State12>, Vec<Vector4<f64>>, Vector3<f64>) {
    use rand::Rng;
    let mut x0 = State12::zeros();
    // from gentle to violent: a random scale of the widest errors
    let scale: f64 = rng.random_range(0.02..1.0f64).powi(2);
    let lim = [3.0, 3.0, 2.0, 7.0, 7.0, 3.5, 0.5, 0.5, 1.0, 3.0, 3.0, 1.5];
    for (i, l) in lim.iter().enumerate() {
        let l = l * scale;
        x0[i] = rng.random_range(-l..l);
    }
    let v = Vector3::new(
        rng.random_range(-10.0..10.0) * scale,
        rng.random_range(-10.0..10.0) * scale,
        rng.random_range(-3.0..3.0) * scale,
    );
    let refs = (0..n)
        .map(|i| {
            let mut r = State12::zeros();
            for k in 0..3 {
                r[k] = v[k] * dt * (i + 1) as f64;
                r[3 + k] = v[k];
            }
            r
        })
        .collect();
    let uff = vec![Vector4::new(rng.random_range(-5.0..5.0), 0.0, 0.0, 0.0); n];
    let d = Vector3::new(
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        rng.random_range(-1.0..1.0),
    );
    (x0, refs, uff, d)
}

#[test]
fn active_set_matches_clarabel_at_tight_tolerance() {
    // random states from gentle to saturating: the same verdict, the same optimum (objective
    // within 1e-7 relative, first input within 1e-4 of its box width) as clarabel on the
    // same condensed QP at 1e-10, and a KKT certificate ≤ 1e-9 on every active-set solve
    use rand::SeedableRng;
    let a = af();
    let cfg = MpcConfig::default();
    let mut fast = Mpc::new(&a, &cfg, 0.0).expect("active set");
    let mut reference = Mpc::new(
        &a,
        &MpcConfig {
            solver: QpSolver::Clarabel,
            formulation: Formulation::Condensed,
            tolerance: 1e-10,
            max_iter: 400,
            ..cfg.clone()
        },
        0.0,
    )
    .expect("clarabel");
    let (lo, hi) = fast.input_box();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let (mut solved, mut active, mut infeasible, mut fallbacks, mut max_it) = (0, 0, 0, 0, 0);
    for case in 0..300 {
        let (x0, refs, uff, d) = random_problem(&mut rng, cfg.horizon, cfg.dt_s);
        let s = fast.solve(&x0, &refs, &uff, &d);
        let r = reference.solve(&x0, &refs, &uff, &d);
        match (s, r) {
            (Ok(s), Ok(r)) => {
                if s.fallback {
                    // past the iteration cap: clarabel (sparse form) answered this step
                    fallbacks += 1;
                    continue;
                }
                let k = fast.certificate().expect("certificate");
                assert!(k.max() <= 1e-9, "case {case}: {k:?}");
                max_it = max_it.max(s.iterations);
                let tol = 1e-7;
                assert!(
                    (s.objective - r.objective).abs() <= tol * r.objective.abs().max(1.0),
                    "case {case}: objective {} vs {}",
                    s.objective,
                    r.objective
                );
                let tol = 1e-4;
                for j in 0..4 {
                    assert!(
                        (s.u0[j] - r.u0[j]).abs() <= tol * (hi[j] - lo[j]),
                        "case {case} input {j}: {} vs {}",
                        s.u0[j],
                        r.u0[j]
                    );
                }
                solved += 1;
                active += usize::from(s.active_constraints > 0);
            }
            (Err(MpcFailure::Infeasible(_)), Err(MpcFailure::Infeasible(_))) => infeasible += 1,
            (s, r) => panic!("case {case}: active set {s:?}, clarabel {r:?}"),
        }
    }
    // the sample covers inactive and active problems (and some infeasible ones); these
    // unrelated problems in a row are a poor warm start, yet few reach the iteration cap
    println!(
        "solved {solved} active {active} infeasible {infeasible} fallbacks {fallbacks} \
         max iterations {max_it}"
    );
    assert!(
        solved > 200 && active > 50 && active < solved,
        "{solved} {active} {infeasible}"
    );
    assert!(
        fallbacks * 50 <= solved,
        "{fallbacks} fallbacks in {solved}"
    );
}

#[test]
fn warm_start_is_used_and_changes_nothing() {
    // the same problem twice: the second solve starts from the first's active set and needs
    // no iteration; a cold solver gives the same answer
    let a = af();
    let cfg = MpcConfig::default();
    let mut warm = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let mut x0 = State12::zeros();
    x0[idx::X] = 20.0;
    x0[idx::VY] = 5.0;
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    let d = Vector3::zeros();
    let first = warm.solve(&x0, &refs, &uff, &d).expect("first");
    assert!(first.active_constraints > 0 && first.iterations > 0);
    let second = warm.solve(&x0, &refs, &uff, &d).expect("second");
    assert_eq!(second.iterations, 0);
    for k in 0..4 {
        assert!((first.u0[k] - second.u0[k]).abs() < 1e-12);
    }
    assert_eq!(warm.fallbacks(), 0);
}

#[test]
fn iteration_cap_falls_back_to_clarabel_and_counts() {
    let a = af();
    let cfg = MpcConfig {
        qp_max_iter: 1,
        ..MpcConfig::default()
    };
    let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let mut x0 = State12::zeros();
    x0[idx::X] = 20.0;
    x0[idx::Z] = -10.0;
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    let s = mpc
        .solve(&x0, &refs, &uff, &Vector3::zeros())
        .expect("solve");
    assert!(s.fallback && s.solver == QpSolver::Clarabel, "{s:?}");
    assert_eq!(mpc.fallbacks(), 1);
    assert!(mpc.certificate().is_none());
    // clarabel's answer respects the input box
    let (lo, hi) = mpc.input_box();
    for k in 0..4 {
        assert!(s.u0[k] <= hi[k] + 1e-4 && s.u0[k] >= lo[k] - 1e-4);
    }
}

#[test]
fn infeasible_start_is_reported_not_panicking() {
    let a = af();
    let cfg = MpcConfig::default();
    let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
    let mut x0 = State12::zeros();
    x0[idx::PHI] = 1.4; // far outside the roll box, cannot be brought back in one step
    x0[idx::P] = 3.9;
    let refs = vec![State12::zeros(); cfg.horizon];
    let uff = vec![Vector4::zeros(); cfg.horizon];
    let r = mpc.solve(&x0, &refs, &uff, &Vector3::zeros());
    assert!(matches!(r, Err(MpcFailure::Infeasible(_))), "{r:?}");
    // NaN input
    x0[0] = f64::NAN;
    assert!(matches!(
        mpc.solve(&x0, &refs, &uff, &Vector3::zeros()),
        Err(MpcFailure::NonFiniteInput)
    ));
    // and the solver still works afterwards
    let ok = mpc.solve(&State12::zeros(), &refs, &uff, &Vector3::zeros());
    assert!(ok.is_ok());
}
