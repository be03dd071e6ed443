//! Wheel-QP iterations and solve time over a sweep (prints mean iterations and p50 µs).
use vigna_ugv::bench::bench_wheel_qp;
use vigna_ugv::control::WheelQp;
use vigna_ugv::kinematics::VehicleParams;

fn main() {
    let p = VehicleParams::default();
    let Ok(mut qp) = WheelQp::new(p, 1e-3) else {
        return;
    };
    let mut it = 0u32;
    let mut worst: f64 = 0.0;
    for k in 0..97 {
        let s = k as f64 / 96.0 * 2.0 - 1.0;
        if let Ok(r) = qp.solve(1.0, s * p.max_steer, -0.5 * s * p.max_steer) {
            it += r.iterations;
            worst = worst.max(r.slip_residual);
        }
    }
    println!(
        "mean iterations {:.2}, worst residual {:.2e}",
        it as f64 / 97.0,
        worst
    );
    println!("{:?}", bench_wheel_qp(3000));
}
