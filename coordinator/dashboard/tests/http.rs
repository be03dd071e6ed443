//! The JSON API, the SSE feed and hostile input, over real TCP on loopback.

mod common;

use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};
use vigna_dashboard::outline::outline;

/// One HTTP/1.1 reply: status code, headers (names lowercased) and body.
struct Reply {
    code: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).expect("JSON body")
    }
}

/// Sends raw request bytes and reads the reply to the end (the request says `Connection: close`).
async fn raw(addr: std::net::SocketAddr, request: &[u8]) -> Vec<u8> {
    let mut stream = TcpStream::connect(addr).await.expect("connect");
    stream.write_all(request).await.expect("write");
    let mut out = Vec::new();
    timeout(Duration::from_secs(10), stream.read_to_end(&mut out))
        .await
        .expect("reply in time")
        .expect("read");
    out
}

fn parse(bytes: &[u8]) -> Reply {
    let split = bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("end of headers");
    let head = String::from_utf8_lossy(&bytes[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let code = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|c| c.parse().ok())
        .expect("status line");
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_owned()))
        .collect();
    Reply {
        code,
        headers,
        body: bytes[split + 4..].to_vec(),
    }
}

async fn get(addr: std::net::SocketAddr, path: &str) -> Reply {
    let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    parse(&raw(addr, req.as_bytes()).await)
}

#[tokio::test]
async fn api_serves_wire_json_and_refuses_bad_requests() {
    let served = common::Served::start(None).await;
    let addr = served.addr;

    // /api/status is exactly vigna_wire::to_json of the feed's status.
    let status = get(addr, "/api/status").await;
    assert_eq!(status.code, 200);
    assert_eq!(status.header("content-type"), Some("application/json"));
    assert_eq!(
        status.body,
        vigna_wire::to_json(&common::fleet(0)).expect("json")
    );

    // No map yet: 404 with a JSON error body, for both views.
    for path in ["/api/map", "/api/map?view=outline"] {
        let r = get(addr, path).await;
        assert_eq!(r.code, 404, "{path}");
        assert_eq!(r.json()["error"], "no map yet");
    }

    let map = common::map();
    served.map.send_replace(Some(Arc::new(map.clone())));
    let full = get(addr, "/api/map").await;
    assert_eq!(full.code, 200);
    assert_eq!(full.body, vigna_wire::to_json(&map).expect("json"));
    assert_eq!(
        get(addr, "/api/map?view=full").await.body,
        full.body,
        "view=full is the default"
    );
    let out = get(addr, "/api/map?view=outline").await;
    assert_eq!(out.code, 200);
    assert_eq!(out.body, vigna_wire::to_json(&outline(&map)).expect("json"));
    assert!(out.body.len() * 5 < full.body.len(), "outline not smaller");
    // Served again from the cache: the same bytes.
    assert_eq!(get(addr, "/api/map?view=outline").await.body, out.body);

    // Bad queries are 400 with a JSON error; unknown paths 404.
    for path in [
        "/api/map?view=mesh",
        "/api/map?veiw=outline",
        "/api/map?view=outline&view=full",
        "/api/status?format=json",
        "/api/events?x=1",
    ] {
        let r = get(addr, path).await;
        assert_eq!(r.code, 400, "{path}");
        assert!(r.json()["error"].is_string(), "{path}");
    }
    for path in [
        "/nope",
        "/api",
        "/api/status/extra",
        "/../../etc/passwd",
        "/app.js/x",
    ] {
        let r = get(addr, path).await;
        assert_eq!(r.code, 404, "{path}");
        assert_eq!(r.json()["error"], "not found", "{path}");
    }
    let long = format!("/{}", "a".repeat(8000));
    assert_eq!(get(addr, &long).await.code, 404);
    let post = raw(
        addr,
        b"POST /api/status HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\nConnection: close\r\n\r\nabc",
    )
    .await;
    assert_eq!(parse(&post).code, 405);

    // Garbage on the socket: refused or dropped, and the server keeps answering.
    for junk in [
        &b"\x00\x01\x02 garbage\r\n\r\n"[..],
        b"GET\r\n\r\n",
        b"GET / HTTP/9.9\r\n\r\n",
        b"GET /api/status HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n",
    ] {
        let _ = raw(addr, junk).await;
    }
    let mut half = TcpStream::connect(addr).await.expect("connect");
    half.write_all(b"GET /api/sta").await.expect("write");
    drop(half);
    assert_eq!(get(addr, "/api/status").await.code, 200);

    served.stop().await.expect("serve returns Ok");
}

#[tokio::test]
async fn page_and_assets_are_self_contained() {
    let served = common::Served::start(None).await;
    let page = get(served.addr, "/").await;
    assert_eq!(page.code, 200);
    assert!(
        page.header("content-type")
            .is_some_and(|c| c.starts_with("text/html"))
    );
    let csp = page.header("content-security-policy").unwrap_or_default();
    assert!(csp.contains("default-src 'none'") && csp.contains("connect-src 'self'"));
    for (path, kind) in [("/app.js", "text/javascript"), ("/style.css", "text/css")] {
        let r = get(served.addr, path).await;
        assert_eq!(r.code, 200, "{path}");
        assert!(
            r.header("content-type")
                .is_some_and(|c| c.starts_with(kind)),
            "{path}"
        );
    }
    // Nothing fetched from elsewhere: the only absolute URL is the SVG namespace name.
    for path in ["/", "/app.js", "/style.css"] {
        let body = String::from_utf8(get(served.addr, path).await.body).expect("utf-8");
        let cleaned = body.replace("http://www.w3.org/2000/svg", "");
        for bad in ["http://", "https://", "//cdn", "@import"] {
            assert!(!cleaned.contains(bad), "{path} contains {bad}");
        }
    }
    served.stop().await.expect("serve returns Ok");
}

/// Reads SSE bytes until `until` returns true for the events so far (or the deadline).
async fn read_events(
    stream: &mut TcpStream,
    buf: &mut Vec<u8>,
    deadline: Instant,
    until: impl Fn(&[(String, String)]) -> bool,
) -> Vec<(String, String)> {
    loop {
        let events = events_in(buf);
        if until(&events) || Instant::now() >= deadline {
            return events;
        }
        let mut chunk = [0u8; 65536];
        match tokio::time::timeout_at(deadline, stream.read(&mut chunk)).await {
            Ok(Ok(0)) | Err(_) => return events_in(buf),
            Ok(Ok(n)) => buf.extend_from_slice(&chunk[..n]),
            Ok(Err(e)) => panic!("SSE read: {e}"),
        }
    }
}

/// The `(event, data)` pairs in a raw SSE reply (chunk-size lines of the chunked encoding are
/// not `event:` or `data:` lines, so they are skipped).
fn events_in(buf: &[u8]) -> Vec<(String, String)> {
    let text = String::from_utf8_lossy(buf);
    let mut out = Vec::new();
    let mut event = None;
    for line in text.split('\n') {
        let line = line.trim_end_matches('\r');
        if let Some(e) = line.strip_prefix("event:") {
            event = Some(e.trim().to_owned());
        } else if let Some(d) = line.strip_prefix("data:")
            && let Some(e) = event.take()
        {
            out.push((e, d.trim_start().to_owned()));
        }
    }
    out
}

#[tokio::test]
async fn events_send_current_state_then_throttled_changes() {
    let served = common::Served::start(None).await;
    let mut stream = TcpStream::connect(served.addr).await.expect("connect");
    stream
        .write_all(b"GET /api/events HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n")
        .await
        .expect("write");
    let mut buf = Vec::new();
    let first = read_events(
        &mut stream,
        &mut buf,
        Instant::now() + Duration::from_secs(5),
        |e| e.len() >= 2,
    )
    .await;
    assert!(
        String::from_utf8_lossy(&buf).contains("text/event-stream"),
        "not an SSE reply"
    );
    assert_eq!(first[0].0, "map");
    assert_eq!(first[0].1, r#"{"hash":null,"version":null}"#);
    assert_eq!(first[1].0, "status");
    assert_eq!(
        first[1].1.as_bytes(),
        vigna_wire::to_json(&common::fleet(0)).expect("json")
    );

    // 100 changes in 1 s: at most about five status events get through, the last one last.
    let t0 = Instant::now();
    for step in 1..=100 {
        served.status.send_replace(Arc::new(common::fleet(step)));
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let last_json =
        String::from_utf8(vigna_wire::to_json(&common::fleet(100)).expect("json")).expect("utf-8");
    let events = read_events(
        &mut stream,
        &mut buf,
        Instant::now() + Duration::from_secs(3),
        |e| e.last().is_some_and(|(_, d)| *d == last_json),
    )
    .await;
    let spent = t0.elapsed().as_secs_f64();
    let statuses = events[2..].iter().filter(|(e, _)| e == "status").count();
    assert_eq!(
        events.last().map(|(_, d)| d.as_str()),
        Some(last_json.as_str()),
        "the latest status arrives"
    );
    let allowed = (spent * vigna_dashboard::STATUS_EVENTS_PER_S as f64).ceil() as usize + 1;
    assert!(
        statuses >= 3 && statuses <= allowed,
        "{statuses} status events in {spent:.2} s (allowed {allowed})"
    );

    // A new map: a map event with its version and hash only.
    served.map.send_replace(Some(Arc::new(common::map())));
    let events = read_events(
        &mut stream,
        &mut buf,
        Instant::now() + Duration::from_secs(3),
        |e| e.last().is_some_and(|(e, _)| e == "map"),
    )
    .await;
    let (name, data) = events.last().expect("map event");
    assert_eq!(name, "map");
    let v: serde_json::Value = serde_json::from_str(data).expect("map event JSON");
    assert_eq!(
        v,
        serde_json::json!({ "version": 2, "hash": "ab".repeat(32) })
    );

    // Shutdown ends the stream, and serve returns well within the grace period.
    let t = Instant::now();
    timeout(Duration::from_secs(10), served.stop())
        .await
        .expect("serve stops")
        .expect("serve returns Ok");
    assert!(t.elapsed() < vigna_dashboard::SHUTDOWN_GRACE);
    let mut rest = Vec::new();
    let end = timeout(Duration::from_secs(5), stream.read_to_end(&mut rest)).await;
    assert!(end.is_ok(), "the SSE stream was not closed on shutdown");
}
