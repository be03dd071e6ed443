//! `vigna bench runtime`: the status query's round trip against a raw zenoh `get`, and the
//! coordinator's CPU share while simulated agents publish status.

use super::*;

pub struct RuntimeBench {
    pub queries: usize,
    pub agents: usize,
    pub rate_hz: f64,
    pub seconds: f64,
}

/// Waits (up to 15 s) until the coordinator and the echo server both answer: the routers accept
/// connections a moment before their queryables are declared.
async fn wait_until_answering(
    s_coord: &zenoh::Session,
    s_echo: &zenoh::Session,
    status_key: &str,
    logs: &std::path::Path,
) -> anyhow::Result<()> {
    let ready = Instant::now();
    while round_trip(s_coord, status_key).await.is_err()
        || round_trip(s_echo, ECHO_KEY).await.is_err()
    {
        if ready.elapsed() > Duration::from_secs(15) {
            anyhow::bail!(
                "the coordinator or the echo server did not answer within 15 s (logs in {})",
                logs.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Ok(())
}

/// The round trips without load: the status query and a raw get, alternating.
struct Idle {
    status: Vec<f64>,
    raw: Vec<f64>,
    status_bytes: usize,
    raw_bytes: usize,
    ratio_p50: Option<f64>,
}

/// Warms up both paths, then alternates `queries` times so both see the same machine state.
async fn idle_round_trips(
    s_coord: &zenoh::Session,
    s_echo: &zenoh::Session,
    status_key: &str,
    queries: usize,
) -> anyhow::Result<Idle> {
    for _ in 0..200 {
        round_trip(s_coord, status_key).await?;
        round_trip(s_echo, ECHO_KEY).await?;
    }
    let (mut st, mut raw) = (Vec::with_capacity(queries), Vec::with_capacity(queries));
    let (mut status_bytes, mut raw_bytes) = (0, 0);
    for _ in 0..queries {
        let (t, n) = round_trip(s_coord, status_key).await?;
        st.push(t);
        status_bytes = n;
        let (t, n) = round_trip(s_echo, ECHO_KEY).await?;
        raw.push(t);
        raw_bytes = n;
    }
    let ratio_p50 = {
        let (mut a, mut r) = (st.clone(), raw.clone());
        a.sort_by(f64::total_cmp);
        r.sort_by(f64::total_cmp);
        percentile(&a, 0.5)
            .zip(percentile(&r, 0.5))
            .map(|(a, r)| a / r)
    };
    Ok(Idle {
        status: st,
        raw,
        status_bytes,
        raw_bytes,
        ratio_p50,
    })
}

/// The simulated agents of the load, each its own client session publishing status.
struct SimLoad {
    tasks: Vec<tokio::task::JoinHandle<()>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    sessions: Vec<zenoh::Session>,
}

impl SimLoad {
    /// `agents` client sessions on `coord_ep`, each with its liveliness token, publishing
    /// status at `rate_hz`.
    async fn start(
        coord_ep: &str,
        keys: &FleetKeys,
        agents: usize,
        rate_hz: f64,
    ) -> anyhow::Result<Self> {
        let mut sessions = Vec::with_capacity(agents);
        for _ in 0..agents {
            sessions.push(client(coord_ep).await?);
        }
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let period = Duration::from_secs_f64(1.0 / rate_hz.max(0.1));
        let mut tasks = vec![];
        for (i, s) in sessions.iter().enumerate() {
            let id = AgentId::new(format!("sim-{i:03}"))?;
            let key = keys.agent(&id, AgentKey::Status);
            let token = s
                .liveliness()
                .declare_token(keys.agent(&id, AgentKey::Alive))
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let publisher = s
                .declare_publisher(key)
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let stop = stop.clone();
            tasks.push(tokio::spawn(async move {
                let _token = token;
                let mut tick = tokio::time::interval(period);
                let mut seq = 0;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    tick.tick().await;
                    seq += 1;
                    if let Ok(bytes) = encode(&sim_status(&id, seq)) {
                        let _ = publisher.put(bytes).await;
                    }
                }
            }));
        }
        Ok(Self {
            tasks,
            stop,
            sessions,
        })
    }

    /// Stops the publishers and closes their sessions.
    async fn stop(self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for t in self.tasks {
            let _ = t.await;
        }
        for s in self.sessions {
            let _ = s.close().await;
        }
    }
}

/// The round trips under load, and the coordinator's CPU over them.
struct Loaded {
    status: Vec<f64>,
    raw: Vec<f64>,
    raw_same: Vec<f64>,
    status_bytes: usize,
    ratio: f64,
    ratio_same: f64,
    wall: f64,
    cpu: f64,
}

/// Under load the status reply carries every agent: compared for `seconds` with a raw get of
/// 64 bytes and with a raw get of the same size, alternating so that all three see the same
/// machine; the coordinator's CPU time over the same span.
async fn loaded_round_trips(
    s_coord: &zenoh::Session,
    s_echo: &zenoh::Session,
    status_key: &str,
    seconds: f64,
    coord_pid: u32,
) -> anyhow::Result<Loaded> {
    tokio::time::sleep(Duration::from_secs(2)).await;
    let c0 = cpu_seconds(coord_pid)?;
    let t0 = Instant::now();
    let (mut loaded, mut loaded_raw, mut loaded_raw_same) = (vec![], vec![], vec![]);
    let mut loaded_bytes = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        let (t, n) = round_trip(s_coord, status_key).await?;
        loaded.push(t);
        loaded_bytes = n;
        let (t, _) = round_trip(s_echo, ECHO_KEY).await?;
        loaded_raw.push(t);
        let (t, _) = round_trip(s_echo, &format!("{ECHO_KEY}?bytes={loaded_bytes}")).await?;
        loaded_raw_same.push(t);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let p50 = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        percentile(&v, 0.5).unwrap_or(f64::NAN)
    };
    let ratio = p50(&loaded) / p50(&loaded_raw);
    let ratio_same = p50(&loaded) / p50(&loaded_raw_same);
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(coord_pid)? - c0;
    Ok(Loaded {
        status: loaded,
        raw: loaded_raw,
        raw_same: loaded_raw_same,
        status_bytes: loaded_bytes,
        ratio,
        ratio_same,
        wall,
        cpu,
    })
}

/// The bench's JSON report.
fn runtime_report(b: &RuntimeBench, idle: Idle, load: Loaded) -> serde_json::Value {
    let cpu_pct = 100.0 * load.cpu / load.wall;
    json!({
        "bench": "runtime",
        "status_query": summary(idle.status),
        "status_reply_bytes": idle.status_bytes,
        "raw_zenoh_get": summary(idle.raw),
        "raw_reply_bytes": idle.raw_bytes,
        "status_over_raw_p50": idle.ratio_p50,
        "target_status_over_raw_p50": 1.5,
        "load": {
            "agents": b.agents,
            "rate_hz": b.rate_hz,
            "seconds": load.wall,
            "coordinator_cpu_pct_of_one_core": cpu_pct,
            "target_cpu_pct": 5.0,
            "status_query_under_load": summary(load.status),
            "status_reply_bytes_under_load": load.status_bytes,
            "raw_zenoh_get_under_load": summary(load.raw),
            "raw_zenoh_get_same_size_under_load": summary(load.raw_same),
            "status_over_raw_p50_under_load": load.ratio,
            "status_over_raw_same_size_p50_under_load": load.ratio_same,
        },
    })
}

pub async fn runtime(b: RuntimeBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-{}", std::process::id()));
    let (p1, p2) = (free_port()?, free_port()?);
    let (coord_ep, echo_ep) = (format!("tcp/127.0.0.1:{p1}"), format!("tcp/127.0.0.1:{p2}"));
    let mut group = ChildGroup::new();
    let coord_pid = spawn_coordinator(&mut group, &vigna, &coord_ep, None, &logs)?;
    spawn_echo_server(&mut group, &vigna, &echo_ep, &logs)?;
    let s_coord = client(&coord_ep).await?;
    let s_echo = client(&echo_ep).await?;
    let fleet = FleetId::new("demo")?;
    let keys = FleetKeys::new(&fleet);
    let status_key = keys.status();

    wait_until_answering(&s_coord, &s_echo, &status_key, &logs).await?;
    let idle = idle_round_trips(&s_coord, &s_echo, &status_key, b.queries).await?;
    // 100 simulated agents, each its own client session, publishing status at the rate.
    let sims = SimLoad::start(&coord_ep, &keys, b.agents, b.rate_hz).await?;
    let load = loaded_round_trips(&s_coord, &s_echo, &status_key, b.seconds, coord_pid).await?;
    sims.stop().await;
    let _ = s_coord.close().await;
    let _ = s_echo.close().await;
    group.stop_all(Duration::from_secs(3));
    let _ = std::fs::remove_dir_all(&logs);

    let out = runtime_report(&b, idle, load);
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}
