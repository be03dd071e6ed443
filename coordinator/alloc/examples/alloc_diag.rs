//! Scratch diagnostics of the large instance (not a benchmark).
use std::time::Instant;
use vigna_alloc::*;
struct Wall(Instant);
impl Clock for Wall {
    fn now_s(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}
fn main() {
    if std::env::args().any(|a| a == "export") {
        export();
        return;
    }
    let inst = bench::large_instance(2000);
    let args: Vec<String> = std::env::args().collect();
    let limit: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0.8);
    let strategy = match args.get(2).map(String::as_str) {
        Some("classic") => Strategy::Classic,
        _ => Strategy::Lns,
    };
    let cfg = AllocConfig {
        strategy,
        max_evaluations: u64::MAX,
        effort: Effort::Fixed {
            restarts: 1,
            perturbations: 0,
        },
        ..Default::default()
    };
    let clock = Wall(Instant::now());
    let t0 = Instant::now();
    let opts = SolveOptions {
        energy: None,
        budget: Some(TimeBudget {
            clock: &clock,
            limit_s: limit,
        }),
    };
    let (plan, trace) =
        allocate_traced(&inst.tasks, &inst.vehicles, &inst.cost, &cfg, &opts).unwrap();
    println!(
        "wall {:.3}s makespan {:.1} lb {:?} gap {:?} unassigned {} evals {} trace {:?}",
        t0.elapsed().as_secs_f64(),
        plan.makespan_s,
        plan.lower_bound_s,
        plan.gap,
        plan.unassigned.len(),
        plan.evaluations,
        trace
    );
    if std::env::args().any(|a| a == "describe") {
        describe(&inst, &plan);
    }
    let mut f: Vec<f64> = plan.routes.iter().map(|r| r.finish_s).collect();
    f.sort_by(f64::total_cmp);
    println!(
        "finish quantiles: {:?}",
        [0, 10, 25, 50, 75, 90, 99]
            .iter()
            .map(|q| f[q * (f.len() - 1) / 99] as i64)
            .collect::<Vec<_>>()
    );
}
#[allow(dead_code)]
fn export() {
    let inst = bench::large_instance(2000);
    let e = export_instance(&inst.tasks, &inst.vehicles, &inst.cost, true, None, 3000).unwrap();
    std::fs::write("/tmp/large.json", e.to_json().unwrap()).unwrap();
}
#[allow(dead_code)]
pub fn describe(inst: &bench::Instance, plan: &Plan) {
    let by_id: std::collections::HashMap<&str, &Task> =
        inst.tasks.iter().map(|t| (t.id.as_str(), t)).collect();
    let mut lines = Vec::new();
    for (r, v) in plan.routes.iter().zip(&inst.vehicles) {
        let work: f64 = r
            .legs
            .iter()
            .map(|l| by_id[l.task_id.as_str()].length_m)
            .sum();
        let mut rows: Vec<u32> = r
            .legs
            .iter()
            .map(|l| by_id[l.task_id.as_str()].inter_row)
            .collect();
        rows.dedup();
        lines.push((
            r.finish_s,
            format!(
                "{} {:?} y={:.0} finish {:.0} legs {} work {:.0} m dist {:.0} m rows {:?}",
                v.id,
                v.kind,
                v.start.north,
                r.finish_s,
                r.legs.len(),
                work,
                r.distance_m,
                rows
            ),
        ));
    }
    lines.sort_by(|a, b| b.0.total_cmp(&a.0));
    for l in lines.iter().take(6) {
        println!("{}", l.1);
    }
}
