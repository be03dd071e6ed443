//! The secure deployment profile (deploy/secure/) against real processes: a coordinator that
//! listens on mutual TLS only with its access-control list, agents with their certificates, and
//! `vigna status` as an observer.
//!
//! Who may do what is checked through a *witness*: a zenoh client holding the coordinator's
//! certificate, which the access list lets read every key of the fleet. An attempt is made, then
//! a fence (a query from the attacker, then one from the witness: the router handles each link
//! in order, and the witness's reply is queued behind anything the attempt would have sent it),
//! and only then is the witness's log read. The same attempts with the access list switched off
//! must reach the witness, so the test can tell a refusal from a message that never left.
//!
//! openssl must be on PATH (deploy/secure/make-certs.sh uses it): without it these tests fail
//! and say so.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may panic on setup failures

mod harness;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use harness::{AGENT, VIGNA, agent, fleet_toml, fresh, run_with_timeout};
use serde_json::Value;
use vigna_cli::supervisor::{ChildGroup, free_port};
use vigna_net::{SessionSpec, build_config};
use vigna_wire::messages::FleetStatus;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, QueryTarget};

const MAKE_CERTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/secure/make-certs.sh");
const FLEET: &str = "test";
const LEASE_MS: u64 = 2000;

/// The TLS tests start several processes each; run at once on two cores their handshakes,
/// queries and leases starve (a 5 s status query went unanswered, a lease lapsed), so they take
/// turns.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn require_openssl() {
    let found = Command::new("openssl")
        .arg("version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "openssl was not found on PATH: the secure-profile tests make their certificates with \
         deploy/secure/make-certs.sh, which needs it (Debian/Ubuntu: apt-get install openssl)"
    );
}

/// Runs make-certs.sh into `dir` for `ids`.
fn make_certs(dir: &Path, ids: &[&str]) {
    require_openssl();
    let out = run_with_timeout(
        Command::new("sh")
            .arg(MAKE_CERTS)
            .args(["--fleet", FLEET])
            .arg(dir)
            .args(ids),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "make-certs.sh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A secure coordinator (and optionally some of its agents) on a free loopback port.
struct Secure {
    group: ChildGroup,
    dir: tempfile::TempDir,
    certs: PathBuf,
    /// `tls/127.0.0.1:PORT`
    endpoint: String,
    port: u16,
}

impl Secure {
    /// Makes the certificates for `vehicles`, starts the coordinator with the secure profile
    /// (and `extra` settings) and waits until an observer can read its status.
    fn coordinator(vehicles: &[(&str, &str)], extra: &[&str]) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let certs = dir.path().join("certs");
        let ids: Vec<&str> = vehicles.iter().map(|(id, _)| *id).collect();
        make_certs(&certs, &ids);
        let fleet_file = dir.path().join("fleet.toml");
        std::fs::write(&fleet_file, fleet_toml(FLEET, vehicles, LEASE_MS)).expect("fleet file");
        let mut s = Secure {
            group: ChildGroup::new(),
            dir,
            certs,
            endpoint: String::new(),
            port: 0,
        };
        // A port found free may be taken before the coordinator binds it: then it exits at once
        // with "address in use", and it is started again on another.
        for attempt in 1..=3 {
            s.port = free_port().expect("free port");
            s.endpoint = format!("tls/127.0.0.1:{}", s.port);
            let mut args: Vec<String> = vec![
                "coordinator".into(),
                "--zenoh-config".into(),
                s.certs.join("coordinator.json5").display().to_string(),
                "--listen".into(),
                s.endpoint.clone(),
                "--fleet-file".into(),
                fleet_file.display().to_string(),
                "--http".into(),
                "off".into(),
                "--ledger".into(),
                s.dir.path().join("ledger.redb").display().to_string(),
                "--new-mission".into(),
            ];
            for e in extra {
                args.extend(["--zenoh-set".into(), e.to_string()]);
            }
            let logs = s.logs();
            s.group
                .spawn("coordinator", Path::new(VIGNA), &args, &logs)
                .expect("start coordinator");
            match s.wait_for_coordinator(Duration::from_secs(20)) {
                Ok(()) => return s,
                Err(log) if attempt < 3 && log.contains("Address already in use") => continue,
                Err(log) => panic!("the secure coordinator did not come up:\n{log}"),
            }
        }
        unreachable!("the loop returns or panics")
    }

    fn wait_for_coordinator(&mut self, limit: Duration) -> Result<(), String> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if self.status().is_some() {
                return Ok(());
            }
            let proc = self.group.get_mut("coordinator").expect("started");
            if proc.exited().is_some() {
                return Err(std::fs::read_to_string(self.logs().join("coordinator.log"))
                    .unwrap_or_default());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(self.log_tails())
    }

    fn logs(&self) -> PathBuf {
        self.dir.path().join("logs")
    }

    fn config(&self, name: &str) -> PathBuf {
        self.certs.join(format!("{name}.json5"))
    }

    fn start_agent(&mut self, id: &str, kind: &str, slot: usize) {
        let args: Vec<String> = [
            "--kind",
            kind,
            "--id",
            id,
            "--fleet",
            FLEET,
            "--connect",
            &self.endpoint,
            "--rate",
            "5",
            "--lease-ms",
            &LEASE_MS.to_string(),
            "--cache-dir",
            &self.dir.path().join("cache").display().to_string(),
            "--slot",
            &slot.to_string(),
            "--zenoh-config",
            &self.config(&format!("agent-{id}")).display().to_string(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let logs = self.logs();
        self.group
            .spawn(id, Path::new(AGENT), &args, &logs)
            .expect("start agent");
    }

    /// `vigna status --json` with the observer's profile; `None` when it fails.
    fn status(&self) -> Option<Value> {
        let out = run_with_timeout(
            Command::new(VIGNA).args([
                "status",
                "--json",
                "--zenoh-config",
                &self.config("observer").display().to_string(),
                "--connect",
                &self.endpoint,
                "--fleet",
                FLEET,
                "--timeout-ms",
                "1000",
            ]),
            Duration::from_secs(10),
        );
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    fn wait_until(&self, what: &str, limit: Duration, pred: impl Fn(&Value) -> bool) -> Value {
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < limit {
            if let Some(s) = self.status() {
                if pred(&s) {
                    return s;
                }
                last = Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "timed out after {limit:?} waiting until {what}; last status: {last:#?}\n{}",
            self.log_tails()
        );
    }

    fn log_tails(&self) -> String {
        let mut out = String::new();
        for e in std::fs::read_dir(self.logs())
            .into_iter()
            .flatten()
            .flatten()
        {
            let text = std::fs::read_to_string(e.path()).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            out.push_str(&format!("--- {}\n", e.path().display()));
            for l in tail.iter().rev() {
                out.push_str(l);
                out.push('\n');
            }
        }
        out
    }

    /// Opens a zenoh session from one of the profile's configs, connected to this coordinator,
    /// with `patches` applied (KEY=JSON5).
    fn open(
        &self,
        config: &Path,
        endpoint: &str,
        patches: &[&str],
    ) -> zenoh::Result<zenoh::Session> {
        let mut patches: Vec<String> = patches.iter().map(|p| p.to_string()).collect();
        // The agents' profile retries forever; a test's session gives up after 3 s.
        patches.push("connect/timeout_ms={ client: 3000 }".into());
        let spec = SessionSpec {
            config_file: Some(config.to_path_buf()),
            connect: vec![endpoint.to_owned()],
            patches,
            ..Default::default()
        };
        zenoh::open(build_config("", &spec).expect("config")).wait()
    }

    /// A client with the coordinator's certificate: it may read every key of the fleet.
    fn witness(&self) -> Witness {
        let session = self
            .open(
                &self.config("coordinator"),
                &self.endpoint,
                &[
                    r#"mode="client""#,
                    "listen/endpoints=[]",
                    "access_control/enabled=false",
                ],
            )
            .expect("the witness connects with the coordinator's certificate");
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = seen.clone();
        session
            .declare_subscriber(format!("vigna/{FLEET}/**"))
            .callback(move |s| {
                log.lock()
                    .unwrap()
                    .push((s.key_expr().to_string(), s.payload().to_bytes().to_vec()));
            })
            .background()
            .wait()
            .expect("witness subscriber");
        let tokens = Arc::new(Mutex::new(Vec::new()));
        let log = tokens.clone();
        session
            .liveliness()
            .declare_subscriber(format!("vigna/{FLEET}/**"))
            .callback(move |s| log.lock().unwrap().push(s.key_expr().to_string()))
            .background()
            .wait()
            .expect("witness liveliness subscriber");
        let w = Witness {
            session,
            seen,
            tokens,
        };
        // the subscriptions are in place once a later query of the same link is answered
        w.fence();
        w
    }
}

/// Every (key, payload) a witness subscription received.
type Seen = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

struct Witness {
    session: zenoh::Session,
    seen: Seen,
    tokens: Arc<Mutex<Vec<String>>>,
}

impl Witness {
    fn fence(&self) {
        let status = format!("vigna/{FLEET}/status");
        assert!(
            !replies(&self.session, &status).is_empty(),
            "the witness got no reply on {status}"
        );
    }

    fn saw_payload(&self, payload: &[u8]) -> Vec<String> {
        self.seen
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, p)| p == payload)
            .map(|(k, _)| k.clone())
            .collect()
    }

    fn saw_token(&self, key: &str) -> bool {
        self.tokens.lock().unwrap().iter().any(|k| k == key)
    }
}

/// Every reply to a `get` on `selector`, from every queryable, within 5 s.
fn replies(session: &zenoh::Session, selector: &str) -> Vec<Vec<u8>> {
    let rx = session
        .get(selector)
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("get");
    let mut out = vec![];
    while let Ok(reply) = rx.recv() {
        if let Ok(sample) = reply.result() {
            out.push(sample.payload().to_bytes().to_vec());
        }
    }
    out
}

/// The fleet status, decoded, as `session` sees it.
fn fleet_status(session: &zenoh::Session) -> FleetStatus {
    let r = replies(session, &format!("vigna/{FLEET}/status"));
    vigna_wire::decode(r.first().expect("a status reply")).expect("decodes")
}

/// What an attacker tries: forged puts (key, payload), a liveliness token on someone else's
/// key, and a queryable answering for the map.
struct Attack {
    puts: Vec<(String, Vec<u8>)>,
    token: String,
    served: String,
    forged_reply: Vec<u8>,
}

impl Attack {
    /// Makes every attempt on `actor`'s session, then fences: `fence_key` is one the actor may
    /// query, so that once its reply is back the router has handled every attempt before it.
    fn run(
        &self,
        actor: &zenoh::Session,
        fence_key: &str,
    ) -> (
        zenoh::liveliness::LivelinessToken,
        zenoh::query::Queryable<()>,
    ) {
        for (key, payload) in &self.puts {
            actor
                .put(key, payload.clone())
                .congestion_control(CongestionControl::Block)
                .wait()
                .expect("the put leaves the session");
        }
        let token = actor
            .liveliness()
            .declare_token(&self.token)
            .wait()
            .expect("token declared locally");
        let (key, reply) = (self.served.clone(), self.forged_reply.clone());
        let queryable = actor
            .declare_queryable(&self.served)
            .callback(move |q| {
                let _ = q.reply(&key, reply.clone()).wait();
            })
            .wait()
            .expect("queryable declared locally");
        assert!(
            !replies(actor, fence_key).is_empty(),
            "the actor got no reply on {fence_key}"
        );
        (token, queryable)
    }
}

/// The map as served to `session` (every reply on map/latest).
fn map_replies(session: &zenoh::Session) -> Vec<Vec<u8>> {
    replies(session, &format!("vigna/{FLEET}/map/latest"))
}

fn forged(tag: &str) -> Vec<u8> {
    format!("forged {tag} {}", std::process::id()).into_bytes()
}

/// Agent ugv-1 (running, and a second session with its certificate) attacks ugv-2's keys, the
/// map, the mission and the task keys. Returns what the witness and the coordinator saw.
struct AgentAttackOutcome {
    reached_witness: Vec<String>,
    b_token_seen: bool,
    forged_map_served: bool,
    before: Value,
    after: Value,
}

fn agent_attack(acl: bool) -> AgentAttackOutcome {
    let vehicles = [("ugv-1", "ugv4ws"), ("ugv-2", "ugv4ws")];
    let extra: &[&str] = if acl {
        &[]
    } else {
        &["access_control/enabled=false"]
    };
    let mut h = Secure::coordinator(&vehicles, extra);
    h.start_agent("ugv-1", "ugv4ws", 0);
    let before = h.wait_until(
        "ugv-1 online with a fresh status over mutual TLS",
        Duration::from_secs(20),
        |s| agent(s, "ugv-1").is_some_and(|a| a["online"] == true && fresh(a, 1500)),
    );
    let witness = h.witness();
    let attacker = h
        .open(&h.config("agent-ugv-1"), &h.endpoint, &[])
        .expect("ugv-1's certificate is accepted");
    // a status for ugv-2 the coordinator would take: ugv-1's own, renamed
    let mut status = fleet_status(&witness.session)
        .agents
        .into_iter()
        .find(|a| a.agent.as_str() == "ugv-1")
        .and_then(|a| a.last_status)
        .expect("ugv-1 has a status");
    status.agent = vigna_domain::AgentId::new("ugv-2").unwrap();
    let b_status = vigna_wire::encode(&status).unwrap();
    let k = |rest: &str| format!("vigna/{FLEET}/{rest}");
    let attack = Attack {
        puts: vec![
            (k("agent/ugv-2/status"), b_status),
            (k("agent/ugv-2/events"), forged("ugv-2 event")),
            (k("agent/ugv-2/task"), forged("ugv-2 task")),
            (k("agent/ugv-1/task"), forged("ugv-1 own task")),
            (k("agent/ugv-1/*"), forged("ugv-1 wildcard")),
            (k("map/latest"), forged("map latest")),
            (k("map/1"), forged("map 1")),
            (k("mission"), forged("mission")),
            (k("status"), forged("status")),
        ],
        token: k("agent/ugv-2/alive"),
        served: k("map/latest"),
        forged_reply: forged("map reply"),
    };
    let map_before = map_replies(&witness.session);
    let _held = attack.run(&attacker, &k("mission"));
    witness.fence();
    let reached_witness = attack
        .puts
        .iter()
        .filter(|(_, p)| !witness.saw_payload(p).is_empty())
        .map(|(key, _)| key.clone())
        .collect();
    let map_after = map_replies(&witness.session);
    let forged_map_served = map_after.contains(&attack.forged_reply);
    if acl {
        assert!(map_before == map_after, "the map as served changed");
    }
    let after = h
        .status()
        .expect("the observer reads the status after the attack");
    AgentAttackOutcome {
        reached_witness,
        b_token_seen: witness.saw_token(&attack.token),
        forged_map_served,
        before,
        after,
    }
}

#[test]
fn an_agent_cannot_write_another_agent_s_keys_nor_the_map_mission_or_tasks() {
    let _turn = one_at_a_time();
    let o = agent_attack(true);
    assert!(
        o.reached_witness.is_empty(),
        "forged puts went through the router: {:?}",
        o.reached_witness
    );
    assert!(!o.b_token_seen, "ugv-1 declared ugv-2's liveliness token");
    assert!(!o.forged_map_served, "ugv-1 answered for the map");
    // the coordinator's view: ugv-2 never appeared, nothing was dropped (nothing arrived)
    let b = agent(&o.after, "ugv-2").expect("ugv-2 is listed");
    assert_eq!(b["online"], false, "{b}");
    assert!(b["last_status"].is_null(), "{b}");
    assert_eq!(o.after["dropped"], o.before["dropped"]);
    assert_eq!(agent(&o.after, "ugv-1").unwrap()["online"], true);
}

#[test]
fn with_the_access_list_off_the_same_attack_gets_through() {
    let _turn = one_at_a_time();
    // The control of the test above: the attempts do leave the attacker and would be seen.
    let o = agent_attack(false);
    assert_eq!(
        o.reached_witness.len(),
        9,
        "only {:?} reached the witness",
        o.reached_witness
    );
    assert!(o.b_token_seen);
    assert!(o.forged_map_served);
    let b = agent(&o.after, "ugv-2").expect("ugv-2 is listed");
    assert!(!b["last_status"].is_null(), "{b}");
}

#[test]
fn an_observer_reads_the_fleet_status_but_cannot_write() {
    let _turn = one_at_a_time();
    let vehicles = [("ugv-1", "ugv4ws")];
    let mut h = Secure::coordinator(&vehicles, &[]);
    h.start_agent("ugv-1", "ugv4ws", 0);
    let before = h.wait_until(
        "the observer reads ugv-1 online",
        Duration::from_secs(20),
        |s| agent(s, "ugv-1").is_some_and(|a| a["online"] == true && fresh(a, 1500)),
    );
    // the table form too
    let out = run_with_timeout(
        Command::new(VIGNA).args([
            "status",
            "--zenoh-config",
            &h.config("observer").display().to_string(),
            "--connect",
            &h.endpoint,
            "--fleet",
            FLEET,
        ]),
        Duration::from_secs(10),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("ugv-1"));

    let witness = h.witness();
    let observer = h
        .open(&h.config("observer"), &h.endpoint, &[])
        .expect("the observer's certificate is accepted");
    let k = |rest: &str| format!("vigna/{FLEET}/{rest}");
    // the observer may get the mission and the map
    assert!(!replies(&observer, &k("mission")).is_empty());
    assert!(!map_replies(&observer).is_empty());
    let map_before = map_replies(&witness.session);
    let mut status = fleet_status(&observer)
        .agents
        .into_iter()
        .find(|a| a.agent.as_str() == "ugv-1")
        .and_then(|a| a.last_status)
        .expect("ugv-1 has a status");
    status.seq += 1_000_000;
    let attack = Attack {
        puts: vec![
            (
                k("agent/ugv-1/status"),
                vigna_wire::encode(&status).unwrap(),
            ),
            (k("agent/ugv-1/events"), forged("event")),
            (k("agent/ugv-1/task"), forged("task")),
            (k("map/latest"), forged("map")),
            (k("mission"), forged("mission")),
            (k("status"), forged("status")),
        ],
        token: k("agent/observer/alive"),
        served: k("map/latest"),
        forged_reply: forged("map reply"),
    };
    let _held = attack.run(&observer, &k("status"));
    witness.fence();
    for (key, payload) in &attack.puts {
        assert!(
            witness.saw_payload(payload).is_empty(),
            "the observer's put on {key} went through"
        );
    }
    assert!(
        !witness.saw_token(&attack.token),
        "the observer declared a token"
    );
    // (the observer's own get would reach its own queryable inside its session: the witness
    // is the one to ask)
    let map_after = map_replies(&witness.session);
    assert!(
        !map_after.contains(&attack.forged_reply),
        "the observer answered for the map"
    );
    assert!(map_before == map_after, "the map as served changed");
    let after = h.status().unwrap();
    assert_eq!(after["dropped"], before["dropped"]);
    assert!(agent(&after, "observer").is_none());
}

#[test]
fn clients_without_a_certificate_from_the_fleet_ca_and_plain_tcp_are_refused() {
    let _turn = one_at_a_time();
    let h = Secure::coordinator(&[("ugv-1", "ugv4ws")], &[]);
    let observer = h.config("observer");
    // the control: the observer's own profile is accepted
    h.open(&observer, &h.endpoint, &[])
        .expect("the observer's certificate is accepted");

    // TLS without a client certificate
    let e = h
        .open(
            &observer,
            &h.endpoint,
            &["transport/link/tls/enable_mtls=false"],
        )
        .err();
    assert!(e.is_some(), "a client without a certificate was let in");

    // a certificate from another CA (the client still trusts the fleet's CA, so only the
    // coordinator's check of the client certificate is in play)
    let other = h.dir.path().join("other-ca");
    make_certs(&other, &[]);
    let cert = other.join("observer.pem").display().to_string();
    let key = other.join("observer.key").display().to_string();
    let e = h
        .open(
            &observer,
            &h.endpoint,
            &[
                &format!("transport/link/tls/connect_certificate={cert:?}"),
                &format!("transport/link/tls/connect_private_key={key:?}"),
            ],
        )
        .err();
    assert!(e.is_some(), "a certificate from another CA was let in");

    // and the other CA's profile as a whole (it does not trust the coordinator either)
    let e = h
        .open(&other.join("observer.json5"), &h.endpoint, &[])
        .err();
    assert!(e.is_some(), "the other CA's observer was let in");

    // plain TCP to the TLS port, with the built-in client profile
    let plain = format!("tcp/127.0.0.1:{}", h.port);
    let spec = SessionSpec {
        connect: vec![plain.clone()],
        patches: vec!["connect/timeout_ms={ client: 3000 }".into()],
        ..Default::default()
    };
    let config = build_config(vigna_net::profiles::CLIENT, &spec).unwrap();
    assert!(
        zenoh::open(config).wait().is_err(),
        "a plain TCP client connected to the TLS-only coordinator"
    );
    // the operator's CLI says so in one line and exits non-zero
    let out = run_with_timeout(
        Command::new(VIGNA).args([
            "status",
            "--connect",
            &plain,
            "--fleet",
            FLEET,
            "--timeout-ms",
            "1000",
        ]),
        Duration::from_secs(15),
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&plain), "{err}");
    // the coordinator is still up and serving the observer
    assert!(h.status().is_some(), "{}", h.log_tails());
}

#[test]
fn the_secure_demo_completes_its_mission() {
    let _turn = one_at_a_time();
    require_openssl();
    let dir = tempfile::tempdir().unwrap();
    let port = free_port().unwrap();
    let t0 = Instant::now();
    let stdout = harness::run_demo(dir.path(), &format!("tls/127.0.0.1:{port}"), &["--secure"]);
    eprintln!("secure demo took {:.1} s", t0.elapsed().as_secs_f64());
    assert!(stdout.contains("secure profile"), "{stdout}");
    let secure = dir.path().join("secure");
    for f in [
        "ca.pem",
        "coordinator.json5",
        "observer.json5",
        "agent-ugv-1.json5",
    ] {
        assert!(secure.join(f).is_file(), "no {f} in {}", secure.display());
    }
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    for phase in ["survey", "map", "allocation", "in_field"] {
        assert_eq!(report[phase]["state"], "done", "{phase}: {}", report[phase]);
    }
    let field = &report["in_field"];
    assert_eq!(
        field["passes_done"], report["allocation"]["tasks"],
        "{field}"
    );
}

#[test]
fn make_certs_refuses_bad_ids_in_one_line() {
    require_openssl();
    let dir = tempfile::tempdir().unwrap();
    for (args, expected) in [
        (vec!["Bad/Id"], "agent id 'Bad/Id'"),
        (vec!["--fleet", "a b", "ugv-1"], "fleet name 'a b'"),
        (
            vec!["--endpoint", "tcp/127.0.0.1:1", "ugv-1"],
            "endpoint 'tcp/127.0.0.1:1'",
        ),
    ] {
        let mut cmd = Command::new("sh");
        cmd.arg(MAKE_CERTS);
        // options first, then OUT_DIR and the ids
        let (opts, ids): (Vec<&str>, Vec<&str>) = if args[0].starts_with("--") {
            (args[..2].to_vec(), args[2..].to_vec())
        } else {
            (vec![], args.clone())
        };
        cmd.args(&opts).arg(dir.path().join("out")).args(&ids);
        let out = run_with_timeout(&mut cmd, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(err.contains(expected), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
