//! The sections of `report.json` made from the coordinator's last fleet status: one per phase,
//! the vehicles' closed-loop figures by kind, and the faults; and the whole report of a demo.

use serde_json::json;
use vigna_coordinator::passes::{PASS_NOTE_PREFIX, UNASSIGNABLE_NOTE_PREFIX, pass_note_fields};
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
            let mut passes = Vec::new();
            let mut unassignable = Vec::new();
            for (k, x) in &r.notes {
                if let Some(task) = k.strip_prefix(PASS_NOTE_PREFIX) {
                    let mut pass = serde_json::Map::new();
                    pass.insert("task".into(), json!(task));
                    for (field, value) in pass_note_fields(x) {
                        let value = if value == "-" {
                            json!(null)
                        } else {
                            json!(value)
                        };
                        pass.insert(field.into(), value);
                    }
                    passes.push(serde_json::Value::Object(pass));
                } else if let Some(task) = k.strip_prefix(UNASSIGNABLE_NOTE_PREFIX) {
                    unassignable.push(json!({ "task": task, "reason": x }));
                } else {
                    obj.insert(k.clone(), json!(x));
                }
            }
            // the allocation's passes (work, requirement, vehicle) and those nobody can take
            if r.phase == Phase::Allocation {
                obj.insert("passes".into(), json!(passes));
                obj.insert("unassignable".into(), json!(unassignable));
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

/// The work a vehicle has the implements for: the fleet file's list, else its kind's.
fn capabilities_of(
    fleet: &vigna_coordinator::config::FleetConfig,
    agent: &vigna_wire::messages::AgentEntry,
) -> Vec<&'static str> {
    let entry = fleet.vehicles.iter().find(|v| v.id == agent.agent);
    let kind = entry
        .map(|v| v.kind)
        .or(agent.last_status.as_ref().map(|s| s.kind));
    let caps = match (entry, kind) {
        (Some(v), _) => v
            .capability_set()
            .unwrap_or_else(|_| vigna_coordinator::passes::default_capabilities(v.kind)),
        (None, Some(k)) => vigna_coordinator::passes::default_capabilities(k),
        (None, None) => Default::default(),
    };
    caps.into_iter().map(|w| w.as_str()).collect()
}

/// What `report.json` is made of, at the end of a demo.
pub(super) struct DemoOutcome<'a> {
    pub fleet: &'a vigna_coordinator::config::FleetConfig,
    pub scenario: &'a vigna_domain::Scenario,
    pub status: &'a FleetStatus,
    pub watch: &'a super::watch::Watch,
    pub killed: &'a [String],
    pub injector: &'a super::faults::Injector,
    pub restarts: &'a std::collections::BTreeMap<String, u32>,
    pub check: &'a Result<vigna_coordinator::audit::ExactlyOnce, String>,
}

/// The whole `report.json`: scenario, fleet, mission, each phase, the faults (injected, the
/// process exits, the restarts and the ledger check) and each vehicle kind's figures.
pub(super) fn demo_report(o: &DemoOutcome<'_>) -> anyhow::Result<serde_json::Value> {
    let mut report = serde_json::Map::new();
    report.insert(
        "scenario".into(),
        if let Some(f) = o.fleet.field.as_ref().filter(|_| !o.scenario.has_ground_truth()) {
            // a field of the user's own: what is known of it is in the `map` section
            json!({
                "name": o.scenario.spec.name,
                "cloud": o.fleet.base_dir.join(&f.cloud).display().to_string(),
                "boundary": o.fleet.base_dir.join(&f.boundary).display().to_string(),
                "origin": f.origin,
                "home": o.scenario.spec.home,
            })
        } else {
            json!({
                "name": o.scenario.spec.name,
                "rows": o.scenario.rows.len(),
                "row_length_m": o.scenario.rows.iter().map(|r| r.length()).sum::<f64>() / o.scenario.rows.len().max(1) as f64,
                "row_spacing_m": o.scenario.spec.rows.spacing_m,
            })
        },
    );
    report.insert(
        "fleet".into(),
        json!({
            "fleet": o.fleet.fleet.as_str(),
            "vehicles": o.status.agents.iter().map(|a| json!({
                "id": a.agent.as_str(),
                "kind": a.last_status.as_ref().map(|s| s.kind.to_string()),
                "online": a.online,
                "map_version": a.last_status.as_ref().and_then(|s| s.map_version),
                "battery": a.last_status.as_ref().map(|s| s.battery),
                "capabilities": capabilities_of(o.fleet, a),
            })).collect::<Vec<_>>(),
            "all_online_s": o.watch.all_online_s,
            "all_holding_map_s": o.watch.all_mapped_s.map(|(_, t)| t),
            "map_version_held": o.watch.all_mapped_s.map(|(v, _)| v),
            "dropped_payloads": o.status.dropped,
            "processes_killed_after_grace": o.killed,
        }),
    );
    report.insert("mission".into(), serde_json::to_value(&o.status.mission)?);
    let mut sections = phase_sections(o.status);
    let mut faults = faults_section(&mut sections);
    if let Some(serde_json::Value::Object(f)) = faults.get_mut("faults") {
        f.insert(
            "injected".into(),
            json!(
                o.injector
                    .runs
                    .iter()
                    .map(|r| r.report())
                    .collect::<Vec<_>>()
            ),
        );
        f.insert(
            "process_exits".into(),
            json!(
                o.watch
                    .exits
                    .iter()
                    .map(|e| json!({
                        "process": e.process,
                        "at_s": e.at_s,
                        "status": e.status,
                        "injected": e.injected,
                        "restarted_s": e.restarted_s,
                    }))
                    .collect::<Vec<_>>()
            ),
        );
        f.insert("restarts".into(), json!(o.restarts));
        f.insert(
            "ledger_check".into(),
            match o.check {
                Ok(c) => json!({
                    "passes": c.passes,
                    "done": c.done,
                    "credited_once": c.credited_once,
                    "worked_once": c.worked_once,
                    "worked_again_after_handover": c.worked_again_after_handover,
                    "holds": c.holds(),
                    "violations": c.violations,
                }),
                Err(e) => json!({ "holds": false, "error": e }),
            },
        );
    }
    report.extend(faults);
    report.extend(vehicle_sections(o.status, &sections));
    drop_sortie_figures(&mut sections);
    report.extend(sections);
    Ok(serde_json::Value::Object(report))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A status whose allocation planned a spraying pass for ugv-1, a scouting one for quad-1,
    /// and left one nobody can do.
    fn status_with_an_unassignable_pass() -> FleetStatus {
        let fleet = vigna_coordinator::config::FleetConfig::builtin();
        let scenario = vigna_domain::Scenario::barolo();
        let mut s = vigna_coordinator::core::initial_status(&fleet, &scenario);
        let alloc = s
            .mission
            .phases
            .iter_mut()
            .find(|r| r.phase == Phase::Allocation)
            .unwrap();
        alloc.state = PhaseState::Done;
        for (k, v) in [
            (
                "pass.pass-00",
                "work=spraying requirement=ugv_only vehicle=ugv-1",
            ),
            (
                "pass.pass-01",
                "work=scouting requirement=either vehicle=quad-1",
            ),
            ("pass.pass-02", "work=spraying requirement=nobody vehicle=-"),
            ("unassignable.pass-02", "no_capable_vehicle"),
        ] {
            alloc.notes.insert(k.into(), v.into());
        }
        s
    }

    #[test]
    fn the_allocation_section_lists_each_pass_and_the_unassignable_ones() {
        let sections = phase_sections(&status_with_an_unassignable_pass());
        let a = &sections["allocation"];
        assert_eq!(
            a["passes"],
            json!([
                {"task": "pass-00", "work": "spraying", "requirement": "ugv_only", "vehicle": "ugv-1"},
                {"task": "pass-01", "work": "scouting", "requirement": "either", "vehicle": "quad-1"},
                {"task": "pass-02", "work": "spraying", "requirement": "nobody", "vehicle": null},
            ])
        );
        assert_eq!(
            a["unassignable"],
            json!([{"task": "pass-02", "reason": "no_capable_vehicle"}])
        );
        // the notes are moved into the lists, not left as keys of their own
        assert!(a.get("pass.pass-00").is_none() && a.get("unassignable.pass-02").is_none());
        // other phases get no such lists
        assert!(sections["survey"].get("passes").is_none());
        // and `vigna status` names the unassignable pass
        let table = crate::command::status::render_table(&status_with_an_unassignable_pass());
        assert!(
            table.contains("unassignable passes: pass-02 (no_capable_vehicle)"),
            "{table}"
        );
    }
}
