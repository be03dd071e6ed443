//! Phase progression: the mission waits for its fleet, then runs survey, map build,
//! allocation and in-field work in order, each supervised until it ends or times out.

use tracing::{info, warn};
use vigna_domain::VehicleKind;
use vigna_wire::messages::{AlertLevel, Phase, PhaseState};

use super::{Coordinator, ENVELOPE_WAIT_MS, Effect, SURVEY_RETURN_GRACE_MS, SurveyRun};
use crate::journal::Record;
use crate::ledger;
use crate::map_phase::{BuiltMap, CloudSource};
use crate::mission_record::MAP_BUILD_SKIPPED;
use crate::passes;
use crate::survey_task;

impl Coordinator {
    /// Moves the mission on: waits for the fleet (or its deadline), then runs the phases in
    /// order; a running phase is supervised until it ends or times out.
    pub(super) fn tick(&mut self, now_ms: u64) {
        if !self.mission.started() && !self.fleet_ready(now_ms) {
            return;
        }
        self.supervise_vehicles(now_ms);
        if !self.running_phase_ended(now_ms) {
            return;
        }
        while let Some(phase) = self.mission.next_pending() {
            self.phase_started_ms = now_ms;
            if self.start_phase(phase, now_ms) {
                return;
            }
        }
        if self.mission.finish_if_concluded(now_ms)
            && self.published_revision != Some(self.mission.revision())
        {
            info!("mission finished");
        }
    }

    /// Starts the mission once the fleet file's vehicles are online or the wait is over; false
    /// while it still waits.
    fn fleet_ready(&mut self, now_ms: u64) -> bool {
        let (on, all) = self.book.expected_online();
        let waited = now_ms.saturating_sub(self.started_ms);
        if on < all && waited < self.wait_ms {
            return false;
        }
        if on < all {
            warn!("starting the mission with {on} of {all} vehicles online after {waited} ms");
        } else {
            info!("all {all} vehicles online: mission starts");
        }
        self.mission.start(now_ms);
        true
    }

    /// What every tick does for the vehicles: routes re-sent, events given up waiting for,
    /// lost vehicles' work handed on, the routes rebalanced when due, failed passes offered again.
    fn supervise_vehicles(&mut self, now_ms: u64) {
        self.resend_unacknowledged(now_ms);
        for ev in self.inbox.expire(now_ms) {
            warn!(agent = %ev.agent, seq = ev.seq, "gave up waiting for earlier events");
            self.ack_due.insert(ev.agent.clone());
            self.apply_event(ev, now_ms);
        }
        self.recover_missing_agents(now_ms);
        if self.rebalance_at_ms.is_some_and(|t| now_ms >= t) {
            self.rebalance_at_ms = None;
            self.rebalance(now_ms);
        }
        self.offer_failed_again(now_ms);
    }

    /// Supervises the running phase; true when it has ended (or none runs) and the next may
    /// start.
    fn running_phase_ended(&mut self, now_ms: u64) -> bool {
        let timed_out = now_ms.saturating_sub(self.phase_started_ms) > self.phase_timeout_ms;
        match self.mission.status().phase {
            Some(Phase::MapBuild) => false,
            Some(Phase::Survey) => self.survey_ended(now_ms, timed_out),
            Some(Phase::InField) => self.in_field_ended(timed_out),
            Some(Phase::Allocation) | None => true,
        }
    }

    /// The survey's progress; it ends when the flight is done, its aircraft has been lost past
    /// the grace period, or the phase timed out.
    fn survey_ended(&mut self, now_ms: u64, timed_out: bool) -> bool {
        let Some(run) = &self.survey else {
            return false;
        };
        let task = run.task.clone();
        if let Some(e) = self.ledger.entry(&task) {
            let p = e.progress;
            self.mission.set_progress(Phase::Survey, p);
        }
        let lost_for = self.survey_lost_at_ms.map(|t| now_ms.saturating_sub(t));
        if self.ledger.is_finished(&task) {
            self.finish_survey(now_ms, None);
        } else if lost_for.is_some_and(|d| d >= SURVEY_RETURN_GRACE_MS) {
            let agent = run.agent.clone();
            self.finish_survey(
                now_ms,
                Some(format!(
                    "{agent} was lost during the flight and not back within {} s",
                    SURVEY_RETURN_GRACE_MS / 1000
                )),
            );
        } else if timed_out {
            self.finish_survey(
                now_ms,
                Some(format!(
                    "no end of flight after {} s",
                    self.phase_timeout_ms / 1000
                )),
            );
        } else {
            return false;
        }
        true
    }

    /// The in-field progress; it ends, with its figures, when every pass is finished or the
    /// phase timed out.
    fn in_field_ended(&mut self, timed_out: bool) -> bool {
        let open = self
            .field_tasks
            .iter()
            .filter(|t| !self.ledger.is_finished(t))
            .count();
        let n = self.field_tasks.len().max(1);
        let progress: f32 = self
            .field_tasks
            .iter()
            .filter_map(|t| self.ledger.entry(t))
            .map(|e| e.progress)
            .sum::<f32>()
            / n as f32;
        self.mission.set_progress(Phase::InField, progress);
        if open > 0 && !timed_out {
            return false;
        }
        let figures = self.in_field_figures();
        self.mission.set_figures(Phase::InField, figures);
        let state = if open == 0 {
            info!("in-field work done");
            PhaseState::Done
        } else {
            PhaseState::Failed(format!(
                "{open} passes not finished after {} s",
                self.phase_timeout_ms / 1000
            ))
        };
        self.mission.set_phase(Phase::InField, state, 1.0);
        true
    }

    /// Starts `phase`, or records why it is not run; true when it is running (the next waits).
    fn start_phase(&mut self, phase: Phase, now_ms: u64) -> bool {
        match phase {
            Phase::Survey if self.field_cloud.is_some() && !self.fly_survey => {
                let why = format!(
                    "the map comes from the field's own cloud {}; the survey is flown only \
                     when asked for its report (fly_survey = true, --fly-survey)",
                    self.field_cloud
                        .as_ref()
                        .map_or(String::new(), |p| p.display().to_string())
                );
                info!(phase = phase.as_str(), "phase not run: {why}");
                self.mission.set_phase(phase, PhaseState::NotRun(why), 0.0);
                false
            }
            Phase::Survey => match self.start_survey(now_ms) {
                Ok(true) => {
                    self.mission.set_phase(phase, PhaseState::Running, 0.0);
                    true
                }
                Ok(false) => true,
                Err(state) => {
                    info!(phase = phase.as_str(), "phase not run: {state:?}");
                    self.mission.set_phase(phase, state, 0.0);
                    false
                }
            },
            Phase::MapBuild if self.map_density > 0.0 || self.field_cloud.is_some() => {
                if !self.map_build_running {
                    self.start_map_build();
                }
                true
            }
            Phase::MapBuild => {
                info!("phase map-build not run: {MAP_BUILD_SKIPPED}");
                self.mission
                    .set_phase(phase, PhaseState::NotRun(MAP_BUILD_SKIPPED.into()), 0.0);
                false
            }
            Phase::Allocation => {
                let state = self.run_allocation(now_ms);
                if state != PhaseState::Done {
                    info!(phase = phase.as_str(), "phase not run: {state:?}");
                }
                self.mission.set_phase(phase, state, 1.0);
                false
            }
            Phase::InField if self.field_tasks.is_empty() => {
                let why = "no passes were allocated".to_string();
                self.mission.set_phase(phase, PhaseState::NotRun(why), 0.0);
                false
            }
            Phase::InField => {
                info!(passes = self.field_tasks.len(), "in-field work starts");
                self.mission.set_phase(phase, PhaseState::Running, 0.0);
                true
            }
        }
    }

    /// Asks the shell for the map build on the cloud this mission has.
    fn start_map_build(&mut self) {
        self.map_build_running = true;
        let source = self.cloud_source();
        match &source {
            CloudSource::File(p) => {
                info!(cloud = %p.display(), "map build: the field's own cloud");
            }
            CloudSource::Simulated { footprints, .. } if footprints.is_empty() => {
                info!(
                    density = self.map_density,
                    "map build: simulated cloud of the whole parcel (no survey images)"
                );
            }
            CloudSource::Simulated { footprints, .. } => info!(
                density = self.map_density,
                images = footprints.len(),
                "map build: simulated cloud inside the survey's image footprints"
            ),
        }
        self.mission
            .set_phase(Phase::MapBuild, PhaseState::Running, 0.0);
        self.effects.push(Effect::BuildMap {
            scenario: self.scenario.clone(),
            source,
            plots: self.plot_dir.is_some(),
        });
    }

    pub(super) fn on_map_built(&mut self, result: Result<Box<BuiltMap>, String>, now_ms: u64) {
        self.map_build_running = false;
        match result {
            Ok(built) => {
                let built = *built;
                if let Some(dir) = &self.plot_dir
                    && !built.plots.is_empty()
                {
                    self.effects.push(Effect::WritePlots {
                        dir: dir.clone(),
                        plots: built.plots.clone(),
                    });
                }
                let mut map = built.map;
                map.version = self.maps.last().map_or(1, |m| m.map.version + 1);
                info!(rows = map.rows.len(), "map build done");
                for w in &built.warnings {
                    warn!("map build: {w}");
                    self.alert(now_ms, AlertLevel::Warning, None, format!("map build: {w}"));
                }
                self.publish_map(map);
                self.mission.set_notes(
                    Phase::MapBuild,
                    [("cloud_source".to_string(), built.cloud_source)]
                        .into_iter()
                        .collect(),
                );
                self.mission.set_figures(Phase::MapBuild, built.figures);
                self.mission
                    .set_phase(Phase::MapBuild, PhaseState::Done, 1.0);
            }
            Err(e) => {
                warn!("map build failed: {e}");
                self.mission
                    .set_phase(Phase::MapBuild, PhaseState::Failed(e), 0.0);
            }
        }
        self.tick(now_ms);
    }

    /// The survey phase: plan the grid for a fixed-wing agent's performance envelope (the fleet
    /// file's, else the one it advertises in its status) and give it the flight. `Ok(false)`:
    /// not yet, the aircraft's first status (with its envelope) is still to come.
    pub(super) fn start_survey(&mut self, now_ms: u64) -> Result<bool, PhaseState> {
        let Some((uav, _, status)) = self
            .book
            .online_agents()
            .into_iter()
            .find(|(_, k, _)| *k == VehicleKind::FixedWing)
        else {
            return Err(PhaseState::NotRun("no fixed-wing vehicle online".into()));
        };
        let envelope = self
            .envelopes
            .get(&uav)
            .copied()
            .or_else(|| status.and_then(|s| s.envelope));
        let Some(envelope) = envelope else {
            if now_ms.saturating_sub(self.mission.status().started_ms.unwrap_or(now_ms))
                < ENVELOPE_WAIT_MS
            {
                return Ok(false);
            }
            return Err(PhaseState::NotRun(format!(
                "{uav} advertised no performance envelope (turn radius, climb gradient) and the \
                 fleet file gives none"
            )));
        };
        let (task, figures, grid) =
            survey_task::survey_task(&self.scenario, &envelope).map_err(PhaseState::Failed)?;
        info!(agent = %uav, waypoints = grid.len(), "survey: grid planned, flight assigned");
        self.mission.set_survey_plan(grid);
        self.add_task(task.clone(), "survey grid".into());
        self.journal.push(Record::Survey {
            task: task.id.clone(),
            agent: uav.clone(),
            figures: figures.clone(),
        });
        self.give_route(&uav, std::slice::from_ref(&task.id));
        self.survey = Some(SurveyRun {
            task: task.id,
            agent: uav,
            figures,
        });
        self.phase_started_ms = now_ms;
        Ok(true)
    }

    pub(super) fn finish_survey(&mut self, now_ms: u64, failure: Option<String>) {
        let Some(run) = &self.survey else { return };
        let mut figures = run.figures.clone();
        if let Some(f) = self.vehicle_figures.get(&run.agent) {
            figures.extend(f.iter().map(|(k, v)| (k.clone(), *v)));
        }
        let spacing = figures.get("spacing_m").copied().unwrap_or(0.0);
        figures.extend(survey_task::capture_overlaps(
            &self.captures,
            spacing,
            &self.scenario.boundary,
        ));
        // the front overlap the plan was made for: say so when the flight did not hold it (a
        // tailwind raises the ground speed beyond the plan's at the camera's fixed rate)
        let target = survey_task::SURVEY_FRONT_OVERLAP_PCT;
        figures.insert("front_overlap_target_pct".into(), target);
        let short = figures
            .get("front_overlap_min_pct")
            .copied()
            .filter(|f| *f < target);
        figures.insert(
            "front_overlap_held".into(),
            f64::from(short.is_none() as u8),
        );
        let agent = run.agent.clone();
        self.mission.set_figures(Phase::Survey, figures);
        if let Some(front) = short {
            let text = format!(
                "survey: the front overlap fell to {front:.1} % (planned ≥ {target:.0} %): the \
                 ground speed rose above the plan's at the camera's trigger rate (tailwind?)"
            );
            warn!("{text}");
            self.alert(now_ms, AlertLevel::Warning, Some(&agent), text);
        }
        let Some(run) = &self.survey else { return };
        let failure = failure.or_else(|| {
            self.ledger
                .entry(&run.task)
                .filter(|e| e.state == vigna_wire::messages::TaskState::Failed)
                .map(|e| e.note.clone().unwrap_or_else(|| "the flight failed".into()))
        });
        match failure {
            None => {
                info!(captures = self.captures.len(), "survey done");
                self.mission.set_phase(Phase::Survey, PhaseState::Done, 1.0);
            }
            Some(why) => {
                warn!("survey failed: {why}");
                self.mission
                    .set_phase(Phase::Survey, PhaseState::Failed(why), 1.0);
            }
        }
    }

    /// The map build's cloud: the field's own file, else a simulated one sampled inside the
    /// footprints of the images of a survey that was flown (the whole parcel without one).
    pub(super) fn cloud_source(&self) -> CloudSource {
        if let Some(p) = &self.field_cloud {
            return CloudSource::File(p.clone());
        }
        let surveyed = self
            .mission
            .status()
            .phases
            .iter()
            .any(|r| r.phase == Phase::Survey && r.state == PhaseState::Done);
        CloudSource::Simulated {
            density_per_m2: self.map_density,
            footprints: if surveyed {
                self.captures.iter().map(|c| c.footprint).collect()
            } else {
                Vec::new()
            },
            seed: 1,
        }
    }

    /// Allocation: the map's passes shared out among the UGVs and quadrotors online.
    pub(super) fn run_allocation(&mut self, now_ms: u64) -> PhaseState {
        let Some(map) = self.maps.last() else {
            return PhaseState::NotRun("no map".into());
        };
        if map.map.rows.len() < 2 {
            return PhaseState::NotRun(format!(
                "the map (version {}) has no rows: {}",
                map.map.version,
                if self.map_density > 0.0 || self.field_cloud.is_some() {
                    "the map build found none"
                } else {
                    "the map build was skipped"
                }
            ));
        }
        let vehicles: Vec<passes::FieldVehicle> = self
            .book
            .online_agents()
            .into_iter()
            .filter(|(_, k, _)| matches!(k, VehicleKind::Ugv4ws | VehicleKind::Quadrotor))
            .map(|(id, kind, st)| passes::FieldVehicle {
                capabilities: self.capabilities_of(&id, kind),
                id,
                kind,
                position: st.map_or(self.scenario.spec.home, |s| {
                    [s.pose.enu.east, s.pose.enu.north]
                }),
                battery: st.map_or(1.0, |s| f64::from(s.battery)),
            })
            .collect();
        let lengths = ledger::pass_lengths(&map.map);
        match passes::allocate_passes(&map.map, &vehicles, &self.work_plan, 7) {
            Ok(alloc) => {
                let passes::Allocation {
                    tasks,
                    passes: pass_plans,
                    plan,
                    figures,
                    warnings,
                } = alloc;
                info!(
                    tasks = pass_plans.len(),
                    assigned = tasks.len(),
                    vehicles = vehicles.len(),
                    makespan_s = plan.makespan_s,
                    "allocation done"
                );
                for w in warnings {
                    warn!("{w}");
                    self.alert(now_ms, AlertLevel::Warning, None, w);
                }
                let mut notes = std::collections::BTreeMap::new();
                for p in &pass_plans {
                    let (k, v) = p.note();
                    notes.insert(k, v);
                    if let Some(reason) = p.unassignable {
                        let text = format!(
                            "{} unassignable ({} {}): {}",
                            p.task,
                            p.work,
                            passes::requirement_name(p.requirement),
                            passes::unassigned_reason_name(reason)
                        );
                        warn!("{text}");
                        self.alert(now_ms, AlertLevel::Warning, None, text);
                    }
                }
                self.mission.set_notes(Phase::Allocation, notes);
                for p in &pass_plans {
                    if let Some(reason) = p.unassignable {
                        self.set_unassignable(
                            std::slice::from_ref(&p.task),
                            Some(passes::unassigned_reason_name(reason)),
                        );
                    }
                }
                for t in &tasks {
                    let label = match &t.kind {
                        vigna_domain::TaskKind::Pass {
                            inter_row,
                            direction,
                            work,
                            ..
                        } => {
                            format!("inter-row {inter_row} {direction:?} ({work:?})").to_lowercase()
                        }
                        vigna_domain::TaskKind::Survey { .. } => "survey".into(),
                    };
                    self.add_task(t.clone(), label);
                }
                self.field_tasks = tasks.iter().map(|t| t.id.clone()).collect();
                self.journal
                    .push(Record::FieldTasks(self.field_tasks.clone()));
                self.ledger.set_pass_lengths(lengths);
                for v in &vehicles {
                    let route = passes::route_of(&plan, &v.id);
                    if !route.is_empty() {
                        self.give_route(&v.id, &route);
                    }
                }
                self.mission.set_figures(Phase::Allocation, figures);
                self.mission.set_tasks(self.ledger.counts());
                PhaseState::Done
            }
            Err(e) => PhaseState::Failed(e),
        }
    }
}
