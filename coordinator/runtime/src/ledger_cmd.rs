//! `vigna ledger show FILE`: what a mission journal holds, replayed through the task ledger:
//! each task's state, who did it, how often it changed hands, and how many completions were
//! credited (exactly one for a task done; a report refused as stale is counted apart).

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::json;
use vigna_wire::messages::TaskState;

use crate::journal::{Record, read_file};
use crate::ledger::{Ledger, LedgerChange};

pub fn show(path: &Path, as_json: bool) -> anyhow::Result<()> {
    let (fleet, records) = read_file(path)?;
    let mut ledger = Ledger::new(1);
    let mut credited: BTreeMap<String, u32> = BTreeMap::new();
    let mut refused = 0u64;
    let (mut events, mut restarts, mut routes) = (0u64, 0u64, 0u64);
    let mut phases = None;
    let mut map = None;
    for (_, r) in &records {
        match r {
            Record::Map(m) => map = Some(&m.map),
            Record::FieldTasks(_) => {
                if let Some(m) = map {
                    ledger.set_pass_lengths(crate::ledger::pass_lengths(m));
                }
            }
            Record::TaskAdded { task, label } => ledger.add(task.clone(), label.clone()),
            Record::Assigned {
                agent,
                epoch,
                tasks,
            } => {
                routes += 1;
                ledger.replay_epoch(*epoch);
                ledger.assign(agent, tasks);
            }
            Record::Event(ev) => {
                events += 1;
                match ledger.apply(&ev.agent, &ev.body) {
                    Some(LedgerChange::Done { task, .. }) => {
                        *credited.entry(task.to_string()).or_default() += 1
                    }
                    Some(LedgerChange::Stale(_)) => refused += 1,
                    _ => {}
                }
            }
            Record::Started { .. } => restarts += 1,
            Record::Reopened { task } => {
                ledger.reopen_failed(task);
            }
            Record::Mission(m) => phases = Some(m.clone()),
            _ => {}
        }
    }
    let restarts = restarts.saturating_sub(1);
    let tasks: Vec<serde_json::Value> = ledger
        .entries()
        .iter()
        .map(|e| {
            json!({
                "task": e.task,
                "label": e.label,
                "state": e.state,
                "agent": e.agent,
                "reassignments": e.reassignments,
                "segment": ledger.task(&e.task).and_then(|t| match t.kind {
                    vigna_domain::TaskKind::Pass { segment, .. } => segment,
                    vigna_domain::TaskKind::Survey { .. } => None,
                }),
                "note": e.note,
                "credited": credited.get(e.task.as_str()).copied().unwrap_or(0),
            })
        })
        .collect();
    if as_json {
        let out = json!({
            "fleet": fleet,
            "records": records.len(),
            "coordinator_restarts": restarts,
            "routes": routes,
            "events_applied": events,
            "reports_refused": refused,
            "passes_resumed": ledger.resumed().len(),
            "finished": phases.as_ref().is_some_and(|m| m.finished),
            "tasks": tasks,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "ledger {} — fleet {fleet}: {} records, {routes} routes, {events} events applied, {refused} reports refused, {restarts} coordinator restarts{}",
        path.display(),
        records.len(),
        if phases.as_ref().is_some_and(|m| m.finished) {
            ", mission finished"
        } else {
            ""
        }
    );
    println!(
        "{:<28} {:<10} {:<10} {:>6} {:>9}  note",
        "task", "state", "agent", "moved", "credited"
    );
    for e in ledger.entries() {
        let state = match e.state {
            TaskState::Pending => "pending",
            TaskState::Assigned => "assigned",
            TaskState::Running => "running",
            TaskState::Done => "done",
            TaskState::Failed => "failed",
        };
        println!(
            "{:<28} {:<10} {:<10} {:>6} {:>9}  {}",
            e.task.as_str(),
            state,
            e.agent.as_ref().map_or("-", |a| a.as_str()),
            e.reassignments,
            credited.get(e.task.as_str()).copied().unwrap_or(0),
            e.note.as_deref().unwrap_or("")
        );
    }
    Ok(())
}
