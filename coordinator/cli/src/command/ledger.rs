//! `vigna ledger show FILE`: what a mission journal holds, replayed through the task ledger
//! (`vigna_coordinator::audit`): each task's state, who did it, how often it changed hands, and
//! how many completions were credited (exactly one for a task done; a report refused as stale is
//! counted apart).

use std::path::{Path, PathBuf};

use serde_json::json;
use vigna_coordinator::audit::audit;
use vigna_coordinator::journal::read_file;
use vigna_wire::messages::TaskState;

#[derive(Debug, clap::Subcommand)]
pub enum LedgerCommand {
    /// Replay a ledger file (not one a running coordinator holds open): every task's state, its
    /// agent, how often it changed hands and how many completions were credited.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(which: LedgerCommand) -> anyhow::Result<()> {
    match which {
        LedgerCommand::Show { file, json } => show(&file, json),
    }
}

pub fn show(path: &Path, as_json: bool) -> anyhow::Result<()> {
    let (fleet, records) = read_file(path)?;
    let records: Vec<_> = records.into_iter().map(|(_, r)| r).collect();
    let a = audit(&records);
    if as_json {
        let mut out = serde_json::to_value(&a)?;
        if let Some(o) = out.as_object_mut() {
            o.insert("fleet".into(), json!(fleet));
            o.insert(
                "exactly_once".into(),
                serde_json::to_value(a.exactly_once())?,
            );
        }
        println!("{}", vigna_wire::json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "ledger {} — fleet {fleet}: {} records, {} routes, {} events applied, {} reports refused, {} coordinator restarts{}",
        path.display(),
        a.records,
        a.routes,
        a.events_applied,
        a.reports_refused,
        a.coordinator_restarts,
        if a.finished { ", mission finished" } else { "" }
    );
    println!(
        "{:<28} {:<10} {:<10} {:>6} {:>9}  note",
        "task", "state", "agent", "moved", "credited"
    );
    for t in &a.tasks {
        let state = match t.state {
            TaskState::Pending => "pending",
            TaskState::Assigned => "assigned",
            TaskState::Running => "running",
            TaskState::Done => "done",
            TaskState::Failed => "failed",
        };
        println!(
            "{:<28} {:<10} {:<10} {:>6} {:>9}  {}",
            t.task.as_str(),
            state,
            t.agent.as_ref().map_or("-", |a| a.as_str()),
            t.reassignments,
            t.credited,
            t.note.as_deref().unwrap_or("")
        );
    }
    Ok(())
}
