//! The demo's watch over the running mission: the status followed until the mission ends, the
//! processes that exit reported (and started again when asked), the faults injected on their
//! schedule, and the progress line.

use std::time::{Duration, Instant};

use vigna_net::get_one;
use vigna_wire::FleetKeys;
use vigna_wire::messages::FleetStatus;

use super::processes::DemoProcesses;
use super::{COORDINATOR_RESTARTS_MAX, DemoArgs, elapsed, elapsed_s, faults, progress_line};

/// A process exit the demo saw, for `report.json` → `faults.process_exits`.
pub(super) struct ProcessExit {
    pub process: String,
    pub at_s: f64,
    pub status: String,
    /// Killed by a `--fault`.
    pub injected: bool,
    pub restarted_s: Option<f64>,
}

/// What the demo saw while the mission ran.
pub(super) struct Watch {
    t0: Instant,
    timeout_s: u64,
    restart_agents: bool,
    restart_delay_s: f64,
    vehicles: usize,
    last_line: String,
    /// When every agent was first online, s since the demo started.
    pub all_online_s: Option<f64>,
    /// When every agent first held the current map: its version and the time.
    pub all_mapped_s: Option<(u64, f64)>,
    pub exits: Vec<ProcessExit>,
    /// Processes to start again, with when.
    restarts_due: Vec<(f64, String)>,
    coordinator_answered: bool,
    coordinator_restarts: u32,
}

impl Watch {
    pub fn new(t0: Instant, args: &DemoArgs, vehicles: usize) -> Self {
        Self {
            t0,
            timeout_s: args.timeout_s,
            restart_agents: args.restart_agents,
            restart_delay_s: args.restart_delay_s,
            vehicles,
            last_line: String::new(),
            all_online_s: None,
            all_mapped_s: None,
            exits: vec![],
            restarts_due: vec![],
            coordinator_answered: false,
            coordinator_restarts: 0,
        }
    }

    /// Follows the mission until it finished, every agent still there holds the map and every
    /// fault injected has run its course; an error when the coordinator is gone for good or the
    /// time is up. Ctrl-C stops every process and exits.
    pub async fn until_the_end(
        &mut self,
        session: &zenoh::Session,
        keys: &FleetKeys,
        procs: &mut DemoProcesses,
        injector: &mut faults::Injector,
        coord_args: &[String],
    ) -> anyhow::Result<FleetStatus> {
        let events_sub = if injector.wants_events() {
            Some(
                session
                    .declare_subscriber(keys.every_agent(vigna_wire::AgentKey::Events))
                    .await
                    .map_err(|e| anyhow::anyhow!("{e}"))?,
            )
        } else {
            None
        };
        let key = keys.status();
        let deadline = Instant::now() + Duration::from_secs(self.timeout_s);
        let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
        loop {
            let t = elapsed_s(self.t0);
            self.note_exits(t, procs, injector)?;
            self.start_again_what_is_due(t, procs, coord_args);
            if Instant::now() > deadline {
                anyhow::bail!("the mission did not finish within {} s", self.timeout_s);
            }
            let status = get_one::<FleetStatus>(session, &key, Duration::from_secs(1))
                .await
                .map_err(|e| anyhow::anyhow!("bad status reply: {e}"))?;
            self.coordinator_answered |= status.is_some();
            for line in injector.step(t, status.as_ref(), procs, session).await {
                println!("{} {line}", elapsed(self.t0));
            }
            if let Some(sub) = &events_sub {
                while let Ok(Some(sample)) = sub.try_recv() {
                    if let Some((agent, _)) = keys.parse_agent_key(sample.key_expr().as_str()) {
                        injector.saw_event(agent, sample.payload().to_bytes().to_vec());
                    }
                }
            }
            let Some(status) = status else {
                self.say(format!("waiting for the coordinator to answer on {key}"));
                tokio::time::sleep(Duration::from_millis(200)).await;
                continue;
            };
            let (online, mapped) = self.observe(&status);
            let faults_quiet = injector.runs.iter().all(|r| {
                r.injected_s.is_none() || r.spec.duration_s.is_none() || r.ended_s.is_some()
            });
            if status.mission.finished && mapped == online && faults_quiet {
                return Ok(status);
            }
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_millis(250)) => {}
                _ = &mut ctrl_c => {
                    println!("{} interrupted: stopping every process", elapsed(self.t0));
                    let _ = session.close().await;
                    procs.stop_all(Duration::from_secs(5));
                    std::process::exit(130);
                }
            }
        }
    }

    /// Prints a progress line when it differs from the last one.
    fn say(&mut self, line: String) {
        if line != self.last_line {
            println!("{} {line}", elapsed(self.t0));
            self.last_line = line;
        }
    }

    /// Records the processes that exited since the last look, says so, and schedules their
    /// restart: the coordinator at once (at most [`COORDINATOR_RESTARTS_MAX`] times, and only
    /// once it has answered), an agent after the delay with `--restart-agents`. A process a
    /// fault killed is the injector's to start again.
    fn note_exits(
        &mut self,
        t: f64,
        procs: &mut DemoProcesses,
        injector: &faults::Injector,
    ) -> anyhow::Result<()> {
        for (name, status) in procs.new_exits() {
            let injected = injector.killed(&name)
                && !self.exits.iter().any(|e| e.process == name && e.injected);
            if !injected {
                println!(
                    "{} {name} exited ({status}){}; see {}",
                    elapsed(self.t0),
                    if name == "coordinator" {
                        ""
                    } else {
                        ": the coordinator hands its work on"
                    },
                    procs.log(&name).display()
                );
            }
            self.exits.push(ProcessExit {
                process: name.clone(),
                at_s: t,
                status: status.to_string(),
                injected,
                restarted_s: None,
            });
            if name == "coordinator" {
                if injected {
                    continue; // the injector starts it again
                }
                if !self.coordinator_answered
                    || self.coordinator_restarts >= COORDINATOR_RESTARTS_MAX
                {
                    anyhow::bail!(
                        "the coordinator exited ({status}){}; see {}",
                        if self.coordinator_answered {
                            format!(", {COORDINATOR_RESTARTS_MAX} times")
                        } else {
                            " before it answered".into()
                        },
                        procs.log("coordinator").display()
                    );
                }
                self.coordinator_restarts += 1;
                self.restarts_due.push((t, name));
            } else if self.restart_agents {
                self.restarts_due.push((t + self.restart_delay_s, name));
            }
        }
        Ok(())
    }

    /// Starts again the processes whose restart is due.
    fn start_again_what_is_due(
        &mut self,
        t: f64,
        procs: &mut DemoProcesses,
        coord_args: &[String],
    ) {
        let (due, later): (Vec<_>, Vec<_>) =
            self.restarts_due.drain(..).partition(|(at, _)| *at <= t);
        self.restarts_due = later;
        for (_, name) in due {
            let result = if name == "coordinator" {
                procs.respawn(&name, coord_args.to_vec())
            } else {
                procs.restart(&name)
            };
            match result {
                Ok(()) => {
                    println!(
                        "{} {name} started again{}",
                        elapsed(self.t0),
                        if name == "coordinator" {
                            " on its ledger"
                        } else {
                            ""
                        }
                    );
                    if let Some(e) = self
                        .exits
                        .iter_mut()
                        .rev()
                        .find(|e| e.process == name && e.restarted_s.is_none())
                    {
                        e.restarted_s = Some(t);
                    }
                }
                Err(e) => println!(
                    "{} {name} could not be started again: {e}",
                    elapsed(self.t0)
                ),
            }
        }
    }

    /// Counts the agents online and those holding the current map, keeps when all first were,
    /// and prints the progress line; returns (online, holding the map).
    fn observe(&mut self, status: &FleetStatus) -> (usize, usize) {
        let n = self.vehicles;
        let online = status.agents.iter().filter(|a| a.online).count();
        let mapped = status
            .agents
            .iter()
            .filter(|a| {
                a.online
                    && a.last_status.as_ref().is_some_and(|s| {
                        s.map_version.is_some() && s.map_version == status.mission.map_version
                    })
            })
            .count();
        if online == n && self.all_online_s.is_none() {
            self.all_online_s = Some(self.t0.elapsed().as_secs_f64());
        }
        // Time until every agent holds the *current* map version (reset when a new one is
        // announced).
        if self
            .all_mapped_s
            .is_some_and(|(v, _)| Some(v) != status.mission.map_version)
        {
            self.all_mapped_s = None;
        }
        if mapped == n && self.all_mapped_s.is_none() {
            self.all_mapped_s = status
                .mission
                .map_version
                .map(|v| (v, self.t0.elapsed().as_secs_f64()));
        }
        self.say(progress_line(status, n, online, mapped));
        (online, mapped)
    }
}
