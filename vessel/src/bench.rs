//! `vessel bench`: the headline figures, each measured against a baseline in the same run and
//! reported as `ratio` = baseline time / our time (bigger is better). `--json` prints one
//! object per row. BENCHMARKS.md records the table and the command that made it.
//!
//! Rows:
//! - `sim_10_vessels_warp_max`: simulated seconds per wall second for 10 vessels at `--warp
//!   max` with their full services (own Zenoh session each, telemetry over TCP to a shore
//!   subscriber), against the same 10 hulls stepped bare (physics only, no services).
//! - `sim_1_vessel_render`: simulated seconds per wall second for one vessel whose cameras
//!   are rendered and run through the pixel pipeline, against the same with detections drawn
//!   from the world.
//! - `telemetry_latency_vessel_gs_ws`: a simulated vessel's `state` from its publish stamp to
//!   a WebSocket client of a ground-station process, against a bare Zenoh put → subscriber
//!   delivery of the same payload between two sessions on loopback.
//! - `codec_state_round_trip`: encode + decode of a `state` envelope through `shared::codec`
//!   (which refuses NaN by reading its output back), against plain serde_json.
//! - `allocation_sqp_clarabel`: one control step's allocation (eq. 13-16: SQP, each QP by the
//!   reused Clarabel solver) over a slowly varying demand, against the unconstrained
//!   pseudo-inverse of the extended thrust configuration matrix for the same demands.
//! - `control_step`: tracking law (eq. 7) + allocation + inverse propeller model (eq. 17),
//!   against the same with the pseudo-inverse allocation.
//! - `ukf_predict_imu_update` and `ukf_gps_update`: the navigation filter on a recorded sensor
//!   sequence (15 states, 31 sigma points), against filterpy's UKF with the same models on
//!   the same readings, timed by `vessel/tests/data/make_ukf_reference.py --time` (run with
//!   `python3` when it and filterpy are installed; otherwise the baseline is reported missing).
//! - `vision_sparse_frame_1280x720`: the sparse vision pass against classifying every pixel;
//!   beside the ratio of the medians, the median of each frame's own ratio of the two passes
//!   (`paired_ratio_median`), which a slow spell of the machine moves less.
//! - `grid_update_per_camera_frame`: one camera's eq. 43-46 update of the grid, against the
//!   same cases evaluated for every cell.
//! - `dstar_lite_replan_400x400_refined` and `_new_on_path`: D* Lite's replan after a local map
//!   change (a known buoy re-estimated; a new buoy on the plan) against A* from scratch (the
//!   `pathfinding` crate over the same transitions) on the changed grid.
//! - `dstar_lite_initial_1000x1000`: the first plan across 250 m against the same A*.
//! - `acoustic_ping_4ch_500khz`: one ping window from raw samples to a fix, against a
//!   time-domain cross-correlation of the raw samples at every lag.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use futures::StreamExt;
use serde_json::{Value, json};
use shared::bus::ZenohArgs;
use shared::codec::{Envelope, decode, encode, wall_clock_ns};
use shared::geodesy::{Geodetic, LocalNed};

use crate::config::VesselConfig;
use crate::services::fleet::{PHYSICS_DT_S, state_message};
use crate::services::{FleetOptions, Warp, run_fleet};
use crate::sim::world::{SimVessel, World, WorldSpec};

/// `vessel bench` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// One JSON object per row.
    #[arg(long)]
    pub json: bool,
    /// The ground-station binary for the latency row; by default the one beside this binary.
    #[arg(long)]
    pub ground_station: Option<PathBuf>,
    /// Simulated seconds for the fleet row.
    #[arg(long, default_value_t = 1800.0)]
    pub sim_seconds: f64,
    /// Latency samples per path.
    #[arg(long, default_value_t = 500)]
    pub samples: usize,
    /// Run only the rows whose names start with this (e.g. `dstar`, `vision`).
    #[arg(long)]
    pub only: Option<String>,
}

/// One row of the table.
#[derive(Debug, Clone)]
pub struct Row {
    /// What is measured.
    pub name: &'static str,
    /// Our figures, units in the names.
    pub figures: Vec<(&'static str, f64)>,
    /// The baseline's name.
    pub baseline: &'static str,
    /// The baseline's figures.
    pub baseline_figures: Vec<(&'static str, f64)>,
    /// Baseline time / our time.
    pub ratio: f64,
}

impl Row {
    /// The row as one JSON object.
    pub fn to_json(&self) -> Value {
        let mut o = serde_json::Map::new();
        o.insert("name".into(), json!(self.name));
        for (k, v) in &self.figures {
            o.insert((*k).into(), json!(v));
        }
        let mut b = serde_json::Map::new();
        b.insert("name".into(), json!(self.baseline));
        for (k, v) in &self.baseline_figures {
            b.insert((*k).into(), json!(v));
        }
        o.insert("baseline".into(), Value::Object(b));
        o.insert("ratio".into(), json!(self.ratio));
        Value::Object(o)
    }
}

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Simulated seconds per wall second of 10 vessels at warp max, with services vs bare physics.
pub async fn sim_fleet_row(sim_seconds: f64) -> anyhow::Result<Row> {
    const VESSELS: usize = 10;
    let spec = WorldSpec::default_world();
    let config = VesselConfig::default();

    let steps = (sim_seconds / PHYSICS_DT_S).round() as u64;
    let sims = (0..VESSELS)
        .map(|i| SimVessel::new(config.hull, config.thrusters, spec.spawn(i)))
        .collect();
    let mut world = World::new(spec.clone(), sims, 1);
    let frame = LocalNed::new(Geodetic::from(spec.file().datum));
    let start = Instant::now();
    let mut checksum = 0.0;
    for step in 0..steps {
        world.step(PHYSICS_DT_S);
        if step % 10 == 0 {
            // The bare loop still forms each state message, so only the services differ.
            for v in world.vessels() {
                checksum += state_message(v, world.environment().current_ned(), &frame).speed_mps;
            }
        }
    }
    let bare_s = start.elapsed().as_secs_f64();
    std::hint::black_box(checksum);

    // A shore subscriber, so telemetry really crosses TCP.
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let shore =
        shared::bus::open(ZenohArgs::loopback(vec![endpoint.clone()], vec![]).config(&[])?).await?;
    let received = Arc::new(AtomicU64::new(0));
    let counter = received.clone();
    let _sub = shore
        .declare_subscriber(shared::keys::ALL)
        .callback(move |_| {
            counter.fetch_add(1, Ordering::Relaxed);
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let mut options = FleetOptions::new(VESSELS);
    options.warp = Warp::Max;
    options.duration_s = Some(sim_seconds);
    options.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    // Let every vessel's link to the shore come up before timing.
    let report = run_fleet(options, Arc::new(AtomicBool::new(false))).await?;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let delivered = received.load(Ordering::Relaxed) as f64;
    shore.close().await.map_err(|e| anyhow!("{e}"))?;

    let ours_rtf = report.sim_time_s / report.wall_time_s;
    let bare_rtf = sim_seconds / bare_s;
    Ok(Row {
        name: "sim_10_vessels_warp_max",
        figures: vec![
            ("realtime_factor", ours_rtf),
            ("wall_s", report.wall_time_s),
            (
                "messages_per_wall_s",
                report.messages as f64 / report.wall_time_s,
            ),
            (
                "delivered_fraction",
                delivered / report.messages.max(1) as f64,
            ),
        ],
        baseline: "same_10_hulls_physics_only",
        baseline_figures: vec![("realtime_factor", bare_rtf), ("wall_s", bare_s)],
        ratio: bare_s / report.wall_time_s * (report.sim_time_s / sim_seconds),
    })
}

/// Simulated seconds per wall second of one vessel whose cameras are rendered and run through
/// the pixel pipeline (`--vision render`: the four cameras take turns, one frame per 5 Hz
/// detection period), against the same vessel with detections drawn from the world.
pub async fn sim_render_row(sim_seconds: f64) -> anyhow::Result<Row> {
    use crate::sim::cameras::VisionMode;
    let run = |vision: VisionMode| async move {
        let mut options = FleetOptions::new(1);
        options.warp = Warp::Max;
        options.duration_s = Some(sim_seconds);
        options.vision = vision;
        options.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![]);
        run_fleet(options, Arc::new(AtomicBool::new(false))).await
    };
    let drawn = run(VisionMode::Detections).await?;
    let rendered = run(VisionMode::Render).await?;
    let rtf = |r: &crate::services::FleetReport| r.sim_time_s / r.wall_time_s;
    Ok(Row {
        name: "sim_1_vessel_render",
        figures: vec![
            ("realtime_factor", rtf(&rendered)),
            ("wall_s", rendered.wall_time_s),
            ("rendered_frames_per_sim_s", 5.0),
        ],
        baseline: "same_vessel_detections_drawn",
        baseline_figures: vec![
            ("realtime_factor", rtf(&drawn)),
            ("wall_s", drawn.wall_time_s),
        ],
        ratio: drawn.wall_time_s / rendered.wall_time_s,
    })
}

/// Latency of `state` from a simulated vessel through a ground-station process to a WebSocket.
pub async fn latency_row(ground_station: &std::path::Path, samples: usize) -> anyhow::Result<Row> {
    if !ground_station.is_file() {
        bail!(
            "ground-station binary not found at {} (build it with `cargo build --release -p ground-station`, \
             or pass --ground-station PATH)",
            ground_station.display()
        );
    }
    // Baseline: a bare put -> subscriber between two sessions on loopback.
    let baseline_ms = bare_zenoh_latency_ms(samples).await?;

    let zport = free_port()?;
    let hport = free_port()?;
    let mut gs = tokio::process::Command::new(ground_station)
        .args([
            "--listen",
            &format!("tcp/127.0.0.1:{zport}"),
            "--http",
            &format!("127.0.0.1:{hport}"),
            "--operator-token",
            "bench",
        ])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", ground_station.display()))?;

    let mut options = FleetOptions::new(1);
    options.warp = Warp::Factor(1.0);
    let mut config = VesselConfig::default();
    config.rates.state_hz = 50.0;
    options.settings = config.validate()?;
    options.zenoh = ZenohArgs::loopback(
        vec!["tcp/127.0.0.1:0".into()],
        vec![format!("tcp/127.0.0.1:{zport}")],
    );
    let stop = Arc::new(AtomicBool::new(false));
    let fleet = tokio::spawn(run_fleet(options, stop.clone()));

    let url = format!("ws://127.0.0.1:{hport}/ws");
    let deadline = Instant::now() + Duration::from_secs(20);
    let (mut ws, _) = loop {
        match tokio_tungstenite::connect_async(url.as_str()).await {
            Ok(c) => break c,
            Err(e) if Instant::now() > deadline => bail!("connecting to {url}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    };
    let mut latencies_ms = Vec::with_capacity(samples);
    let warmup = 20;
    let mut seen = 0usize;
    let deadline = Instant::now() + Duration::from_secs(120);
    while latencies_ms.len() < samples && Instant::now() < deadline {
        let Ok(Some(msg)) = tokio::time::timeout(Duration::from_secs(5), ws.next()).await else {
            bail!("no telemetry on {url}");
        };
        let text = match msg? {
            tokio_tungstenite::tungstenite::Message::Text(t) => t,
            _ => continue,
        };
        let now = wall_clock_ns();
        let frame: Value = serde_json::from_str(&text)?;
        if frame["type"] != "telemetry" || frame["topic"] != "state" {
            continue;
        }
        seen += 1;
        if seen <= warmup {
            continue;
        }
        let sent = frame["msg"]["sent_ns"].as_i64().context("sent_ns")?;
        latencies_ms.push((now - sent) as f64 / 1e6);
    }
    stop.store(true, Ordering::Relaxed);
    fleet.await??;
    let _ = gs.kill().await;
    latencies_ms.sort_by(f64::total_cmp);
    let (p50, p99) = (
        percentile(&latencies_ms, 0.5),
        percentile(&latencies_ms, 0.99),
    );
    let (b50, b99) = (
        percentile(&baseline_ms, 0.5),
        percentile(&baseline_ms, 0.99),
    );
    Ok(Row {
        name: "telemetry_latency_vessel_gs_ws",
        figures: vec![
            ("p50_ms", p50),
            ("p99_ms", p99),
            ("samples", latencies_ms.len() as f64),
        ],
        baseline: "bare_zenoh_put_to_subscriber",
        baseline_figures: vec![
            ("p50_ms", b50),
            ("p99_ms", b99),
            ("samples", baseline_ms.len() as f64),
        ],
        ratio: b50 / p50,
    })
}

async fn bare_zenoh_latency_ms(samples: usize) -> anyhow::Result<Vec<f64>> {
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let a =
        shared::bus::open(ZenohArgs::loopback(vec![endpoint.clone()], vec![]).config(&[])?).await?;
    let b = shared::bus::open(
        ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]).config(&[])?,
    )
    .await?;
    let sub = b
        .declare_subscriber("bench/latency")
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let publisher = a
        .declare_publisher("bench/latency")
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // Same payload size as a state envelope.
    let filler = "x".repeat(520);
    let mut out = Vec::with_capacity(samples);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    let mut sent_count = 0usize;
    while out.len() < samples && Instant::now() < deadline {
        tick.tick().await;
        publisher
            .put(format!("{} {filler}", wall_clock_ns()))
            .await
            .map_err(|e| anyhow!("{e}"))?;
        sent_count += 1;
        // Wait for this sample's delivery before the next put, as the telemetry path does at
        // 50 Hz; the first 20 warm the link up.
        if let Ok(Ok(s)) = tokio::time::timeout(Duration::from_millis(15), sub.recv_async()).await {
            let now = wall_clock_ns();
            let text = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
            let sent = text.split(' ').next().and_then(|t| t.parse::<i64>().ok());
            if let (Some(sent), true) = (sent, sent_count > 20) {
                out.push((now - sent) as f64 / 1e6);
            }
        }
    }
    a.close().await.map_err(|e| anyhow!("{e}"))?;
    b.close().await.map_err(|e| anyhow!("{e}"))?;
    out.sort_by(f64::total_cmp);
    Ok(out)
}

/// Encode + decode of a state envelope, ours against plain serde_json.
pub fn codec_row(iterations: usize) -> anyhow::Result<Row> {
    let spec = WorldSpec::default_world();
    let config = VesselConfig::default();
    let v = SimVessel::new(config.hull, config.thrusters, spec.spawn(0));
    let frame = LocalNed::new(Geodetic::from(spec.file().datum));
    let env = Envelope::new(1, 2, 3, state_message(&v, (0.1, 0.0), &frame));
    let time = |f: &dyn Fn() -> anyhow::Result<()>| -> anyhow::Result<Vec<f64>> {
        let mut t = Vec::with_capacity(iterations);
        for _ in 0..iterations {
            let s = Instant::now();
            f()?;
            t.push(s.elapsed().as_secs_f64() * 1e6);
        }
        t.sort_by(f64::total_cmp);
        Ok(t)
    };
    let ours = time(&|| {
        let bytes = encode(&env)?;
        let back = decode::<shared::messages::VesselState>(&bytes)?;
        std::hint::black_box(back);
        Ok(())
    })?;
    let plain = time(&|| {
        let bytes = serde_json::to_vec(&env)?;
        let back: Envelope<shared::messages::VesselState> = serde_json::from_slice(&bytes)?;
        std::hint::black_box(back);
        Ok(())
    })?;
    let (m, p) = (percentile(&ours, 0.5), percentile(&ours, 0.99));
    let (bm, bp) = (percentile(&plain, 0.5), percentile(&plain, 0.99));
    Ok(Row {
        name: "codec_state_round_trip",
        figures: vec![("median_us", m), ("p99_us", p)],
        baseline: "serde_json_unchecked",
        baseline_figures: vec![("median_us", bm), ("p99_us", bp)],
        ratio: bm / m,
    })
}

/// A slowly varying demand τ(t) sampled at 20 Hz, like station keeping in gusts produces.
fn demand(step: usize) -> [f64; 3] {
    let t = step as f64 * 0.05;
    [
        150.0 + 100.0 * (0.3 * t).sin(),
        60.0 * (0.2 * t).sin(),
        200.0 * (0.25 * t).sin(),
    ]
}

/// The unconstrained baseline: τ = B_e u with u = [F_L cos α_L, F_L sin α_L, F_R cos α_R,
/// F_R sin α_R] and B_e constant, so u = B_e⁺ τ; forces and angles are read off u.
struct PseudoInverse {
    pinv: nalgebra::Matrix4x3<f64>,
}

impl PseudoInverse {
    fn new(geometry: &[crate::allocation::ThrusterGeometry; 2]) -> Self {
        let mut be = nalgebra::Matrix3x4::zeros();
        for (i, t) in geometry.iter().enumerate() {
            be[(0, 2 * i)] = 1.0;
            be[(1, 2 * i + 1)] = 1.0;
            be[(2, 2 * i)] = -t.position_y_m;
            be[(2, 2 * i + 1)] = t.position_x_m;
        }
        let pinv = be.transpose()
            * (be * be.transpose())
                .try_inverse()
                .unwrap_or_else(nalgebra::Matrix3::identity);
        Self { pinv }
    }

    fn allocate(&self, tau: [f64; 3]) -> ([f64; 2], [f64; 2]) {
        let u = self.pinv * nalgebra::Vector3::from(tau);
        let f = [u[0].hypot(u[1]), u[2].hypot(u[3])];
        let a = [u[1].atan2(u[0]), u[3].atan2(u[2])];
        (f, a)
    }
}

fn timed_percentiles(mut samples_us: Vec<f64>) -> (f64, f64) {
    samples_us.sort_by(f64::total_cmp);
    (percentile(&samples_us, 0.5), percentile(&samples_us, 0.99))
}

/// Allocation per control step: SQP with Clarabel against the pseudo-inverse.
pub fn allocation_row(steps: usize) -> anyhow::Result<Row> {
    use crate::allocation::{AllocationConfig, ThrustAllocator, ThrusterGeometry};
    let config = VesselConfig::default();
    let geometry = config
        .thrusters
        .map(|t| ThrusterGeometry::from_config(&t, 0.05));
    let mut sqp = ThrustAllocator::new(geometry, AllocationConfig::default())?;
    let pinv = PseudoInverse::new(&geometry);
    let mut ours = Vec::with_capacity(steps);
    let mut base = Vec::with_capacity(steps);
    let mut iterations = 0u64;
    let mut qp_iterations = 0u64;
    for step in 0..steps {
        let tau = demand(step);
        let s = Instant::now();
        let out = std::hint::black_box(sqp.allocate(tau));
        ours.push(s.elapsed().as_secs_f64() * 1e6);
        iterations += u64::from(out.iterations);
        qp_iterations += u64::from(out.qp_iterations);
        let s = Instant::now();
        std::hint::black_box(pinv.allocate(std::hint::black_box(tau)));
        base.push(s.elapsed().as_secs_f64() * 1e6);
    }
    let (m, p) = timed_percentiles(ours);
    let (bm, bp) = timed_percentiles(base);
    Ok(Row {
        name: "allocation_sqp_clarabel",
        figures: vec![
            ("median_us", m),
            ("p99_us", p),
            ("sqp_iterations_mean", iterations as f64 / steps as f64),
            ("ip_iterations_mean", qp_iterations as f64 / steps as f64),
        ],
        baseline: "unconstrained_pseudo_inverse",
        baseline_figures: vec![("median_us", bm), ("p99_us", bp)],
        ratio: bm / m,
    })
}

/// The whole control step: tracking law, allocation, inverse propeller model.
pub fn control_step_row(steps: usize) -> anyhow::Result<Row> {
    use crate::allocation::{AllocationConfig, ThrustAllocator, ThrusterGeometry};
    use crate::control::{PlanarMotion, TrackingConfig, TrackingController};
    use crate::thrust::PropellerModel;
    let config = VesselConfig::default();
    let controller = TrackingController::new(&config.hull, &TrackingConfig::default(), 0.05)?;
    let geometry = config
        .thrusters
        .map(|t| ThrusterGeometry::from_config(&t, 0.05));
    let mut sqp = ThrustAllocator::new(geometry, AllocationConfig::default())?;
    let pinv = PseudoInverse::new(&geometry);
    let props = config.thrusters.map(|t| PropellerModel::new(t.propeller));
    let reference = PlanarMotion::default();
    let state_at = |step: usize| {
        let t = step as f64 * 0.05;
        PlanarMotion {
            q: nalgebra::Vector3::new(
                0.5 * (0.1 * t).sin(),
                0.4 * (0.13 * t).cos(),
                0.05 * (0.07 * t).sin(),
            ),
            q_dot: nalgebra::Vector3::new(
                0.05 * (0.1 * t).cos(),
                -0.05 * (0.13 * t).sin(),
                0.0035 * (0.07 * t).cos(),
            ),
        }
    };
    let mut ours = Vec::with_capacity(steps);
    let mut base = Vec::with_capacity(steps);
    let mut qp_iterations = 0u64;
    for step in 0..steps {
        let state = state_at(step);
        let s = Instant::now();
        let tau = controller.control(&state, &reference, &nalgebra::Vector3::zeros());
        let out = sqp.allocate([tau.x, tau.y, tau.z]);
        qp_iterations += u64::from(out.qp_iterations);
        let w: [f64; 2] =
            std::array::from_fn(|i| props[i].speed_for_thrust(out.forces_n[i], 0.3).speed_radps);
        std::hint::black_box(w);
        ours.push(s.elapsed().as_secs_f64() * 1e6);
        let s = Instant::now();
        let tau = controller.control(&state, &reference, &nalgebra::Vector3::zeros());
        let (f, _) = pinv.allocate([tau.x, tau.y, tau.z]);
        let w: [f64; 2] = std::array::from_fn(|i| props[i].speed_for_thrust(f[i], 0.3).speed_radps);
        std::hint::black_box(w);
        base.push(s.elapsed().as_secs_f64() * 1e6);
    }
    let (m, p) = timed_percentiles(ours);
    let (bm, bp) = timed_percentiles(base);
    Ok(Row {
        name: "control_step",
        figures: vec![
            ("median_us", m),
            ("p99_us", p),
            ("ip_iterations_mean", qp_iterations as f64 / steps as f64),
        ],
        baseline: "control_step_with_pseudo_inverse",
        baseline_figures: vec![("median_us", bm), ("p99_us", bp)],
        ratio: bm / m,
    })
}

/// The filterpy baseline's timings of `sequence`, or why there are none.
fn filterpy_timings(sequence: &Value) -> Result<Value, String> {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/make_ukf_reference.py");
    if !script.exists() {
        return Err(format!("{} not found", script.display()));
    }
    let file = std::env::temp_dir().join(format!("ukf-bench-{}.json", std::process::id()));
    std::fs::write(&file, sequence.to_string()).map_err(|e| e.to_string())?;
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg("--time")
        .arg(&file)
        .output();
    let _ = std::fs::remove_file(&file);
    let out = out.map_err(|e| format!("python3: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "python3 {} --time failed (is filterpy installed?): {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
}

/// The navigation filter's steps on a recorded sequence, against filterpy on the same one.
pub fn ukf_rows(passes: usize) -> anyhow::Result<[Row; 2]> {
    use crate::estimation::sequence::{feed, record};
    let sequence = record(20.0, 11)?;
    let (config, world) = (VesselConfig::default(), WorldSpec::default_world());
    let (mut imu_us, mut gps_us) = (Vec::new(), Vec::new());
    for _ in 0..passes {
        let mut nav = sequence.started_navigator(&config, &world);
        for r in &sequence.readings {
            let s = Instant::now();
            feed(&mut nav, r);
            let us = s.elapsed().as_secs_f64() * 1e6;
            if r.imu.is_some() {
                imu_us.push(us);
            } else if r.gps.is_some() {
                gps_us.push(us);
            }
        }
        std::hint::black_box(nav.estimate().map(|(x, _)| x[0]));
    }
    let (im, ip) = timed_percentiles(imu_us);
    let (gm, gp) = timed_percentiles(gps_us);
    let (imu_base, gps_base, ir, gr) = match filterpy_timings(&sequence.to_json(&config, &world)) {
        Ok(b) => {
            let f = |k: &str| b[k].as_f64().unwrap_or(f64::NAN);
            (
                vec![
                    ("median_us", f("imu_median_us")),
                    ("p99_us", f("imu_p99_us")),
                ],
                vec![
                    ("median_us", f("gps_median_us")),
                    ("p99_us", f("gps_p99_us")),
                ],
                f("imu_median_us") / im,
                f("gps_median_us") / gm,
            )
        }
        Err(why) => {
            eprintln!("ukf rows: no filterpy baseline: {why}");
            (vec![], vec![], f64::NAN, f64::NAN)
        }
    };
    Ok([
        Row {
            name: "ukf_predict_imu_update",
            figures: vec![("median_us", im), ("p99_us", ip)],
            baseline: "filterpy_same_models",
            baseline_figures: imu_base,
            ratio: ir,
        },
        Row {
            name: "ukf_gps_update",
            figures: vec![("median_us", gm), ("p99_us", gp)],
            baseline: "filterpy_same_models",
            baseline_figures: gps_base,
            ratio: gr,
        },
    ])
}

/// The sparse vision pipeline per 1280×720 frame against the dense baseline (every pixel
/// classified, connected components, the same scan and fit), on the same rendered frames.
pub fn vision_row(frames: u64) -> anyhow::Result<Row> {
    use crate::sim::camera_scenes::{calibrated_lut, random_scene, score, truth};
    use crate::sim::render::{Lighting, Renderer};
    use crate::vision::pipeline::{CameraVision, VisionConfig};
    let rig = crate::vision::camera::default_rig();
    let camera = rig
        .iter()
        .find(|c| c.name == "starboard-bow")
        .context("the default rig has a starboard-bow camera")?;
    let config = VisionConfig {
        // Both paths see the same table: no learning between them.
        extend_lut: false,
        ..VisionConfig::default()
    };
    let vision = CameraVision::new(camera, &config);
    let renderer = Renderer::new(camera.model());
    // The table as it runs: seeded from the hints, then learned over 40 other noon frames
    // (the hints alone label the glare white, which the learning gives back), then frozen.
    let mut lut = calibrated_lut(camera);
    let learner = CameraVision::new(camera, &VisionConfig::default());
    for f in 0..40 {
        let scene = random_scene(2000 + f, camera, Lighting::noon());
        let frame = renderer.render(&scene.scene(), &scene.camera_pose(camera), f);
        learner.process(&frame.image, &mut lut, scene.rpy_rad[0], scene.rpy_rad[1]);
    }
    let (mut sparse_ms, mut dense_ms) = (Vec::new(), Vec::new());
    let (mut sampled, mut classified, mut pixels) = (0usize, 0usize, 0usize);
    let (mut found_sparse, mut found_dense, mut counted) = (0usize, 0usize, 0usize);
    for f in 0..frames {
        let scene = random_scene(1000 + f, camera, Lighting::noon());
        let frame = renderer.render(&scene.scene(), &scene.camera_pose(camera), f);
        let t = truth(&scene, camera, &frame, 40.0);
        let (roll, pitch) = (scene.rpy_rad[0], scene.rpy_rad[1]);
        let mut l = lut.clone();
        let start = Instant::now();
        let sparse = vision.process(&frame.image, &mut l, roll, pitch);
        sparse_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let mut l = lut.clone();
        let start = Instant::now();
        let dense = vision.process_dense(&frame.image, &mut l, roll, pitch);
        dense_ms.push(start.elapsed().as_secs_f64() * 1e3);
        sampled += sparse.sampled_px;
        classified += sparse.classified_px;
        pixels += (camera.width * camera.height) as usize;
        let found = |d: &[crate::vision::pipeline::VisionDetection]| score(camera, &t, d).found();
        found_sparse += found(&sparse.detections);
        found_dense += found(&dense.detections);
        counted += t.iter().filter(|o| o.counts).count();
    }
    // Each frame's two passes run one after the other, so a slow spell of the machine slows
    // both: the median of the frames' own ratios is steadier than the ratio of the medians.
    let (paired_ratio, _) = timed_percentiles(
        dense_ms
            .iter()
            .zip(&sparse_ms)
            .map(|(d, s)| d / s)
            .collect(),
    );
    let (sm, sp) = timed_percentiles(sparse_ms);
    let (dm, dp) = timed_percentiles(dense_ms);
    let recall = |n: usize| n as f64 / counted.max(1) as f64;
    Ok(Row {
        name: "vision_sparse_frame_1280x720",
        figures: vec![
            ("median_ms", sm),
            ("p99_ms", sp),
            ("pixel_fraction", sampled as f64 / pixels as f64),
            ("classified_fraction", classified as f64 / pixels as f64),
            ("recall", recall(found_sparse)),
            ("paired_ratio_median", paired_ratio),
        ],
        baseline: "dense_classify_components_same_fit",
        baseline_figures: vec![
            ("median_ms", dm),
            ("p99_ms", dp),
            ("recall", recall(found_dense)),
        ],
        ratio: dm / sm,
    })
}

/// `count` buoys of 0.25-0.6 m radius for an `n` × `n` grid of 0.25 m, placed uniformly over
/// the middle 70 % (north) and 80 % (east), clear of the start and goal edges: (centre, radius).
pub fn random_buoys(seed: u64, n: usize, count: usize) -> Vec<([f64; 2], f64)> {
    use rand::{Rng, SeedableRng};
    let side = n as f64 * 0.25;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let centre = [
                rng.random_range(0.15 * side..0.85 * side),
                rng.random_range(0.1 * side..0.9 * side),
            ];
            (centre, rng.random_range(0.25..0.6))
        })
        .collect()
}

/// The planner's cost grid of `buoys` on an `n` × `n` grid of 0.25 m: marked occupied,
/// clustered and inflated as on board.
pub fn buoy_field(n: usize, buoys: &[([f64; 2], f64)]) -> crate::guidance::planner::CostGrid {
    use crate::guidance::clusters::{ClusterConfig, clusters, cost_grid};
    let mut grid = empty_field(n);
    for &(centre, radius) in buoys {
        mark_buoy(&mut grid, centre, radius);
    }
    let config = ClusterConfig::default();
    cost_grid(&grid, &clusters(&grid, &config), &config)
}

/// Marks the cells of a buoy at (north, east) of `radius` occupied.
pub fn mark_buoy(grid: &mut crate::mapping::grid::OccupancyGrid, centre: [f64; 2], radius: f64) {
    grid.set_disc(nalgebra::Vector2::from(centre), radius, 3.0);
}

/// A* from scratch (the `pathfinding` crate) over the planner's transitions: cost and the
/// number of vertices it expanded.
fn astar_from_scratch(
    grid: &crate::guidance::planner::CostGrid,
    transitions: &crate::guidance::planner::Transitions,
    start: crate::guidance::planner::Cell,
    goal: crate::guidance::planner::Cell,
) -> (Option<u64>, u64) {
    use crate::guidance::planner::heuristic;
    let mut expanded = 0u64;
    let cost = pathfinding::prelude::astar(
        &start,
        |&c| {
            expanded += 1;
            transitions.successors(grid, c).collect::<Vec<_>>()
        },
        |&c| heuristic(c, goal),
        |&c| c == goal,
    )
    .map(|(_, cost)| cost);
    (cost, expanded)
}

/// The local change a replan answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapChange {
    /// The grid's per-frame refinement: the buoy nearest the plan 10-30 m ahead of the vessel
    /// is re-estimated 0.25 m off and 0.1 m larger (its edge cells flip), the common case.
    Refined,
    /// A buoy not seen before appears on the plan 10 m ahead, the worst case: the plan must
    /// go round it through water no search has costed yet.
    NewOnPath,
}

/// D* Lite replanning after a local change on a 400×400 grid (100 m of 0.25 m cells, 30
/// buoys, transition radius 3) against A* from scratch on the changed grid, `trials` seeds:
/// the vessel has gone 5 m along its plan when the map changes.
pub fn dstar_replan_row(change: MapChange, trials: u64) -> anyhow::Result<Row> {
    use crate::guidance::planner::DStarLite;
    let n = 400;
    let (mut ours_ms, mut base_ms) = (Vec::new(), Vec::new());
    let (mut ours_exp, mut base_exp) = (Vec::new(), Vec::new());
    let mut equal = 0u64;
    for seed in 0..trials {
        let buoys = random_buoys(seed, n, 30);
        let costs = buoy_field(n, &buoys);
        let mut d = DStarLite::new(costs.clone(), 3, [4, n / 2], [n - 5, n / 2])?;
        d.plan();
        let path = d.path().context("the field has a way through")?;
        let walked = |m: f64| {
            let mut along = 0.0;
            for w in path.cells.windows(2) {
                along +=
                    (w[0][0] as f64 - w[1][0] as f64).hypot(w[0][1] as f64 - w[1][1] as f64) * 0.25;
                if along >= m {
                    return w[1];
                }
            }
            path.cells[path.cells.len() - 1]
        };
        let here = walked(5.0);
        let geometry = empty_field(n);
        let mut changed_buoys = buoys.clone();
        match change {
            MapChange::Refined => {
                let ahead: Vec<_> = (40..=120)
                    .map(|k| geometry.centre(walked(5.0 + k as f64 * 0.25)))
                    .collect();
                let distance = |&(c, _): &([f64; 2], f64)| {
                    ahead
                        .iter()
                        .map(|p| (p.x - c[0]).hypot(p.y - c[1]))
                        .fold(f64::INFINITY, f64::min)
                };
                let nearest = changed_buoys
                    .iter_mut()
                    .min_by(|a, b| distance(a).total_cmp(&distance(b)))
                    .context("buoys")?;
                *nearest = ([nearest.0[0] + 0.25, nearest.0[1]], nearest.1 + 0.1);
            }
            MapChange::NewOnPath => {
                let there = geometry.centre(walked(15.0));
                changed_buoys.push(([there.x, there.y], 0.4));
            }
        }
        let changed = buoy_field(n, &changed_buoys);
        let changes = costs.changes_to(&changed).context("grids of one size")?;
        let before = d.expansions();
        let start = Instant::now();
        d.move_start(here)?;
        d.set_costs(&changes)?;
        d.plan();
        ours_ms.push(start.elapsed().as_secs_f64() * 1e3);
        ours_exp.push((d.expansions() - before) as f64);
        let start = Instant::now();
        let (cost, expanded) = astar_from_scratch(d.grid(), d.transitions(), here, d.goal());
        base_ms.push(start.elapsed().as_secs_f64() * 1e3);
        base_exp.push(expanded as f64);
        equal += u64::from(cost == d.cost());
    }
    let (om, be) = (median(ours_ms), median(base_ms));
    Ok(Row {
        name: match change {
            MapChange::Refined => "dstar_lite_replan_400x400_refined",
            MapChange::NewOnPath => "dstar_lite_replan_400x400_new_on_path",
        },
        figures: vec![
            ("median_ms", om),
            ("median_expansions", median(ours_exp)),
            ("equal_cost_fraction", equal as f64 / trials as f64),
        ],
        baseline: "pathfinding_astar_from_scratch",
        baseline_figures: vec![("median_ms", be), ("median_expansions", median(base_exp))],
        ratio: be / om,
    })
}

/// One camera frame's grid update (eq. 43-46) on the default 200 m × 200 m grid of 0.25 m
/// cells, from the starboard-bow camera seeing the obstacle-field course of seed 1 (its
/// detections drawn from the world with the measured noise), against the same per-cell cases
/// evaluated over every cell of the grid (eq. 44-46 read literally: for every G).
pub fn grid_update_row(frames: usize) -> anyhow::Result<Row> {
    use crate::mapping::grid::{CameraView, GridConfig, Obstacle, OccupancyGrid};
    use crate::sim::detector::{DetectionNoise, SimulatedDetector};
    use crate::vision::camera::CameraPose;
    let rig = crate::vision::camera::default_rig();
    let k = rig
        .iter()
        .position(|c| c.name == "starboard-bow")
        .context("the default rig has a starboard-bow camera")?;
    let (spec, _) = crate::sim::courses::obstacle_field(1)?;
    let mut detector = SimulatedDetector::new(
        DetectionNoise::committed().map_err(|e| anyhow!(e))?,
        &rig,
        1,
    );
    let model = rig[k].model();
    let config = GridConfig::default();
    let max_range = config.max_range_m;
    let (mut ours_ms, mut base_ms) = (Vec::new(), Vec::new());
    let mut grid = OccupancyGrid::new(config.clone()).map_err(|e| anyhow!(e))?;
    let mut baseline = OccupancyGrid::new(config).map_err(|e| anyhow!(e))?;
    let mut obstacles_seen = 0usize;
    for f in 0..frames {
        // Along the course's centre line, heading north-east into the field.
        let at = nalgebra::Vector3::new(-50.0 + f as f64 * 0.5, 0.0, 0.0);
        let rpy = [0.0, 0.0, 0.3];
        let seen = detector.frame(k, &spec.file().objects, &[], at, rpy, f as f64 * 0.2);
        let pose = CameraPose::of(&rig[k].mount(), at, rpy);
        let obstacles: Vec<Obstacle> = seen
            .iter()
            .filter_map(|d| Obstacle::from_detection(&pose, d))
            .collect();
        obstacles_seen += obstacles.len();
        let view = CameraView {
            camera: &model,
            pose,
            obstacles: &obstacles,
        };
        let start = Instant::now();
        grid.update(&view);
        ours_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let start = Instant::now();
        let [rows, cols] = baseline.size();
        for i in 0..rows {
            for j in 0..cols {
                let delta = match view.case(&baseline.centre([i, j]), max_range) {
                    crate::mapping::grid::CellCase::Occupied => baseline.config().hit_log_odds,
                    crate::mapping::grid::CellCase::Free => baseline.config().miss_log_odds,
                    crate::mapping::grid::CellCase::Unchanged => continue,
                };
                let l = baseline.log_odds([i, j]);
                baseline.set_log_odds([i, j], l + delta);
            }
        }
        base_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    anyhow::ensure!(
        grid.cells() == baseline.cells(),
        "the bounded update must change exactly what the every-cell update changes"
    );
    let (om, op) = timed_percentiles(ours_ms);
    let (bm, bp) = timed_percentiles(base_ms);
    Ok(Row {
        name: "grid_update_per_camera_frame",
        figures: vec![
            ("median_ms", om),
            ("p99_ms", op),
            ("obstacles_per_frame", obstacles_seen as f64 / frames as f64),
        ],
        baseline: "same_cases_every_cell",
        baseline_figures: vec![("median_ms", bm), ("p99_ms", bp)],
        ratio: bm / om,
    })
}

/// `map_link_per_second`: the map's updates along the obstacle-field course of seed 1, all
/// four cameras mapping at 2 Hz on the vessel's path at 1 m/s, against sending every known
/// tile whole each second. Bytes are the JSON bodies; the run checks that the shore's copy
/// built from our updates equals the vessel's grid once it stops mapping.
pub fn map_link_row(seconds: usize) -> anyhow::Result<Row> {
    use crate::mapping::grid::{CameraView, GridConfig, Obstacle, OccupancyGrid};
    use crate::mapping::link::{MapDeltas, quantise};
    use crate::sim::detector::{DetectionNoise, SimulatedDetector};
    use crate::vision::camera::CameraPose;
    use shared::map::MapMirror;
    let rig = crate::vision::camera::default_rig();
    let (spec, _) = crate::sim::courses::obstacle_field(1)?;
    let mut detector = SimulatedDetector::new(
        DetectionNoise::committed().map_err(|e| anyhow!(e))?,
        &rig,
        1,
    );
    let models: Vec<_> = rig.iter().map(|c| c.model()).collect();
    let mut grid = OccupancyGrid::new(GridConfig::default()).map_err(|e| anyhow!(e))?;
    let budget = crate::config::RatesConfig::default().map_budget_bytes;
    let mut deltas = MapDeltas::new(grid.size(), budget);
    let mut shore = None;
    let mut vessel_copy = None;
    let (mut ours_bytes, mut base_bytes, mut ours_ms, mut base_ms) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for second in 0..seconds {
        for half in 0..2 {
            let t = second as f64 + half as f64 * 0.5;
            let at = nalgebra::Vector3::new(-55.0 + t, 0.0, 0.0);
            let rpy = [0.0, 0.0, 0.0];
            for (k, camera) in rig.iter().enumerate() {
                let seen = detector.frame(k, &spec.file().objects, &[], at, rpy, t);
                let pose = CameraPose::of(&camera.mount(), at, rpy);
                let obstacles: Vec<Obstacle> = seen
                    .iter()
                    .filter_map(|d| Obstacle::from_detection(&pose, d))
                    .collect();
                grid.update(&CameraView {
                    camera: &models[k],
                    pose,
                    obstacles: &obstacles,
                });
            }
        }
        let start = Instant::now();
        let update = deltas.next(&grid, second as f64, (0, &[]), 2.5);
        ours_ms.push(start.elapsed().as_secs_f64() * 1e3);
        ours_bytes.push(serde_json::to_string(&update)?.len() as f64);
        MapMirror::apply(&mut shore, &update)?;
        // The baseline: every known tile, whole, every second.
        let start = Instant::now();
        let copy = MapMirror {
            resolution_m: update.resolution_m,
            origin: update.origin,
            rows: update.rows,
            cols: update.cols,
            cells: grid.cells().iter().map(|l| quantise(*l)).collect(),
            hulls: Vec::new(),
            margin_m: update.margin_m,
        };
        let key_frame = copy.snapshot(crate::mapping::link::TILE_CELLS as u32);
        vessel_copy = Some(copy);
        base_ms.push(start.elapsed().as_secs_f64() * 1e3);
        base_bytes.push(serde_json::to_string(&key_frame)?.len() as f64);
    }
    let mut settled = None;
    for extra in 0..600 {
        let update = deltas.next(&grid, (seconds + extra) as f64, (0, &[]), 2.5);
        MapMirror::apply(&mut shore, &update)?;
        if shore.as_ref().map(|m| &m.cells) == vessel_copy.as_ref().map(|c| &c.cells) {
            settled = Some(extra);
            break;
        }
    }
    let settled = settled.context("the shore's copy never matched the vessel's grid")?;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let (om, _) = timed_percentiles(ours_ms);
    let (bm, _) = timed_percentiles(base_ms);
    Ok(Row {
        name: "map_link_per_second",
        figures: vec![
            ("mean_bytes", mean(&ours_bytes)),
            ("max_bytes", max(&ours_bytes)),
            ("budget_bytes", budget as f64),
            ("median_ms", om),
            ("shore_equal_after_s", settled as f64),
        ],
        baseline: "every_known_tile_each_second",
        baseline_figures: vec![
            ("mean_bytes", mean(&base_bytes)),
            ("max_bytes", max(&base_bytes)),
            ("median_ms", bm),
        ],
        ratio: mean(&base_bytes) / mean(&ours_bytes).max(1.0),
    })
}

/// The median of `v` (the upper one of an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// An unknown `n` × `n` grid of 0.25 m cells.
fn empty_field(n: usize) -> crate::mapping::grid::OccupancyGrid {
    use crate::mapping::grid::{GridConfig, OccupancyGrid};
    let side = n as f64 * 0.25;
    OccupancyGrid::new(GridConfig {
        resolution_m: 0.25,
        north_m: [0.0, side],
        east_m: [0.0, side],
        ..GridConfig::default()
    })
    .expect("a valid grid")
}

/// The first plan across a 1000×1000 grid (250 m, 150 buoys, radius 3), D* Lite against A*
/// from scratch on the same grid, `trials` seeds.
pub fn dstar_initial_row(trials: u64) -> anyhow::Result<Row> {
    use crate::guidance::planner::DStarLite;
    let n = 1000;
    let (mut ours_ms, mut base_ms) = (Vec::new(), Vec::new());
    let (mut ours_exp, mut base_exp) = (Vec::new(), Vec::new());
    let mut equal = 0u64;
    for seed in 0..trials {
        let costs = buoy_field(n, &random_buoys(100 + seed, n, 150));
        let start = Instant::now();
        let mut d = DStarLite::new(costs, 3, [4, n / 2], [n - 5, n / 2])?;
        d.plan();
        ours_ms.push(start.elapsed().as_secs_f64() * 1e3);
        ours_exp.push(d.expansions() as f64);
        let start = Instant::now();
        let (cost, expanded) = astar_from_scratch(d.grid(), d.transitions(), d.start(), d.goal());
        base_ms.push(start.elapsed().as_secs_f64() * 1e3);
        base_exp.push(expanded as f64);
        equal += u64::from(cost == d.cost());
    }
    let (om, op) = timed_percentiles(ours_ms);
    let (bm, bp) = timed_percentiles(base_ms);
    Ok(Row {
        name: "dstar_lite_initial_1000x1000",
        figures: vec![
            ("median_ms", om),
            ("p99_ms", op),
            ("median_expansions", median(ours_exp)),
            ("equal_cost_fraction", equal as f64 / trials as f64),
        ],
        baseline: "pathfinding_astar_from_scratch",
        baseline_figures: vec![
            ("median_ms", bm),
            ("p99_ms", bp),
            ("median_expansions", median(base_exp)),
        ],
        ratio: bm / om,
    })
}

/// `acoustic_ping_4ch_500khz`: one ping window (4 channels × 20 ms at 500 kHz, a pinger 50 m
/// off, surface reflection on; 100 of them at different bearings, after one untimed warm-up)
/// from raw samples to a fix (detection, delays, cycles, the
/// direction), against a time-domain cross-correlation of the raw samples at every lag the
/// array allows for the same three pairs. `realtime_factor` is signal seconds per
/// processing second.
pub fn acoustic_ping_row(pings: u64) -> anyhow::Result<Row> {
    use crate::acoustics::AcousticsConfig;
    use crate::acoustics::geometry::{self, ArrayPose};
    use crate::acoustics::signal::{PingDetector, brute_force_delays};
    use crate::sim::acoustics::{HydrophoneArray, PingerSpec, WINDOW_S};
    let config = AcousticsConfig::default();
    let mut detector = PingDetector::new(&config);
    let max_lag = (detector.max_delay_s() * config.sample_rate_hz).ceil() as usize + 2;
    let (mut ours_us, mut base_us) = (Vec::new(), Vec::new());
    let mut heard = 0u64;
    for k in 0..pings {
        let bearing = k as f64 * 0.7;
        let pinger = PingerSpec {
            north_m: 50.0 * bearing.cos(),
            east_m: 50.0 * bearing.sin(),
            first_ping_s: 0.0,
            ..PingerSpec::default()
        };
        let mut array = HydrophoneArray::new(&config, k);
        let pose_at = |_t: f64| (nalgebra::Vector3::zeros(), [0.0, 0.0, 0.0]);
        let window = array.record(&pinger, 0.0, pose_at, false);
        let pose = ArrayPose {
            position_ned_m: nalgebra::Vector3::zeros(),
            rpy_rad: [0.0; 3],
            position_cov: nalgebra::Matrix3::zeros(),
            rpy_std_rad: [0.0; 3],
        };
        if k == 0 {
            // Warm-up: the oscillator table is built on the first window.
            std::hint::black_box(detector.observe(&window).ok());
        }
        let start = Instant::now();
        let fix = detector.observe(&window).ok().and_then(|obs| {
            geometry::resolve(&obs, &config, None)
                .ok()
                .map(|r| geometry::fix(&obs, &r, &pose, &config))
        });
        ours_us.push(start.elapsed().as_secs_f64() * 1e6);
        heard += u64::from(fix.is_some());
        let start = Instant::now();
        std::hint::black_box(brute_force_delays(&window, max_lag, config.sample_rate_hz));
        base_us.push(start.elapsed().as_secs_f64() * 1e6);
    }
    anyhow::ensure!(heard > 0, "no ping gave a fix");
    let (om, op) = timed_percentiles(ours_us);
    let (bm, bp) = timed_percentiles(base_us);
    Ok(Row {
        name: "acoustic_ping_4ch_500khz",
        figures: vec![
            ("median_us", om),
            ("p99_us", op),
            ("realtime_factor", WINDOW_S * 1e6 / om),
            ("fixes_per_ping", heard as f64 / pings as f64),
        ],
        baseline: "time_domain_xcorr_all_lags",
        baseline_figures: vec![
            ("median_us", bm),
            ("p99_us", bp),
            ("realtime_factor", WINDOW_S * 1e6 / bm),
        ],
        ratio: bm / om,
    })
}

/// Print one row: a JSON object with `json`, else one line of text.
pub fn print_row(row: &Row, json: bool) {
    if json {
        println!("{}", row.to_json());
    } else {
        let figs = |f: &[(&str, f64)]| {
            f.iter()
                .map(|(k, v)| format!("{k}={v:.3}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!(
            "{:<32} {}  | {} {}  | ratio {:.3}",
            row.name,
            figs(&row.figures),
            row.baseline,
            figs(&row.baseline_figures),
            row.ratio
        );
    }
}

/// Run every row.
pub async fn run(args: BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.sim_seconds > 0.0 && args.samples > 0,
        "--sim-seconds and --samples must be positive"
    );
    let gs = match args.ground_station.clone() {
        Some(p) => p,
        None => std::env::current_exe()?
            .parent()
            .map(|d| d.join("ground-station"))
            .context("locating the ground-station binary")?,
    };
    let wanted = |name: &str| args.only.as_deref().is_none_or(|p| name.starts_with(p));
    if wanted("codec") {
        print_row(&codec_row(20_000)?, args.json);
    }
    if wanted("allocation") {
        print_row(&allocation_row(20_000)?, args.json);
    }
    if wanted("control") {
        print_row(&control_step_row(20_000)?, args.json);
    }
    if wanted("ukf") {
        for row in ukf_rows(5)? {
            print_row(&row, args.json);
        }
    }
    if wanted("vision") {
        print_row(&vision_row(20)?, args.json);
    }
    if wanted("grid") {
        print_row(&grid_update_row(40)?, args.json);
    }
    if wanted("map_link") {
        print_row(&map_link_row(110)?, args.json);
    }
    if wanted("dstar_lite_replan") {
        print_row(&dstar_replan_row(MapChange::Refined, 20)?, args.json);
        print_row(&dstar_replan_row(MapChange::NewOnPath, 20)?, args.json);
    }
    if wanted("dstar_lite_initial") {
        print_row(&dstar_initial_row(5)?, args.json);
    }
    if wanted("acoustic") {
        print_row(&acoustic_ping_row(100)?, args.json);
    }
    if wanted("sim_10_vessels_warp_max") {
        print_row(&sim_fleet_row(args.sim_seconds).await?, args.json);
    }
    if wanted("sim_1_vessel_render") {
        print_row(&sim_render_row(60.0).await?, args.json);
    }
    if wanted("telemetry") {
        print_row(&latency_row(&gs, args.samples).await?, args.json);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ukf_rows_time_every_step_of_a_recorded_sequence() {
        for row in ukf_rows(1).expect("rows") {
            let median = row.figures[0].1;
            assert!(median > 0.0 && median.is_finite(), "{}: {median}", row.name);
            // The filterpy baseline is there when python3 and filterpy are; if so, it is
            // positive too.
            if let Some((_, b)) = row.baseline_figures.first() {
                assert!(*b > 0.0, "{}", row.name);
            }
        }
    }

    #[test]
    fn allocation_rows_measure_both_paths() {
        for row in [
            allocation_row(50).expect("runs"),
            control_step_row(50).expect("runs"),
        ] {
            let j = row.to_json();
            assert!(j["median_us"].as_f64().expect("median") > 0.0, "{j}");
            assert!(
                j["baseline"]["median_us"].as_f64().expect("baseline") >= 0.0,
                "{j}"
            );
        }
    }

    #[test]
    fn pseudo_inverse_baseline_reproduces_tau() {
        use crate::allocation::{ThrusterGeometry, configuration_matrix};
        let config = VesselConfig::default();
        let g = config
            .thrusters
            .map(|t| ThrusterGeometry::from_config(&t, 0.05));
        let (f, a) = PseudoInverse::new(&g).allocate([120.0, 30.0, -50.0]);
        let tau = configuration_matrix(&g, a) * nalgebra::Vector2::from(f);
        assert!(
            (tau - nalgebra::Vector3::new(120.0, 30.0, -50.0)).norm() < 1e-9,
            "{tau}"
        );
    }

    #[test]
    fn vision_row_times_both_paths_on_the_same_frames() {
        let row = vision_row(2).expect("runs");
        let j = row.to_json();
        assert!(j["median_ms"].as_f64().expect("median") > 0.0);
        let fraction = j["pixel_fraction"].as_f64().expect("fraction");
        assert!(fraction > 0.0 && fraction < 0.01, "{fraction}");
        assert!(j["baseline"]["median_ms"].as_f64().expect("dense") > 0.0);
        assert!(j["ratio"].as_f64().expect("ratio").is_finite());
        let paired = j["paired_ratio_median"].as_f64().expect("paired ratio");
        assert!(paired.is_finite() && paired > 0.0, "{paired}");
    }

    #[test]
    fn grid_row_changes_what_the_every_cell_update_changes() {
        let j = grid_update_row(2).expect("runs").to_json();
        assert!(j["median_ms"].as_f64().expect("ours") > 0.0);
        assert!(j["baseline"]["median_ms"].as_f64().expect("baseline") > 0.0);
    }

    #[test]
    fn map_link_row_rebuilds_the_grid_on_shore_within_the_budget() {
        let j = map_link_row(8).expect("runs").to_json();
        assert!(
            j["max_bytes"].as_f64().expect("ours")
                <= j["budget_bytes"].as_f64().expect("b") + 400.0
        );
        assert!(j["baseline"]["mean_bytes"].as_f64().expect("baseline") > 0.0);
    }

    #[test]
    fn planner_rows_find_the_same_cost_as_a_star() {
        for row in [
            dstar_replan_row(MapChange::Refined, 2).expect("runs"),
            dstar_replan_row(MapChange::NewOnPath, 2).expect("runs"),
            dstar_initial_row(1).expect("runs"),
        ] {
            let j = row.to_json();
            assert_eq!(j["equal_cost_fraction"], 1.0, "{j}");
            assert!(j["median_ms"].as_f64().expect("ours") > 0.0);
            assert!(j["baseline"]["median_ms"].as_f64().expect("A*") > 0.0);
        }
    }

    #[test]
    fn acoustic_row_times_both_paths_on_the_same_windows() {
        let row = acoustic_ping_row(2).expect("row");
        assert!(row.ratio > 0.0 && row.ratio.is_finite());
        assert!(row.figures[3].1 > 0.0, "the bench's pings give fixes");
    }

    #[test]
    fn codec_row_measures_both_paths() {
        let row = codec_row(200).expect("runs");
        let j = row.to_json();
        assert_eq!(j["name"], "codec_state_round_trip");
        assert!(j["median_us"].as_f64().expect("median") > 0.0);
        assert!(j["baseline"]["median_us"].as_f64().expect("baseline") > 0.0);
        assert!(j["ratio"].as_f64().expect("ratio").is_finite());
    }
}
