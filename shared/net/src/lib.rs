//! zenoh plumbing shared by the coordinator, the agents and the CLI: building a session config
//! from the deploy profiles (embedded at build time, or a file) with command-line patches, and
//! answering queries in postcard or, when the selector says `format=json`, in JSON.
//!
//! Nothing here knows the mission: it moves bytes that `vigna-wire` encodes.

use std::path::Path;
use std::time::Duration;

use vigna_wire::{WireMessage, wants_json};
use zenoh::query::Query;

pub mod map_fetch;
pub use map_fetch::fetch_map;

/// The zenoh configs in `deploy/zenoh/`, built into the binaries so they run from anywhere.
pub mod profiles {
    pub const COORDINATOR: &str = include_str!("../../../deploy/zenoh/coordinator.json5");
    pub const AGENT: &str = include_str!("../../../deploy/zenoh/agent.json5");
    pub const CLIENT: &str = include_str!("../../../deploy/zenoh/client.json5");
    pub const ROUTER: &str = include_str!("../../../deploy/zenoh/router.json5");
}

/// Why a zenoh config could not be built.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    #[error("zenoh config {source_name}: {reason}")]
    Config { source_name: String, reason: String },
    #[error("zenoh setting {key}={value}: {reason}")]
    Patch {
        key: String,
        value: String,
        reason: String,
    },
    #[error("endpoint {endpoint:?}: {reason}")]
    Endpoint { endpoint: String, reason: String },
    #[error("cannot open a zenoh session: {0}")]
    Open(String),
}

/// What to build a session config from.
#[derive(Debug, Clone, Default)]
pub struct SessionSpec {
    /// A JSON5 file replacing the embedded profile.
    pub config_file: Option<std::path::PathBuf>,
    /// `listen/endpoints`, when given.
    pub listen: Vec<String>,
    /// `connect/endpoints`, when given.
    pub connect: Vec<String>,
    /// `mode` ("router", "peer", "client"), when given.
    pub mode: Option<String>,
    /// The link lease in milliseconds (`transport/link/tx/lease`), when given.
    pub lease_ms: Option<u64>,
    /// Free-form `KEY=JSON5` patches, applied last.
    pub patches: Vec<String>,
}

/// Checks the shape of an endpoint (`proto/address:port`) so a typo fails before zenoh starts,
/// with a message naming it.
pub fn check_endpoint(endpoint: &str) -> Result<(), NetError> {
    let bad = |reason: &str| NetError::Endpoint {
        endpoint: endpoint.to_owned(),
        reason: reason.to_owned(),
    };
    let (proto, addr) = endpoint
        .split_once('/')
        .ok_or_else(|| bad("expected PROTO/ADDRESS:PORT, e.g. tcp/127.0.0.1:7447"))?;
    if !matches!(
        proto,
        "tcp" | "udp" | "tls" | "quic" | "ws" | "unixsock-stream"
    ) {
        return Err(bad(
            "unknown protocol (tcp, udp, tls, quic, ws, unixsock-stream)",
        ));
    }
    if proto != "unixsock-stream" {
        let addr = addr.split('#').next().unwrap_or(addr);
        let (_, port) = addr.rsplit_once(':').ok_or_else(|| bad("missing :PORT"))?;
        port.parse::<u16>()
            .map_err(|_| bad("the port is not a number in 0..=65535"))?;
    }
    Ok(())
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

/// Builds a zenoh config: the profile (or the file), then the explicit settings, then patches.
pub fn build_config(profile: &str, spec: &SessionSpec) -> Result<zenoh::Config, NetError> {
    let mut config = match &spec.config_file {
        Some(path) => load_file(path)?,
        None => zenoh::Config::from_json5(profile).map_err(|e| NetError::Config {
            source_name: "built-in profile".into(),
            reason: e.to_string(),
        })?,
    };
    let mut set = |key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| NetError::Patch {
                key: key.into(),
                value: value.clone(),
                reason: e.to_string(),
            })
    };
    if let Some(mode) = &spec.mode {
        set("mode", format!("{mode:?}"))?;
    }
    for e in spec.listen.iter().chain(&spec.connect) {
        check_endpoint(e)?;
    }
    if !spec.listen.is_empty() {
        set("listen/endpoints", json_list(&spec.listen))?;
    }
    if !spec.connect.is_empty() {
        set("connect/endpoints", json_list(&spec.connect))?;
    }
    if let Some(lease) = spec.lease_ms {
        set("transport/link/tx/lease", lease.to_string())?;
    }
    for patch in &spec.patches {
        let (key, value) = patch.split_once('=').ok_or_else(|| NetError::Patch {
            key: patch.clone(),
            value: String::new(),
            reason: "expected KEY=JSON5_VALUE, e.g. transport/link/tx/lease=1000".into(),
        })?;
        set(key.trim(), value.trim().to_owned())?;
    }
    Ok(config)
}

fn load_file(path: &Path) -> Result<zenoh::Config, NetError> {
    let source_name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| NetError::Config {
        source_name: source_name.clone(),
        reason: e.to_string(),
    })?;
    zenoh::Config::from_json5(&text).map_err(|e| NetError::Config {
        source_name,
        reason: e.to_string().replace('\n', " "),
    })
}

pub async fn open(config: zenoh::Config) -> Result<zenoh::Session, NetError> {
    zenoh::open(config)
        .await
        .map_err(|e| NetError::Open(e.to_string()))
}

/// Answers a query with `msg`, as JSON when the selector asks for `format=json`, else through
/// the codec. Errors are logged, never raised: a query that cannot be answered times out.
pub async fn reply<T: WireMessage>(query: &Query, key: &str, msg: &T) {
    let payload = if wants_json(query.parameters().as_str()) {
        vigna_wire::to_json(msg)
    } else {
        vigna_wire::encode(msg)
    };
    match payload {
        Ok(bytes) => {
            if let Err(e) = query.reply(key, bytes).await {
                tracing::warn!(key, "cannot reply: {e}");
            }
        }
        Err(e) => tracing::error!(key, "cannot encode reply: {e}"),
    }
}

/// Encoded replies kept by the identity of what they encode (a map's version and hash), so
/// that a large immutable resource asked for by many agents at once is encoded once, not once
/// per query: each reply then hands zenoh the same reference-counted buffer.
#[derive(Debug)]
pub struct ReplyCache {
    entries: std::collections::VecDeque<(String, bool, zenoh::bytes::ZBytes)>,
    capacity: usize,
}

impl ReplyCache {
    /// A cache of the `capacity` most recently encoded replies.
    pub fn new(capacity: usize) -> Self {
        ReplyCache {
            entries: std::collections::VecDeque::new(),
            capacity: capacity.max(1),
        }
    }

    /// The encoded `msg` (JSON when `json`), encoded now only if `id` was not seen. `id` must
    /// name the content: the same id must never stand for two different messages.
    pub fn bytes<T: WireMessage>(
        &mut self,
        id: &str,
        json: bool,
        msg: &T,
    ) -> Result<zenoh::bytes::ZBytes, vigna_wire::CodecError> {
        if let Some((_, _, b)) = self.entries.iter().find(|(i, j, _)| i == id && *j == json) {
            return Ok(b.clone());
        }
        let bytes = zenoh::bytes::ZBytes::from(if json {
            vigna_wire::to_json(msg)?
        } else {
            vigna_wire::encode(msg)?
        });
        if self.entries.len() == self.capacity {
            self.entries.pop_front();
        }
        self.entries.push_back((id.to_owned(), json, bytes.clone()));
        Ok(bytes)
    }

    /// Answers `query` with `msg` from the cache (see [`ReplyCache::bytes`]), the reply sent from
    /// a task of its own so that the caller's loop does not wait while zenoh pushes a large
    /// payload into the link. Errors are logged: a query that cannot be answered times out.
    pub fn reply_in_background<T: WireMessage>(
        &mut self,
        query: Query,
        key: String,
        id: &str,
        msg: &T,
    ) {
        let json = wants_json(query.parameters().as_str());
        match self.bytes(id, json, msg) {
            Ok(bytes) => {
                tokio::spawn(async move {
                    if let Err(e) = query.reply(&key, bytes).await {
                        tracing::warn!(key, "cannot reply: {e}");
                    }
                });
            }
            Err(e) => tracing::error!(key, "cannot encode reply: {e}"),
        }
    }
}

/// Gets one value and decodes it; `Ok(None)` when nobody answered within `timeout`.
pub async fn get_one<T: WireMessage>(
    session: &zenoh::Session,
    selector: &str,
    timeout: Duration,
) -> Result<Option<T>, String> {
    let replies = session
        .get(selector)
        .timeout(timeout)
        .await
        .map_err(|e| e.to_string())?;
    // The first reply is the answer (one queryable serves each of our keys).
    let Ok(reply) = replies.recv_async().await else {
        return Ok(None);
    };
    match reply.result() {
        Ok(sample) => vigna_wire::decode::<T>(&sample.payload().to_bytes())
            .map(Some)
            .map_err(|e| e.to_string()),
        Err(e) => Err(format!(
            "error reply: {}",
            String::from_utf8_lossy(&e.payload().to_bytes())
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_profiles_parse_and_patch() {
        for p in [
            profiles::COORDINATOR,
            profiles::AGENT,
            profiles::CLIENT,
            profiles::ROUTER,
        ] {
            build_config(p, &SessionSpec::default()).unwrap();
        }
        let spec = SessionSpec {
            listen: vec!["tcp/127.0.0.1:17447".into()],
            lease_ms: Some(1000),
            patches: vec!["scouting/multicast/enabled=false".into()],
            ..Default::default()
        };
        build_config(profiles::COORDINATOR, &spec).unwrap();
    }

    #[test]
    fn bad_endpoints_and_patches_are_named() {
        for bad in [
            "127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:99999",
            "smtp/x:1",
        ] {
            let e = check_endpoint(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
        let spec = SessionSpec {
            patches: vec!["nonsense".into()],
            ..Default::default()
        };
        assert!(
            build_config(profiles::AGENT, &spec)
                .unwrap_err()
                .to_string()
                .contains("KEY=JSON5")
        );
        let spec = SessionSpec {
            patches: vec!["transport/link/tx/lease=\"soon\"".into()],
            ..Default::default()
        };
        assert!(build_config(profiles::AGENT, &spec).is_err());
    }
}

/// The wall clock, passed to runtimes as an argument so tests can substitute their own.
pub trait Clock: Send + Sync + 'static {
    /// Milliseconds since the Unix epoch.
    fn now_ms(&self) -> u64;
}

/// The system clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ms(&self) -> u64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0)
    }
}

/// A clock that moves only when told to, for in-process tests: the runtimes' tickers keep
/// sampling it every 100 ms of real time, so a test that advances it by ten minutes sees the
/// coordinator act on ten minutes (a fleet deadline, a restart grace, a phase timeout) at its
/// next tick.
#[derive(Debug, Default)]
pub struct ManualClock {
    ms: std::sync::atomic::AtomicU64,
}

impl ManualClock {
    /// A clock reading `start_ms`.
    pub fn new(start_ms: u64) -> Self {
        ManualClock {
            ms: std::sync::atomic::AtomicU64::new(start_ms),
        }
    }

    /// Moves the clock on by `by`.
    pub fn advance(&self, by: std::time::Duration) {
        self.ms.fetch_add(
            by.as_millis().min(u128::from(u64::MAX)) as u64,
            std::sync::atomic::Ordering::SeqCst,
        );
    }
}

impl Clock for ManualClock {
    fn now_ms(&self) -> u64 {
        self.ms.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// Child processes started by `vigna demo` or a test harness set `VIGNA_PARENT_PID`; such a
/// process asks the kernel for SIGTERM when its parent dies, so a killed launcher leaves no
/// orphans. Returns `false` when the parent is already gone (the caller should exit).
pub fn exit_with_parent() -> bool {
    let Some(parent) = std::env::var("VIGNA_PARENT_PID")
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    else {
        return true;
    };
    if let Err(e) = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM) {
        tracing::warn!("cannot ask for a parent-death signal: {e}");
    }
    nix::unistd::getppid().as_raw() == parent
}

/// Default log filter of the long-running processes (coordinator, agents, demo).
pub const SERVICE_LOG: &str = "info,zenoh=warn,zenoh_transport=warn";
/// Default log filter of one-shot commands, whose output is their answer.
pub const COMMAND_LOG: &str = "warn,zenoh=off,zenoh_transport=off";

/// Logs to stderr, `RUST_LOG` honoured over `default_filter`.
pub fn init_tracing(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .with_target(false)
        .try_init();
}

/// Resolves on SIGINT or SIGTERM: the shutdown signal of every vigna process.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (
        signal(SignalKind::interrupt()),
        signal(SignalKind::terminate()),
    ) {
        (Ok(mut int), Ok(mut term)) => {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        }
        _ => std::future::pending::<()>().await,
    }
}
