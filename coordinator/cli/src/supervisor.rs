//! The process supervisor of `vigna demo`, `vigna bench` and the test harness: child processes
//! started with their output in a log file, told to exit with their parent, stopped with SIGTERM
//! then SIGKILL, and never left behind (dropping the group kills what is still running).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// One started process.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
    /// Its exit was handed out by [`ChildGroup::new_exits`].
    exit_reported: bool,
}

impl Proc {
    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    pub fn signal(&self, sig: Signal) -> nix::Result<()> {
        kill(self.pid(), sig)
    }

    /// `Some(status)` when the process has exited.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }
}

/// A set of child processes stopped together.
#[derive(Default)]
pub struct ChildGroup {
    pub procs: Vec<Proc>,
}

impl ChildGroup {
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts `program args`, its stdout and stderr in `log_dir/NAME.log`.
    pub fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        log_dir: &Path,
    ) -> std::io::Result<&mut Proc> {
        std::fs::create_dir_all(log_dir)?;
        let log = log_dir.join(format!("{name}.log"));
        let out = File::create(&log)?;
        let err = out.try_clone()?;
        let child = Command::new(program)
            .args(args)
            .env("VIGNA_PARENT_PID", std::process::id().to_string())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(|e| {
                std::io::Error::new(e.kind(), format!("cannot start {}: {e}", program.display()))
            })?;
        self.procs.push(Proc {
            name: name.to_owned(),
            child,
            log,
            exit_reported: false,
        });
        let last = self.procs.len() - 1;
        Ok(&mut self.procs[last])
    }

    /// Starts `name` again (after it exited or was killed), its earlier log kept as
    /// `NAME-N.log`.
    pub fn respawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[String],
        log_dir: &Path,
    ) -> std::io::Result<&mut Proc> {
        let log = log_dir.join(format!("{name}.log"));
        for n in 1.. {
            let kept = log_dir.join(format!("{name}-{n}.log"));
            if !kept.exists() {
                let _ = std::fs::rename(&log, kept);
                break;
            }
        }
        self.spawn(name, program, args, log_dir)
    }

    /// The processes that exited since the last call, each exit once, with its status.
    pub fn new_exits(&mut self) -> Vec<(String, ExitStatus)> {
        let mut out = vec![];
        for p in &mut self.procs {
            if !p.exit_reported
                && let Some(status) = p.exited()
            {
                p.exit_reported = true;
                out.push((p.name.clone(), status));
            }
        }
        out
    }

    /// The process last started under `name`.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut Proc> {
        self.procs.iter_mut().rev().find(|p| p.name == name)
    }

    /// The first process that exited, with its status.
    pub fn first_exited(&mut self) -> Option<(String, ExitStatus)> {
        self.procs
            .iter_mut()
            .find_map(|p| p.exited().map(|s| (p.name.clone(), s)))
    }

    /// SIGTERM to every process still running, then SIGKILL after `grace`. Returns the names of
    /// those that had to be killed.
    pub fn stop_all(&mut self, grace: Duration) -> Vec<String> {
        for p in &mut self.procs {
            if p.exited().is_none() {
                let _ = p.signal(Signal::SIGTERM);
            }
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline && self.procs.iter_mut().any(|p| p.exited().is_none()) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut killed = vec![];
        for p in &mut self.procs {
            if p.exited().is_none() {
                let _ = p.child.kill();
                let _ = p.child.wait();
                killed.push(p.name.clone());
            }
        }
        killed
    }
}

impl Drop for ChildGroup {
    fn drop(&mut self) {
        for p in &mut self.procs {
            if p.exited().is_none() {
                let _ = p.child.kill();
                let _ = p.child.wait();
            }
        }
    }
}

/// A free TCP port on 127.0.0.1: bound then released, and never one this process handed out
/// before. The kernel may give the same ephemeral port to two binds in a row once the first is
/// released, so two callers asking back to back (a zenoh port and a dashboard port) could collide.
pub fn free_port() -> std::io::Result<u16> {
    use std::collections::HashSet;
    use std::sync::Mutex;
    static HANDED_OUT: Mutex<Option<HashSet<u16>>> = Mutex::new(None);
    let mut handed_out = HANDED_OUT.lock().unwrap_or_else(|e| e.into_inner());
    let handed_out = handed_out.get_or_insert_with(HashSet::new);
    for _ in 0..64 {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        if handed_out.insert(port) {
            return Ok(port);
        }
    }
    Err(std::io::Error::other(
        "no fresh free port on 127.0.0.1 after 64 tries",
    ))
}

/// The running executable. `vigna demo`, `vigna bench` and the test harness start the
/// coordinator as `EXE coordinator ...` and each agent as `EXE agent ...`, so the one binary the
/// user built (`cargo run --release -- demo`) is all they need.
pub fn vigna_exe() -> std::io::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    if exe.is_file() {
        Ok(exe)
    } else {
        Err(std::io::Error::other(format!(
            "{} is gone (rebuilt or removed while running?)",
            exe.display()
        )))
    }
}
