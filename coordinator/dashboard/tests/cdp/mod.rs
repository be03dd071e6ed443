//! A headless Chromium driven over the DevTools protocol (a WebSocket on loopback), for the
//! dashboard's browser tests: this crate's (against a synthetic feed) and the workspace's
//! end-to-end one (against a real coordinator and agents), which includes this file by path.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

pub const WIDTH: u32 = 1600;
pub const HEIGHT: u32 = 950;

/// The Chromium binary to run, or a failure that says how to get one.
pub fn chromium_path() -> PathBuf {
    let path = std::env::var_os("VIGNA_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    assert!(
        path.is_file(),
        "Chromium not found at {} (set VIGNA_CHROMIUM or install it: apt-get install -y chromium); \
         the dashboard's browser test cannot run without it",
        path.display()
    );
    path
}

/// A headless Chromium and a DevTools session attached to one page. Dropping it kills the
/// browser (see [`ProcessGroup`]).
pub struct Browser {
    ws: WebSocket<TcpStream>,
    next_id: u64,
    session: Option<String>,
    /// Page exceptions and console errors seen so far.
    pub problems: Vec<String>,
    stderr: Arc<Mutex<Vec<String>>>,
    // Dropped in this order: the browser first, then its profile directory.
    _process: ProcessGroup,
    _profile: tempfile::TempDir,
}

/// Owns the Chromium process from the moment it is spawned: dropping it kills the browser's
/// whole process group (it was started as a group leader) and reaps it.
pub struct ProcessGroup(Child);

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        let pgid = nix::unistd::Pid::from_raw(self.0.id() as i32);
        let _ = nix::sys::signal::killpg(pgid, nix::sys::signal::Signal::SIGKILL);
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Browser {
    pub fn launch() -> Browser {
        let path = chromium_path();
        let profile = tempfile::tempdir().expect("temp profile dir");
        let child = Command::new(&path)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--disable-extensions",
                "--disable-default-apps",
                "--hide-scrollbars",
                "--mute-audio",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
                &format!("--window-size={WIDTH},{HEIGHT}"),
                &format!("--user-data-dir={}", profile.path().display()),
                "about:blank",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", path.display()));
        // From here on the guard owns the process, whatever fails below.
        let mut process = ProcessGroup(child);

        // Chromium prints `DevTools listening on ws://127.0.0.1:PORT/devtools/browser/ID` on
        // stderr; keep draining stderr afterwards so the browser never blocks on it.
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let (url_tx, url_rx) = mpsc::channel();
        if let Some(pipe) = process.0.stderr.take() {
            let lines = stderr.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    if let Some(at) = line.find("ws://") {
                        let _ = url_tx.send(line[at..].trim().to_owned());
                    }
                    if let Ok(mut lines) = lines.lock() {
                        lines.push(line);
                    }
                }
            });
        }
        let url = match url_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(url) => url,
            Err(_) => {
                panic!(
                    "Chromium printed no DevTools URL within 30 s; its stderr:\n{}",
                    stderr.lock().map(|l| l.join("\n")).unwrap_or_default()
                );
            }
        };
        let host = url
            .trim_start_matches("ws://")
            .split('/')
            .next()
            .unwrap_or_default()
            .to_owned();
        assert!(
            host.starts_with("127.0.0.1:"),
            "DevTools not on loopback: {url}"
        );
        let stream = TcpStream::connect(&host).expect("connect to DevTools");
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .expect("read timeout");
        let (ws, _) = tungstenite::client(url.as_str(), stream).expect("DevTools handshake");
        Browser {
            ws,
            next_id: 0,
            session: None,
            problems: Vec::new(),
            stderr,
            _process: process,
            _profile: profile,
        }
    }

    /// Sends one DevTools command (to the attached page, once there is one) and returns its result.
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if let Some(session) = &self.session {
            msg["sessionId"] = json!(session);
        }
        self.ws
            .send(Message::text(msg.to_string()))
            .unwrap_or_else(|e| panic!("DevTools {method}: send: {e}"));
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            assert!(
                Instant::now() < deadline,
                "DevTools {method}: no reply in 30 s"
            );
            let frame = self
                .ws
                .read()
                .unwrap_or_else(|e| panic!("DevTools {method}: read: {e}"));
            let Message::Text(text) = frame else { continue };
            let reply: Value = serde_json::from_str(text.as_str()).expect("DevTools JSON");
            if reply["id"].as_u64() == Some(id) {
                if let Some(err) = reply.get("error") {
                    panic!("DevTools {method} failed: {err}");
                }
                return reply["result"].clone();
            }
            self.note_event(&reply);
        }
    }

    /// Keeps page exceptions and console errors, to fail on them at the end.
    fn note_event(&mut self, event: &Value) {
        match event["method"].as_str() {
            Some("Runtime.exceptionThrown") => self.problems.push(format!(
                "exception: {}",
                event["params"]["exceptionDetails"]
            )),
            Some("Log.entryAdded") if event["params"]["entry"]["level"] == "error" => self
                .problems
                .push(format!("console: {}", event["params"]["entry"]["text"])),
            Some("Runtime.consoleAPICalled") if event["params"]["type"] == "error" => self
                .problems
                .push(format!("console.error: {}", event["params"]["args"])),
            _ => {}
        }
    }

    /// Opens `url` in a new page and attaches to it.
    pub fn open(&mut self, url: &str) {
        let target = self.call("Target.createTarget", json!({ "url": "about:blank" }));
        let target_id = target["targetId"].as_str().expect("targetId").to_owned();
        let attached = self.call(
            "Target.attachToTarget",
            json!({ "targetId": target_id, "flatten": true }),
        );
        self.session = Some(
            attached["sessionId"]
                .as_str()
                .expect("sessionId")
                .to_owned(),
        );
        self.call("Runtime.enable", json!({}));
        self.call("Log.enable", json!({}));
        self.call("Page.enable", json!({}));
        self.call(
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": false }),
        );
        self.call("Page.navigate", json!({ "url": url }));
    }

    /// Evaluates a JavaScript expression in the page and returns its value.
    pub fn eval(&mut self, expression: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expression, "returnByValue": true, "awaitPromise": true }),
        );
        if let Some(ex) = r.get("exceptionDetails") {
            panic!("page script {expression:?} threw: {ex}");
        }
        r["result"]["value"].clone()
    }

    /// Polls `expression` until `ok` accepts its value, failing after `timeout` with the last value.
    pub fn wait_for(
        &mut self,
        what: &str,
        timeout: Duration,
        expression: &str,
        ok: impl Fn(&Value) -> bool,
    ) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let v = self.eval(expression);
            if ok(&v) {
                return v;
            }
            if Instant::now() > deadline {
                panic!(
                    "timed out after {timeout:?} waiting for {what}; last value: {v}\nproblems: {:?}\nchromium stderr:\n{}",
                    self.problems,
                    self.stderr.lock().map(|l| l.join("\n")).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    pub fn screenshot(&mut self) -> Vec<u8> {
        let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
        base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().expect("screenshot data"))
            .expect("screenshot base64")
    }
}
