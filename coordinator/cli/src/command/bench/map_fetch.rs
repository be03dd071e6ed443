//! `vigna bench map-fetch`: a real coordinator's built map fetched at once by many agent
//! sessions, each decoding it and checking its hash; one agent alone, the raw transfer and each
//! codec step, and a larger estate.

use super::*;

pub struct MapFetchBench {
    pub agents: usize,
    pub rounds: usize,
    pub density_per_m2: f64,
    pub estate_scale: f64,
}

/// One agent's fetch of `key`, as an agent does it (`vigna_net::fetch_map`: `get`, decode, the
/// hash checked over the received bytes). Its time, s.
async fn fetch_verified(session: zenoh::Session, key: String, t0: Instant) -> anyhow::Result<f64> {
    vigna_net::fetch_map(&session, &key, Duration::from_secs(10))
        .await
        .map_err(anyhow::Error::msg)?;
    Ok(t0.elapsed().as_secs_f64())
}

/// A raw `get` of `selector`, the payload taken as one buffer (`to_bytes`), nothing decoded. s.
async fn fetch_raw(session: zenoh::Session, selector: String, t0: Instant) -> anyhow::Result<f64> {
    let replies = session
        .get(&selector)
        .timeout(Duration::from_secs(10))
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let reply = replies
        .recv_async()
        .await
        .map_err(|_| anyhow::anyhow!("nobody answered {selector}"))?;
    let n = reply
        .result()
        .map(|s| s.payload().to_bytes().len())
        .map_err(|_| anyhow::anyhow!("{selector}: error reply"))?;
    if n == 0 {
        anyhow::bail!("{selector}: empty reply");
    }
    Ok(t0.elapsed().as_secs_f64())
}

/// Every session fetches at once with `f`, `rounds` times after one warm-up round: the time
/// until all of them hold it (µs, one per round) and each one's time (µs).
async fn rounds_of<F, Fut>(
    sessions: &[zenoh::Session],
    rounds: usize,
    f: F,
) -> anyhow::Result<(Vec<f64>, Vec<f64>)>
where
    F: Fn(zenoh::Session, Instant) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<f64>> + Send + 'static,
{
    let (mut all, mut each) = (Vec::new(), Vec::new());
    for round in 0..=rounds {
        let t0 = Instant::now();
        let mut set = tokio::task::JoinSet::new();
        for s in sessions {
            set.spawn(f(s.clone(), t0));
        }
        let mut times = Vec::with_capacity(sessions.len());
        while let Some(r) = set.join_next().await {
            times.push(r.map_err(|e| anyhow::anyhow!("{e}"))??);
        }
        if round > 0 {
            all.push(t0.elapsed().as_secs_f64() * 1e6);
            each.extend(times.iter().map(|t| t * 1e6));
        }
    }
    Ok((all, each))
}

/// Median wall time (µs) of `f` over `n` runs.
fn median_us(n: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    percentile(&v, 0.5).unwrap_or(f64::NAN)
}

/// The Barolo parcel scaled by `k` in each direction about its origin: rows (count and
/// length), their centre, the terrain's extent and the home, so a larger estate of the same
/// shape.
fn scaled_estate(k: f64) -> vigna_domain::ScenarioSpec {
    let mut spec = vigna_domain::ScenarioSpec::barolo();
    let (lat0, lon0) = (spec.origin.lat_deg, spec.origin.lon_deg);
    for p in &mut spec.boundary {
        *p = [lat0 + (p[0] - lat0) * k, lon0 + (p[1] - lon0) * k];
    }
    spec.name = format!("barolo-x{k}");
    spec.rows.count = ((spec.rows.count as f64) * k).round() as usize;
    spec.rows.length_m *= k;
    spec.rows.center = [spec.rows.center[0] * k, spec.rows.center[1] * k];
    spec.terrain.extent_m *= k;
    spec.home = [spec.home[0] * k, spec.home[1] * k];
    spec
}

/// The bench's fleet file in `logs`: no vehicles, the map density, and the scaled estate's
/// scenario (written beside it) when the estate is scaled.
fn write_fleet_file(
    logs: &std::path::Path,
    b: &MapFetchBench,
) -> anyhow::Result<std::path::PathBuf> {
    let fleet_file = logs.join("fleet.toml");
    let mut fleet = format!(
        "fleet = \"bench\"\nwait_for_fleet_s = 0.0\nmap_density_per_m2 = {:?}\n",
        b.density_per_m2
    );
    if b.estate_scale != 1.0 {
        let scenario = logs.join("estate.toml");
        std::fs::write(&scenario, scaled_estate(b.estate_scale).to_toml())?;
        fleet.push_str(&format!(
            "scenario = {:?}\n",
            scenario.display().to_string()
        ));
    }
    std::fs::write(&fleet_file, fleet)?;
    Ok(fleet_file)
}

/// Waits (up to 600 s) for the built map (version 2; the prior map is version 1); stops the
/// group if none comes. Its version, and the seconds it took.
async fn wait_for_built_map(
    watcher: &zenoh::Session,
    keys: &FleetKeys,
    group: &mut ChildGroup,
    logs: &std::path::Path,
) -> anyhow::Result<(u64, f64)> {
    let t_build = Instant::now();
    let version = loop {
        let mission: Option<vigna_wire::messages::MissionStatus> =
            vigna_net::get_one(watcher, &keys.mission(), Duration::from_secs(2))
                .await
                .unwrap_or(None);
        if let Some(v) = mission.and_then(|m| m.map_version).filter(|v| *v >= 2) {
            break v;
        }
        if t_build.elapsed() > Duration::from_secs(600) {
            group.stop_all(Duration::from_secs(3));
            anyhow::bail!("no built map within 600 s (logs in {})", logs.display());
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    Ok((version, t_build.elapsed().as_secs_f64()))
}

/// `n` client sessions on `endpoint`, opened one after the other.
async fn clients(endpoint: &str, n: usize) -> anyhow::Result<Vec<zenoh::Session>> {
    let mut sessions = Vec::with_capacity(n);
    for _ in 0..n {
        sessions.push(client(endpoint).await?);
    }
    Ok(sessions)
}

/// The map's encoded bytes as served on `key`.
async fn map_payload(watcher: &zenoh::Session, key: &str) -> anyhow::Result<Vec<u8>> {
    let replies = watcher
        .get(key)
        .timeout(Duration::from_secs(10))
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let reply = replies
        .recv_async()
        .await
        .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
    reply
        .result()
        .map(|s| s.payload().to_bytes().into_owned())
        .map_err(|_| anyhow::anyhow!("{key}: error reply"))
}

/// The fetch times (µs): verified by the agents' sessions, and raw through the echo server.
struct Fetches {
    all: Vec<f64>,
    each: Vec<f64>,
    alone: Vec<f64>,
    raw_all: Vec<f64>,
    raw_alone: Vec<f64>,
}

/// The agents' fetch of `key`, all at once and one alone; then the same `bytes` through a
/// queryable that does nothing else: the transfer alone.
async fn time_fetches(
    sessions: &[zenoh::Session],
    echo_sessions: &[zenoh::Session],
    key: &str,
    bytes: usize,
    rounds: usize,
) -> anyhow::Result<Fetches> {
    let (all, each) = rounds_of(sessions, rounds, |s, t0| {
        fetch_verified(s, key.to_owned(), t0)
    })
    .await?;
    let (_, alone) = rounds_of(&sessions[..1], rounds, |s, t0| {
        fetch_verified(s, key.to_owned(), t0)
    })
    .await?;
    let raw_sel = format!("{ECHO_KEY}?bytes={bytes}");
    let (raw_all, _) = rounds_of(echo_sessions, rounds, |s, t0| {
        fetch_raw(s, raw_sel.clone(), t0)
    })
    .await?;
    let (_, raw_alone) = rounds_of(&echo_sessions[..1], rounds, |s, t0| {
        fetch_raw(s, raw_sel.clone(), t0)
    })
    .await?;
    Ok(Fetches {
        all,
        each,
        alone,
        raw_all,
        raw_alone,
    })
}

/// The codec's steps on the fetched bytes, in this process (one core), beside the raw
/// transfer's times.
fn codec_breakdown(
    payload: &[u8],
    rounds: usize,
    raw_alone: Vec<f64>,
    raw_all: Vec<f64>,
) -> anyhow::Result<serde_json::Value> {
    let m: vigna_wire::messages::MapResource = vigna_wire::decode(payload)?;
    let n = rounds.max(5);
    Ok(json!({
        "encode_us": median_us(n, || { let _ = vigna_wire::encode(&m); }),
        "decode_us": median_us(n, || { let _ = vigna_wire::decode::<vigna_wire::messages::MapResource>(payload); }),
        "hash_reencoded_us": median_us(n, || { let _ = vigna_wire::map_hash(&m.map); }),
        "hash_of_received_bytes_us": median_us(n, || { let _ = vigna_net::map_fetch::content_hash(payload, &m); }),
        "check_content_us": median_us(n, || { let _ = vigna_agents::map_cache::check_content(&m.map); }),
        "raw_get_one_alone": summary(raw_alone),
        "raw_get_all_agents": summary(raw_all),
    }))
}

/// A coordinator process builds the Barolo map (no vehicles, so the mission stops there) and
/// serves it; `agents` client sessions then fetch it all at once, `rounds` times; one session
/// alone fetches it `rounds` times; the same sizes through a raw queryable give the transfer
/// alone; the codec's steps are timed in this process on the fetched bytes.
pub async fn map_fetch(b: MapFetchBench) -> anyhow::Result<()> {
    let vigna = vigna_exe()?;
    let logs = std::env::temp_dir().join(format!("vigna-bench-map-{}", std::process::id()));
    std::fs::create_dir_all(&logs).map_err(|e| anyhow::anyhow!("{}: {e}", logs.display()))?;
    let fleet_file = write_fleet_file(&logs, &b)?;
    let (ep, echo_ep) = (
        format!("tcp/127.0.0.1:{}", free_port()?),
        format!("tcp/127.0.0.1:{}", free_port()?),
    );
    let mut group = ChildGroup::new();
    spawn_coordinator(&mut group, &vigna, &ep, Some(&fleet_file), &logs)?;
    spawn_echo_server(&mut group, &vigna, &echo_ep, &logs)?;
    let watcher = client(&ep).await?;
    let keys = FleetKeys::new(&FleetId::new("bench")?);
    let (version, build_s) = wait_for_built_map(&watcher, &keys, &mut group, &logs).await?;
    let key = keys.map(version);
    let sessions = clients(&ep, b.agents).await?;
    let echo_sessions = clients(&echo_ep, b.agents).await?;
    let payload = map_payload(&watcher, &key).await?;
    let bytes = payload.len();

    let f = time_fetches(&sessions, &echo_sessions, &key, bytes, b.rounds).await?;
    let breakdown = codec_breakdown(&payload, b.rounds, f.raw_alone, f.raw_all)?;
    for s in sessions.into_iter().chain(echo_sessions) {
        let _ = s.close().await;
    }
    let _ = watcher.close().await;
    group.stop_all(Duration::from_secs(3));
    let _ = std::fs::remove_dir_all(&logs);
    let out = json!({
        "bench": "map-fetch",
        "map_version": version,
        "map_bytes": bytes,
        "density_per_m2": b.density_per_m2,
        "estate_scale": b.estate_scale,
        "map_build_s": build_s,
        "agents": b.agents,
        "rounds": b.rounds,
        "all_agents_verified": summary(f.all),
        "each_agent_verified_in_a_round": summary(f.each),
        "one_agent_alone_verified": summary(f.alone),
        "breakdown": breakdown,
        "target_one_agent_alone_us": 10_000,
        "target_all_agents_us": if bytes > 8 << 20 { 500_000 } else { 50_000 },
    });
    println!("{}", vigna_wire::json::to_string_pretty(&out)?);
    Ok(())
}
