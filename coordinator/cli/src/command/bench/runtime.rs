//! `vigna bench runtime`: the status query's round trip against a raw zenoh `get`, and the
//! coordinator's CPU share while simulated agents publish status.

use super::*;

pub struct RuntimeBench {
    pub queries: usize,
    pub agents: usize,
    pub rate_hz: f64,
    pub seconds: f64,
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

    // The routers accept connections a moment before their queryables are declared.
    let ready = Instant::now();
    while round_trip(&s_coord, &status_key).await.is_err()
        || round_trip(&s_echo, ECHO_KEY).await.is_err()
    {
        if ready.elapsed() > Duration::from_secs(15) {
            anyhow::bail!(
                "the coordinator or the echo server did not answer within 15 s (logs in {})",
                logs.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Warm up both paths, then alternate so both see the same machine state.
    for _ in 0..200 {
        round_trip(&s_coord, &status_key).await?;
        round_trip(&s_echo, ECHO_KEY).await?;
    }
    let (mut st, mut raw) = (Vec::with_capacity(b.queries), Vec::with_capacity(b.queries));
    let (mut status_bytes, mut raw_bytes) = (0, 0);
    for _ in 0..b.queries {
        let (t, n) = round_trip(&s_coord, &status_key).await?;
        st.push(t);
        status_bytes = n;
        let (t, n) = round_trip(&s_echo, ECHO_KEY).await?;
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

    // 100 simulated agents, each its own client session, publishing status at the rate.
    let mut sessions = Vec::with_capacity(b.agents);
    for _ in 0..b.agents {
        sessions.push(client(&coord_ep).await?);
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let period = Duration::from_secs_f64(1.0 / b.rate_hz.max(0.1));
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
    tokio::time::sleep(Duration::from_secs(2)).await;
    let c0 = cpu_seconds(coord_pid)?;
    let t0 = Instant::now();
    // Under load the status reply carries every agent: compared with a raw get of 64 bytes and
    // with a raw get of the same size, alternating so that all three see the same machine.
    let (mut loaded, mut loaded_raw, mut loaded_raw_same) = (vec![], vec![], vec![]);
    let mut loaded_bytes = 0;
    while t0.elapsed().as_secs_f64() < b.seconds {
        let (t, n) = round_trip(&s_coord, &status_key).await?;
        loaded.push(t);
        loaded_bytes = n;
        let (t, _) = round_trip(&s_echo, ECHO_KEY).await?;
        loaded_raw.push(t);
        let (t, _) = round_trip(&s_echo, &format!("{ECHO_KEY}?bytes={loaded_bytes}")).await?;
        loaded_raw_same.push(t);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let p50 = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        percentile(&v, 0.5).unwrap_or(f64::NAN)
    };
    let loaded_ratio = p50(&loaded) / p50(&loaded_raw);
    let loaded_ratio_same = p50(&loaded) / p50(&loaded_raw_same);
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds(coord_pid)? - c0;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for t in tasks {
        let _ = t.await;
    }
    for s in sessions {
        let _ = s.close().await;
    }
    let _ = s_coord.close().await;
    let _ = s_echo.close().await;
    group.stop_all(Duration::from_secs(3));
    let _ = std::fs::remove_dir_all(&logs);

    let cpu_pct = 100.0 * cpu / wall;
    let out = json!({
        "bench": "runtime",
        "status_query": summary(st),
        "status_reply_bytes": status_bytes,
        "raw_zenoh_get": summary(raw),
        "raw_reply_bytes": raw_bytes,
        "status_over_raw_p50": ratio_p50,
        "target_status_over_raw_p50": 1.5,
        "load": {
            "agents": b.agents,
            "rate_hz": b.rate_hz,
            "seconds": wall,
            "coordinator_cpu_pct_of_one_core": cpu_pct,
            "target_cpu_pct": 5.0,
            "status_query_under_load": summary(loaded),
            "status_reply_bytes_under_load": loaded_bytes,
            "raw_zenoh_get_under_load": summary(loaded_raw),
            "raw_zenoh_get_same_size_under_load": summary(loaded_raw_same),
            "status_over_raw_p50_under_load": loaded_ratio,
            "status_over_raw_same_size_p50_under_load": loaded_ratio_same,
        },
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}
