//! The demo's processes: each started through the running executable with the arguments it is
//! started again with, signalled by name, and its exit reported once.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitStatus;
use std::time::Duration;

use nix::sys::signal::Signal;

use crate::supervisor::ChildGroup;

pub struct DemoProcesses {
    exe: PathBuf,
    logs: PathBuf,
    group: ChildGroup,
    /// The arguments each process was last started with.
    launch: BTreeMap<String, Vec<String>>,
    /// How often each was started again.
    pub restarts: BTreeMap<String, u32>,
}

impl DemoProcesses {
    pub fn new(exe: PathBuf, logs: PathBuf) -> Self {
        DemoProcesses {
            exe,
            logs,
            group: ChildGroup::new(),
            launch: BTreeMap::new(),
            restarts: BTreeMap::new(),
        }
    }

    pub fn log(&self, name: &str) -> PathBuf {
        self.logs.join(format!("{name}.log"))
    }

    /// Starts `name` as `EXE args...`.
    pub fn start(&mut self, name: &str, args: Vec<String>) -> anyhow::Result<()> {
        self.group
            .spawn(name, &self.exe, &args, &self.logs)
            .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        self.launch.insert(name.to_owned(), args);
        Ok(())
    }

    /// Starts `name` again with `args` (its earlier log kept as `NAME-N.log`).
    pub fn respawn(&mut self, name: &str, args: Vec<String>) -> Result<(), String> {
        self.group
            .respawn(name, &self.exe, &args, &self.logs)
            .map_err(|e| format!("{name}: {e}"))?;
        *self.restarts.entry(name.to_owned()).or_default() += 1;
        self.launch.insert(name.to_owned(), args);
        Ok(())
    }

    /// Starts `name` again as it was last started.
    pub fn restart(&mut self, name: &str) -> Result<(), String> {
        let args = self
            .launch
            .get(name)
            .cloned()
            .ok_or_else(|| format!("{name} was never started"))?;
        self.respawn(name, args)
    }

    /// Sends `sig` to the running process `name`.
    pub fn signal(&mut self, name: &str, sig: Signal) -> Result<(), String> {
        let p = self
            .group
            .get_mut(name)
            .ok_or_else(|| format!("no process {name} in this demo"))?;
        if p.exited().is_some() {
            return Err(format!("{name} is not running"));
        }
        p.signal(sig).map_err(|e| format!("{name}: {e}"))
    }

    /// Processes that exited since the last call, each once.
    pub fn new_exits(&mut self) -> Vec<(String, ExitStatus)> {
        self.group.new_exits()
    }

    /// Stops every process; the names of those that had to be killed.
    pub fn stop_all(&mut self, grace: Duration) -> Vec<String> {
        // a frozen process cannot act on SIGTERM
        for name in self.launch.keys().cloned().collect::<Vec<_>>() {
            let _ = self.signal(&name, Signal::SIGCONT);
        }
        self.group.stop_all(grace)
    }
}
