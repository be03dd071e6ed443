//! What a sortie is given and what it tells: its plan ([`SortiePlan`]: the kind, the tasks,
//! the map, where the vehicle is, the seed, the ground truth and the vehicle source) and its
//! reports ([`SortieReport`]), with the helpers every kind's sortie reads its plan through.

use std::collections::BTreeMap;
use std::sync::Arc;

use vigna_domain::task::Direction;
use vigna_domain::{Task, TaskId, TaskKind, VehicleKind, VineyardMap};
use vigna_wire::messages::Capture;

use crate::field;
use crate::plant::PlantState;
use crate::vehicles::{SortieContext, VehicleSource};

/// What a sortie tells the runtime, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum SortieReport {
    /// The vehicle's state (sent every few tenths of a simulated second).
    Moved {
        state: PlantState,
        progress: f32,
    },
    Started(TaskId),
    Progress {
        task: TaskId,
        progress: f32,
    },
    Done {
        task: TaskId,
        figures: BTreeMap<String, f64>,
    },
    Failed {
        task: TaskId,
        reason: String,
    },
    Capture(Capture),
    /// The sortie's closed-loop figures, sent as its loop ends (completed, failed or stopped),
    /// before the reports of its last tasks: a task's end never reaches the coordinator before
    /// the figures of the sortie that did it.
    Figures {
        figures: BTreeMap<String, f64>,
        /// The loop stopped before every task was done.
        interrupted: bool,
    },
    /// The sortie is over; `figures` are its closed-loop figures (as in [`SortieReport::Figures`]).
    Ended {
        state: PlantState,
        figures: BTreeMap<String, f64>,
    },
}

/// Where a sortie's reports go.
pub type ReportSink = tokio::sync::mpsc::UnboundedSender<SortieReport>;

/// Everything a sortie needs.
#[derive(Debug, Clone)]
pub struct SortiePlan {
    pub kind: VehicleKind,
    pub tasks: Vec<Task>,
    pub map: Arc<VineyardMap>,
    /// Where the vehicle is when the sortie starts (ENU, up AMSL relative to the origin).
    pub start: PlantState,
    pub seed: u64,
    /// Mean wind for the aerial vehicles, ENU m/s.
    pub mean_wind_enu_mps: [f64; 3],
    /// Where to write the sortie's plots (SVG), if anywhere.
    pub plot: Option<std::path::PathBuf>,
    /// Fault injection (UGV): the inter-rows where the vehicle's implement fails a third of
    /// the way along a pass, which ends the sortie there with that pass failed.
    pub fail_in_inter_rows: Vec<u32>,
    /// The scenario's ground truth (see [`crate::truth`]), for the simulated plant and the
    /// figures only; `None` (or a truth in another frame than the map's) lets the map stand in.
    pub truth: Option<Arc<crate::truth::GroundTruth>>,
    /// Where the sortie's vehicle comes from.
    pub vehicles: Arc<dyn VehicleSource>,
}

impl SortiePlan {
    pub(crate) fn context(&self) -> SortieContext<'_> {
        SortieContext {
            map: &self.map,
            seed: self.seed,
        }
    }

    /// The ground truth when it can be compared with the map (same frame).
    pub(crate) fn truth(&self) -> Option<&crate::truth::GroundTruth> {
        let t = self.truth.as_deref()?;
        if t.fits(&self.map) {
            Some(t)
        } else {
            tracing::warn!(
                "the scenario's ground truth is not in the map's frame: the figures are measured against the map"
            );
            None
        }
    }
}

/// Writes a sortie's plots; a failure is logged (plots are not worth stopping the vehicle).
pub(crate) fn plot(plan: &SortiePlan, title: &str, panels: &[crate::plots::Panel]) {
    if let Some(path) = &plan.plot {
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        match crate::plots::write_panels(path, title, panels) {
            Ok(()) => tracing::info!(path = %path.display(), "sortie plots written"),
            Err(e) => tracing::warn!("sortie plots: {e}"),
        }
    }
}

pub(crate) fn terrain_of(map: &VineyardMap) -> impl Fn(f64, f64) -> f64 + '_ {
    move |e, n| map.terrain.height(e, n).unwrap_or(map.origin.alt_m)
}

/// A pass task's inter-row and direction, and how to measure its progress on `map`.
fn pass_of(
    map: &VineyardMap,
    task: &Task,
) -> Result<((u32, Direction), field::PassProgress), String> {
    match task.kind {
        TaskKind::Pass {
            inter_row,
            direction,
            segment,
            ..
        } => {
            let progress = field::PassProgress::new(map, inter_row, direction, segment)
                .map_err(|e| format!("{}: {e}", task.id))?;
            Ok(((inter_row, direction), progress))
        }
        TaskKind::Survey { .. } => Err(format!("{} is a survey task, not a pass", task.id)),
    }
}

/// A sortie's passes (inter-row and direction each) and their progress measures, in order.
pub(crate) type SortiePasses = (Vec<(u32, Direction)>, Vec<field::PassProgress>);

/// The passes of a sortie: inter-row and direction each, and their progress measures.
pub(crate) fn passes_of(map: &VineyardMap, tasks: &[Task]) -> Result<SortiePasses, String> {
    let mut out = (
        Vec::with_capacity(tasks.len()),
        Vec::with_capacity(tasks.len()),
    );
    for t in tasks {
        let (pass, progress) = pass_of(map, t)?;
        out.0.push(pass);
        out.1.push(progress);
    }
    Ok(out)
}
