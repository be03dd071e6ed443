//! The page in a real browser: headless Chromium, driven over the DevTools protocol (a
//! WebSocket on loopback), against `serve` with a synthetic feed.
//!
//! Chromium is found through `VIGNA_CHROMIUM` or at `/usr/bin/chromium`; without it this test
//! fails (it never passes silently). Install it with `apt-get install -y chromium`. Every process
//! it starts runs in its own process group, killed by a guard even when the test fails.

mod cdp;
mod common;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use cdp::{Browser, chromium_path};
use serde_json::json;

const LABELS_JS: &str = "[...document.querySelectorAll('#layer-labels text.veh-label')].map(t => t.dataset.agent).sort()";
const UGV_EAST_JS: &str = "(() => { const g = document.querySelector('#layer-vehicles g.vehicle[data-agent=\"ugv-1\"]'); \
     return g ? { east: Number(g.dataset.east), transform: g.getAttribute('transform') } : null; })()";

#[test]
fn dashboard_in_headless_chromium() {
    let started = Instant::now();
    // Fail first on a missing browser, with the message that says what to install.
    chromium_path();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let served = rt.block_on(common::Served::start(Some(common::map())));
    let url = format!("http://{}/", served.addr);

    let mut browser = Browser::launch();
    browser.open(&url);

    // The first snapshot: every agent's label on the map.
    let labels = browser.wait_for(
        "all three vehicle labels on the map",
        Duration::from_secs(20),
        LABELS_JS,
        |v| v.as_array().is_some_and(|a| a.len() == 3),
    );
    assert_eq!(labels, json!(["fw-1", "quad-1", "ugv-1"]));

    // The map outline arrived and is drawn: three rows, boundary, turning areas, obstacles.
    let drawn = browser.wait_for(
        "the map outline drawn",
        Duration::from_secs(10),
        "({ rows: document.querySelectorAll('#layer-rows polyline.vine-row').length, \
           boundary: document.querySelectorAll('#layer-boundary polygon').length, \
           turning: document.querySelectorAll('#layer-turning polygon').length, \
           virtual: document.querySelectorAll('#layer-virtual polyline').length, \
           plan: document.querySelectorAll('#layer-plan-dots circle').length })",
        |v| v["rows"] == 3,
    );
    assert_eq!(
        drawn,
        json!({ "rows": 3, "boundary": 1, "turning": 2, "virtual": 6, "plan": 8 })
    );

    // The phase shown is the feed's phase; the phases list has all four.
    let phase = browser.eval(
        "({ shown: document.getElementById('current-phase').dataset.phase, \
           text: document.getElementById('current-phase').textContent, \
           phases: [...document.querySelectorAll('#phases li')].map(l => l.dataset.phase) })",
    );
    let fleet0 = common::fleet(0);
    let want = fleet0.mission.phase.expect("a running phase").as_str();
    assert_eq!(phase["shown"], want, "{phase}");
    assert_eq!(phase["text"], want, "{phase}");
    assert_eq!(
        phase["phases"],
        json!(["survey", "map-build", "allocation", "in-field"])
    );

    // The offline vehicle is greyed and labelled with the age of its last status.
    let offline = browser.eval(
        "(() => { const g = document.querySelector('#layer-vehicles g.vehicle[data-agent=\"quad-1\"]'); \
                  const t = document.querySelector('#layer-labels text[data-agent=\"quad-1\"]'); \
                  return { greyed: g.classList.contains('offline'), label: t.textContent }; })()",
    );
    assert_eq!(offline["greyed"], true, "{offline}");
    let label = offline["label"].as_str().unwrap_or_default();
    assert!(
        label.contains("offline") && label.contains("13 s ago"),
        "offline label: {label:?}"
    );

    // Tasks, alerts, scale bar.
    let side = browser.eval(
        "({ tasks: [...document.querySelectorAll('#tasks tbody tr')].map(r => r.dataset.task), \
           label: document.querySelector('#tasks tr[data-task=\"spray-2\"] td.label').textContent, \
           bold: document.querySelectorAll('#tasks b').length, \
           alerts: [...document.querySelectorAll('#alerts li')].map(l => l.textContent), \
           scale: (document.getElementById('scale-label') || {}).textContent })",
    );
    assert_eq!(
        side["tasks"],
        json!(["survey", "pass-1", "spray-2", "scout-3"])
    );
    assert_eq!(
        side["label"], "spray row 2 <b>west</b>",
        "labels are text, not HTML"
    );
    assert_eq!(side["bold"], 0);
    assert!(
        side["alerts"][0]
            .as_str()
            .is_some_and(|a| a.contains("quad-1 lost")),
        "{side}"
    );
    assert!(
        side["scale"].as_str().is_some_and(|s| s.ends_with(" m")),
        "{side}"
    );

    // The second snapshot: the test moves the vehicles, faster than the throttle lets through.
    let before = browser.eval(UGV_EAST_JS);
    assert_eq!(before["east"], common::ugv_east(0), "{before}");
    let last = 12;
    for step in 1..=last {
        served.status.send_replace(Arc::new(common::fleet(step)));
        std::thread::sleep(Duration::from_millis(60));
    }
    let after = browser.wait_for(
        "ugv-1 at its new position",
        Duration::from_secs(10),
        UGV_EAST_JS,
        |v| v["east"] == common::ugv_east(last),
    );
    assert_ne!(
        before["transform"], after["transform"],
        "the icon did not move"
    );
    let trail = browser.eval("document.querySelectorAll('#layer-trails polyline').length");
    assert!(trail.as_u64().is_some_and(|n| n > 0), "no trail drawn");
    // Let the alert flash fade before the picture.
    std::thread::sleep(Duration::from_millis(2600));

    let png = browser.screenshot();
    assert!(png.starts_with(b"\x89PNG"), "screenshot is not a PNG");
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dashboard.png");
    std::fs::write(&shot, &png).expect("write screenshot");
    println!("dashboard screenshot: {}", shot.display());

    // Shut the server down with the page still connected: the SSE stream must not hold it.
    let stopping = Instant::now();
    let stopped =
        rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), served.stop()).await });
    assert!(
        matches!(stopped, Ok(Ok(()))),
        "serve did not stop: {stopped:?}"
    );
    let stop_time = stopping.elapsed();
    assert!(
        stop_time < vigna_dashboard::SHUTDOWN_GRACE,
        "serve took {stop_time:?} to stop"
    );

    // Drain pending DevTools events, then no page errors may have been seen.
    browser.eval("1");
    assert!(
        browser.problems.is_empty(),
        "page errors: {:#?}",
        browser.problems
    );
    drop(browser);
    println!("browser test took {:?}", started.elapsed());
}
