//! A vehicle's closed-loop figures over the whole mission: every sortie it flew or drove
//! (interrupted ones included) reports its figures when it ends, and they are merged here by
//! what each figure is, not overwritten by the last sortie's. Pure.
//!
//! The rule comes from the figure's name:
//! - `landed`, `truth_available`: the smallest (every sortie must have landed, or been measured
//!   against the ground truth, for the mission's figure to be 1);
//! - a name with `max`, or `error`: the largest (`cte_max_m`, `landing_error_m`);
//! - a name with `min`: the smallest (`row_clearance_min_m`);
//! - a name with `rms`: the root of the time-weighted mean of the squares;
//! - a name with `mean`, or a percentage or rate that is a setting of the run
//!   (`state_bound_pct`, `turbulence_sigma_mps`, `wind_mps`): the time-weighted mean;
//! - anything else is a count or an amount and adds up (`collisions`, `distance_m`,
//!   `passes_done`, `flight_time_s`).
//!
//! A sortie's weight is its duration (`flight_time_s` or `sim_time_s`, else 1).

use std::collections::BTreeMap;

/// How a figure combines over sorties.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Merge {
    Max,
    Min,
    Rms,
    Mean,
    Sum,
}

/// The rule for a figure, from its name.
pub fn merge_rule(name: &str) -> Merge {
    if name == "landed" || name == "truth_available" {
        Merge::Min
    } else if name.contains("max") || name.contains("error") {
        Merge::Max
    } else if name.contains("min") {
        Merge::Min
    } else if name.contains("rms") {
        Merge::Rms
    } else if name.contains("mean")
        || name == "state_bound_pct"
        || name == "turbulence_sigma_mps"
        || name == "wind_mps"
    {
        Merge::Mean
    } else {
        Merge::Sum
    }
}

fn weight(figures: &BTreeMap<String, f64>) -> f64 {
    ["flight_time_s", "sim_time_s"]
        .iter()
        .find_map(|k| figures.get(*k).copied())
        .filter(|w| w.is_finite() && *w > 0.0)
        .unwrap_or(1.0)
}

/// The figures of every sortie of one vehicle, merged (see the module's rules). A figure a
/// sortie did not report is merged over the sorties that did.
pub fn merge_sorties(sorties: &[BTreeMap<String, f64>]) -> BTreeMap<String, f64> {
    let mut acc: BTreeMap<String, (f64, f64)> = BTreeMap::new(); // (value or weighted sum, weight)
    for s in sorties {
        let w = weight(s);
        for (k, &v) in s {
            if !v.is_finite() {
                continue;
            }
            let e = acc.entry(k.clone());
            match merge_rule(k) {
                Merge::Max => {
                    e.and_modify(|a| a.0 = a.0.max(v)).or_insert((v, w));
                }
                Merge::Min => {
                    e.and_modify(|a| a.0 = a.0.min(v)).or_insert((v, w));
                }
                Merge::Sum => {
                    e.and_modify(|a| a.0 += v).or_insert((v, w));
                }
                Merge::Rms => {
                    e.and_modify(|a| {
                        a.0 += w * v * v;
                        a.1 += w;
                    })
                    .or_insert((w * v * v, w));
                }
                Merge::Mean => {
                    e.and_modify(|a| {
                        a.0 += w * v;
                        a.1 += w;
                    })
                    .or_insert((w * v, w));
                }
            }
        }
    }
    acc.into_iter()
        .map(|(k, (v, w))| {
            let out = match merge_rule(&k) {
                Merge::Rms => (v / w).sqrt(),
                Merge::Mean => v / w,
                _ => v,
            };
            (k, out)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figs(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
        pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
    }

    #[test]
    fn an_earlier_sortie_s_collision_and_worst_error_are_not_lost() {
        let first = figs(&[
            ("collisions", 1.0),
            ("cte_max_m", 0.30),
            ("cte_rms_m", 0.10),
            ("row_clearance_min_m", 0.5),
            ("sim_time_s", 100.0),
            ("passes_done", 2.0),
            ("landed", 1.0),
        ]);
        let second = figs(&[
            ("collisions", 0.0),
            ("cte_max_m", 0.05),
            ("cte_rms_m", 0.02),
            ("row_clearance_min_m", 0.9),
            ("sim_time_s", 300.0),
            ("passes_done", 3.0),
            ("landed", 0.0),
        ]);
        let m = merge_sorties(&[first, second.clone()]);
        assert_eq!(m["collisions"], 1.0);
        assert_eq!(m["cte_max_m"], 0.30);
        assert_eq!(m["row_clearance_min_m"], 0.5);
        assert_eq!(m["passes_done"], 5.0);
        assert_eq!(m["sim_time_s"], 400.0);
        assert_eq!(m["landed"], 0.0);
        assert_eq!(merge_rule("truth_available"), Merge::Min);
        // time-weighted: sqrt((100·0.01 + 300·0.0004) / 400)
        let rms = ((100.0 * 0.01 + 300.0 * 0.0004) / 400.0f64).sqrt();
        assert!((m["cte_rms_m"] - rms).abs() < 1e-12);
        // one sortie alone is itself
        assert_eq!(merge_sorties(std::slice::from_ref(&second)), second);
    }

    #[test]
    fn the_rules_by_name() {
        assert_eq!(merge_rule("pos_dev_max_m"), Merge::Max);
        assert_eq!(merge_rule("landing_error_m"), Merge::Max);
        assert_eq!(merge_rule("front_overlap_min_pct"), Merge::Min);
        assert_eq!(merge_rule("cross_track_mean_m"), Merge::Mean);
        assert_eq!(merge_rule("thrust_limit_violations"), Merge::Sum);
        assert_eq!(merge_rule("distance_m"), Merge::Sum);
    }
}
