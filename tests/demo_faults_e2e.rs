//! `vigna demo` as a fault-tolerance demo, against the real binary: an agent killed by hand in
//! the middle of the in-field work does not stop it (it finishes with exit 0 and reports the
//! loss), and `--fault` injects each of the fault suite's faults on a schedule, with its
//! detection and recovery in `report.json` and the ledger check at the end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod harness;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use harness::{VIGNA, agent};
use serde_json::Value;

/// The default fleet, a light map build and a quicker clock: the same phases in about a minute.
fn fleet_file(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("fleet.toml");
    std::fs::write(
        &path,
        harness::fleet_toml_with_map("demo", &harness::DEFAULT_FLEET, 2000, 60.0),
    )
    .unwrap();
    path
}

fn start_demo(dir: &Path, port: u16, extra: &[&str]) -> std::process::Child {
    let fleet = fleet_file(dir);
    Command::new(VIGNA)
        .args([
            "demo",
            "--http",
            "off",
            "--timeout-s",
            "600",
            "--time-scale",
            "15",
        ])
        .args(["--out", &dir.join("out").display().to_string()])
        .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
        .args(["--fleet-file", &fleet.display().to_string()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for the demo to exit (killing it past `limit`); its exit success and output.
fn finish(mut demo: std::process::Child, limit: Duration) -> (bool, String) {
    let t0 = Instant::now();
    loop {
        if let Some(status) = demo.try_wait().unwrap() {
            let out = demo.wait_with_output().unwrap();
            let text = format!(
                "{}\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            return (status.success(), text);
        }
        if t0.elapsed() > limit {
            let _ = demo.kill();
            let out = demo.wait_with_output().unwrap();
            panic!(
                "the demo did not finish within {limit:?}:\n{}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn status(port: u16) -> Option<Value> {
    let out = harness::run_with_timeout(
        Command::new(VIGNA).args([
            "status",
            "--json",
            "--fleet",
            "demo",
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
            "--timeout-ms",
            "1000",
        ]),
        Duration::from_secs(10),
    );
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).ok())
        .flatten()
}

/// The pid of the demo's agent `id`, found by its command line (`vigna agent ... --id ID` with
/// this demo's output folder in it), as a user would find it with `ps`.
fn agent_pid(out_dir: &Path, id: &str) -> Option<i32> {
    let marker = out_dir.display().to_string();
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let is_it = args.get(1).is_some_and(|a| a == "agent")
            && args.windows(2).any(|w| w[0] == "--id" && w[1] == id)
            && args.iter().any(|a| a.contains(&marker));
        if is_it {
            return Some(pid);
        }
    }
    None
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("out/report.json")).unwrap()).unwrap()
}

#[test]
fn an_agent_killed_by_hand_does_not_stop_the_demo() {
    let dir = tempfile::tempdir().unwrap();
    let port = vigna_cli::supervisor::free_port().unwrap();
    let demo = start_demo(dir.path(), port, &[]);
    let t0 = Instant::now();
    let killed = loop {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "ugv-1 never worked on a pass"
        );
        let working = status(port).is_some_and(|s| {
            s["mission"]["phase"] == "in-field"
                && agent(&s, "ugv-1").is_some_and(|a| a["last_status"]["state"] == "working")
        });
        if working && let Some(pid) = agent_pid(&dir.path().join("out"), "ugv-1") {
            nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGKILL,
            )
            .unwrap();
            break pid;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let (ok, out) = finish(demo, Duration::from_secs(400));
    assert!(
        ok,
        "the demo failed after ugv-1 (pid {killed}) was killed:\n{out}"
    );
    assert!(out.contains("ugv-1 exited"), "{out}");
    assert!(out.contains("ledger check: 15 of 15 passes done"), "{out}");
    let r = report(dir.path());
    let f = &r["faults"];
    assert!(f["vehicles_lost"].as_f64() >= Some(1.0), "{f}");
    let exits = f["process_exits"].as_array().unwrap();
    assert!(
        exits
            .iter()
            .any(|e| e["process"] == "ugv-1" && e["injected"] == false),
        "{f}"
    );
    assert_eq!(f["ledger_check"]["holds"], true, "{f}");
    assert_eq!(r["in_field"]["state"], "done");
}

#[test]
fn the_fault_suite_s_faults_injected_on_a_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let port = vigna_cli::supervisor::free_port().unwrap();
    let faults = [
        "garbage:ugv-2@in-field+1s",
        "stop:quad-1@in-field+2s,for=5s",
        "kill:ugv-1@in-field+9s",
        "cut-link@in-field+13s,for=6s",
        "kill:coordinator@in-field+24s,for=3s",
    ];
    let mut args = vec!["--restart-agents", "--restart-delay-s", "2"];
    for f in &faults {
        args.extend(["--fault", f]);
    }
    let demo = start_demo(dir.path(), port, &args);
    let (ok, out) = finish(demo, Duration::from_secs(500));
    assert!(ok, "{out}");
    let r = report(dir.path());
    let f = &r["faults"];
    let injected = f["injected"].as_array().unwrap();
    assert_eq!(injected.len(), faults.len(), "{f}");
    for (spec, run) in faults.iter().zip(injected) {
        assert_eq!(run["fault"], *spec);
        // each one injected, seen by the fleet and got over
        for k in ["injected_s", "detected_s", "recovered_s"] {
            assert!(run[k].is_number(), "{spec}: no {k}: {run}\n{out}");
        }
    }
    let by = |spec: &str| {
        injected
            .iter()
            .find(|r| r["fault"] == spec)
            .unwrap_or_else(|| panic!("{spec}"))
    };
    // a frozen agent is seen within its 2 s lease and a bit of polling
    assert!(by(faults[1])["detection_ms"].as_f64() < Some(6000.0), "{f}");
    // the killed agent was started again (--restart-agents) and rejoined
    assert!(f["vehicles_rejoined"].as_f64() >= Some(1.0), "{f}");
    assert_eq!(f["restarts"]["ugv-1"], 1, "{f}");
    assert_eq!(f["coordinator_restarts"].as_f64(), Some(1.0), "{f}");
    // the garbage was refused by the coordinator that took it (the one killed later: its
    // refused-payload counters went with it, so the detection is the demo's record)
    assert!(
        by(faults[0])["note"]
            .as_str()
            .is_some_and(|n| n.contains("8 malformed or forged")),
        "{f}"
    );
    assert_eq!(f["ledger_check"]["holds"], true, "{f}\n{out}");
    // a frozen or cut-off vehicle goes on with the sortie in hand while its work is handed on:
    // such a pass is worked twice, counted and said, but not a double assignment
    let again = f["ledger_check"]["worked_again_after_handover"]
        .as_u64()
        .unwrap();
    let once = f["ledger_check"]["worked_once"].as_u64().unwrap();
    assert_eq!(once + again, 15, "{f}");
    assert_eq!(r["in_field"]["state"], "done", "{}", r["in_field"]);
}
