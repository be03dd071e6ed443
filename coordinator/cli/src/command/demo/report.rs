//! The sections of `report.json` made from the coordinator's last fleet status: one per phase,
//! the vehicles' closed-loop figures by kind, and the faults.

use serde_json::json;
use vigna_wire::messages::{FleetStatus, Phase, PhaseState};

/// The phase sections of `report.json`: a phase that did not run says so and why.
pub fn phase_sections(status: &FleetStatus) -> serde_json::Map<String, serde_json::Value> {
    let mut out = serde_json::Map::new();
    for r in &status.mission.phases {
        let name = match r.phase {
            Phase::Survey => "survey",
            Phase::MapBuild => "map",
            Phase::Allocation => "allocation",
            Phase::InField => "in_field",
        };
        let v = match &r.state {
            PhaseState::NotRun(why) => json!({ "state": "not-run", "reason": why }),
            PhaseState::Failed(why) => json!({ "state": "failed", "reason": why }),
            PhaseState::Done => json!({ "state": "done" }),
            PhaseState::Running => json!({ "state": "running", "progress": r.progress }),
            PhaseState::Pending => json!({ "state": "pending" }),
        };
        let mut v = v;
        if let Some(obj) = v.as_object_mut() {
            for (k, x) in &r.figures {
                obj.insert(k.clone(), json!(x));
            }
            for (k, x) in &r.notes {
                obj.insert(k.clone(), json!(x));
            }
        }
        out.insert(name.into(), v);
    }
    out
}

/// The `ugv` and `quadrotor` sections of `report.json`: each vehicle's closed-loop figures over
/// the whole mission, taken from the in-field phase's `ID.figure` entries, and sortie by sortie
/// (`ID.sortie-N.figure`) in its `sorties` list.
pub fn vehicle_sections(
    status: &FleetStatus,
    sections: &serde_json::Map<String, serde_json::Value>,
) -> serde_json::Map<String, serde_json::Value> {
    let kind_of = |id: &str| {
        status
            .agents
            .iter()
            .find(|a| a.agent.as_str() == id)
            .and_then(|a| a.last_status.as_ref())
            .map(|s| s.kind)
    };
    let mut ugv = serde_json::Map::new();
    let mut quad = serde_json::Map::new();
    if let Some(serde_json::Value::Object(f)) = sections.get("in_field") {
        for (k, v) in f {
            let Some((id, name)) = k.split_once('.') else {
                continue;
            };
            let section = match kind_of(id) {
                Some(vigna_domain::VehicleKind::Ugv4ws) => &mut ugv,
                Some(vigna_domain::VehicleKind::Quadrotor) => &mut quad,
                _ => continue,
            };
            let Some(o) = section
                .entry(id.to_owned())
                .or_insert_with(|| json!({}))
                .as_object_mut()
            else {
                continue;
            };
            // `sortie-N.figure`: the figures of the vehicle's N-th sortie, in `sorties[N-1]`
            let per_sortie = name
                .strip_prefix("sortie-")
                .and_then(|r| r.split_once('.'))
                .and_then(|(n, fig)| Some((n.parse::<usize>().ok()?.checked_sub(1)?, fig)));
            match per_sortie {
                Some((n, fig)) => {
                    let list = o.entry("sorties").or_insert_with(|| json!([]));
                    if let Some(list) = list.as_array_mut() {
                        while list.len() <= n {
                            list.push(json!({}));
                        }
                        if let Some(e) = list[n].as_object_mut() {
                            e.insert(fig.to_owned(), v.clone());
                        }
                    }
                }
                None => {
                    o.insert(name.to_owned(), v.clone());
                }
            }
        }
    }
    let mut out = serde_json::Map::new();
    out.insert("ugv".into(), serde_json::Value::Object(ugv));
    out.insert("quadrotor".into(), serde_json::Value::Object(quad));
    out
}

/// The `faults` section of `report.json`: the in-field phase's `faults.*` figures (vehicles lost
/// and rejoined, tasks reassigned, how long a lost vehicle was silent before it was detected,
/// coordinator restarts, duplicate, stale and garbage events), moved out of `in_field`.
pub fn faults_section(
    sections: &mut serde_json::Map<String, serde_json::Value>,
) -> serde_json::Map<String, serde_json::Value> {
    let mut faults = serde_json::Map::new();
    if let Some(serde_json::Value::Object(f)) = sections.get_mut("in_field") {
        let keys: Vec<String> = f
            .keys()
            .filter(|k| k.starts_with("faults."))
            .cloned()
            .collect();
        for k in keys {
            if let Some(v) = f.remove(&k) {
                faults.insert(k["faults.".len()..].to_owned(), v);
            }
        }
    }
    let mut out = serde_json::Map::new();
    out.insert("faults".into(), serde_json::Value::Object(faults));
    out
}

/// Drops the sortie-by-sortie figures (`ID.sortie-N.figure`) from the `in_field` section: they
/// are in the vehicle sections' `sorties` lists.
pub fn drop_sortie_figures(sections: &mut serde_json::Map<String, serde_json::Value>) {
    if let Some(serde_json::Value::Object(f)) = sections.get_mut("in_field") {
        f.retain(|k, _| {
            !k.split_once('.')
                .is_some_and(|(_, n)| n.starts_with("sortie-"))
        });
    }
}
