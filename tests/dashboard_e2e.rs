//! The dashboard against a real coordinator and agents, in headless Chromium: every agent's
//! label on the map, a vehicle that moves between two snapshots, the phase `vigna status` gives.
//! Chromium comes from `VIGNA_CHROMIUM` or `/usr/bin/chromium` (`.ci/run` installs it); without
//! it the test fails.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../coordinator/dashboard/tests/cdp/mod.rs"]
mod cdp;
mod harness;

use std::path::PathBuf;
use std::time::Duration;

use cdp::{Browser, chromium_path};
use harness::{DEFAULT_FLEET, Harness};

const LABELS_JS: &str = "[...document.querySelectorAll('#layer-labels text.veh-label')].map(t => t.dataset.agent).sort()";
const UAV_JS: &str = "(() => { const g = document.querySelector('#layer-vehicles g.vehicle[data-agent=\"uav-1\"]'); \
     return g ? { east: Number(g.dataset.east), transform: g.getAttribute('transform') } : null; })()";
const PHASE_JS: &str = "document.getElementById('current-phase').dataset.phase";

#[test]
fn the_dashboard_shows_the_live_fleet() {
    chromium_path();
    let port = vigna_cli::supervisor::free_port().expect("free port");
    // the fixed-wing flies its survey at once: it is the vehicle that moves
    let h = Harness::fleet_http(&DEFAULT_FLEET, 0.0, &["--time-scale", "5"], Some(port));
    let mut browser = Browser::launch();
    browser.open(&format!("http://127.0.0.1:{port}/"));
    let mut want: Vec<&str> = DEFAULT_FLEET.iter().map(|(id, _)| *id).collect();
    want.sort();
    let labels = browser.wait_for(
        "every agent's label on the map",
        Duration::from_secs(30),
        LABELS_JS,
        |v| v.as_array().is_some_and(|a| a.len() == want.len()),
    );
    assert_eq!(labels, serde_json::json!(want));
    let before = browser.wait_for("uav-1 drawn", Duration::from_secs(10), UAV_JS, |v| {
        !v.is_null()
    });
    let after = browser.wait_for(
        "uav-1 moved on the map",
        Duration::from_secs(20),
        UAV_JS,
        |v| v["transform"] != before["transform"],
    );
    assert_ne!(before["east"], after["east"], "{before} {after}");
    // the phase shown is the one `vigna status` reports (read twice around it: it may change)
    let shown0 = browser.eval(PHASE_JS);
    let status = h.status().expect("vigna status");
    let shown1 = browser.wait_for(
        "the page catches up",
        Duration::from_secs(5),
        PHASE_JS,
        |v| *v == status["mission"]["phase"] || *v == shown0,
    );
    let phase = &status["mission"]["phase"];
    assert!(
        shown1 == *phase || shown0 == *phase,
        "page shows {shown0} / {shown1}, vigna status says {phase}"
    );
    let png = browser.screenshot();
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dashboard-fleet.png");
    std::fs::write(&shot, &png).unwrap();
    println!("dashboard screenshot: {}", shot.display());
    browser.eval("1");
    let problems: Vec<String> = browser.problems.clone();
    assert!(problems.is_empty(), "page errors: {problems:#?}");
}
