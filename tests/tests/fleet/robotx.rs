//! The RobotX Technical Director link end to end: a test TD server on loopback (its own
//! parser, not the vessel's), a one-vessel simulated fleet pointed at it with `--td-server`,
//! and a ground station. The server checks every sentence's framing, checksum and field count;
//! it sees `$RXHRB` at 1 Hz, mode 3 while disarmed, 1 once armed, 3 again after an e-stop; and
//! when the server restarts, the client reconnects and the heartbeats resume.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fleet_tests::{free_ports, wait_for};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::net::TcpListener;

const TOKEN: &str = "td-operator-token";

/// One sentence as the server received it.
#[derive(Debug, Clone)]
struct Received {
    at: Instant,
    id: String,
    fields: Vec<String>,
}

/// What the server has seen: good sentences and the reasons bad ones were refused.
#[derive(Debug, Default)]
struct Log {
    good: Vec<Received>,
    bad: Vec<String>,
    connections: usize,
}

/// The field counts after the id, from the RobotX handbook.
fn field_count(id: &str) -> Option<usize> {
    match id {
        "RXHRB" => Some(9),
        "RXGAT" | "RXDOK" => Some(5),
        "RXCOD" => Some(4),
        _ => None,
    }
}

/// Check one line (with its `\r\n`) as a TD server does.
fn check(line: &str) -> Result<(String, Vec<String>), String> {
    let inner = line
        .strip_prefix('$')
        .and_then(|l| l.strip_suffix("\r\n"))
        .ok_or_else(|| format!("bad framing: {line:?}"))?;
    let star = inner.rfind('*').ok_or("no checksum")?;
    let (body, sum) = (&inner[..star], &inner[star + 1..]);
    let want = body.bytes().fold(0u8, |a, b| a ^ b);
    if sum != format!("{want:02X}") {
        return Err(format!("checksum {sum:?}, computed {want:02X}: {line:?}"));
    }
    let mut parts = body.split(',').map(str::to_owned);
    let id = parts.next().unwrap_or_default();
    let fields: Vec<String> = parts.collect();
    match field_count(&id) {
        Some(n) if n == fields.len() => Ok((id, fields)),
        Some(n) => Err(format!("{id}: {} fields, want {n}", fields.len())),
        None => Err(format!("unknown sentence {id}")),
    }
}

/// Serve on `listener` until the task is aborted, logging into `log`.
async fn serve(listener: TcpListener, log: Arc<Mutex<Log>>) {
    // Dropping the set (when this task is aborted) aborts every connection's task.
    let mut clients = tokio::task::JoinSet::new();
    while let Ok((stream, _)) = listener.accept().await {
        if let Ok(mut l) = log.lock() {
            l.connections += 1;
        }
        let log = log.clone();
        clients.spawn(async move {
            let mut reader = BufReader::new(stream);
            let mut line = String::new();
            while reader.read_line(&mut line).await.is_ok_and(|n| n > 0) {
                let at = Instant::now();
                let result = check(&line);
                if let Ok(mut l) = log.lock() {
                    match result {
                        Ok((id, fields)) => l.good.push(Received { at, id, fields }),
                        Err(why) => l.bad.push(why),
                    }
                }
                line.clear();
            }
        });
    }
}

/// A server task whose connections all close when it is aborted.
struct Server {
    task: tokio::task::JoinHandle<()>,
}

impl Server {
    async fn start(port: u16, log: Arc<Mutex<Log>>) -> anyhow::Result<Self> {
        let listener = TcpListener::bind(("127.0.0.1", port)).await?;
        Ok(Self {
            task: tokio::spawn(serve(listener, log)),
        })
    }

    async fn stop(mut self) {
        self.task.abort();
        let _ = (&mut self.task).await;
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn heartbeats(log: &Mutex<Log>) -> Vec<Received> {
    log.lock()
        .map(|l| l.good.iter().filter(|r| r.id == "RXHRB").cloned().collect())
        .unwrap_or_default()
}

/// The mode field of the newest heartbeat received after `since`.
fn mode_after(log: &Mutex<Log>, since: Instant) -> Option<String> {
    heartbeats(log)
        .into_iter()
        .rfind(|r| r.at > since)
        .map(|r| r.fields[7].clone())
}

#[tokio::test(flavor = "multi_thread")]
async fn technical_director_sees_heartbeats_modes_and_a_reconnect() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let td_port = free_ports(1)?;
    let gs_zenoh = free_ports(1)?;
    let vessel_zenoh = free_ports(1)?;
    let http = free_ports(1)?;
    let log = Arc::new(Mutex::new(Log::default()));
    // The server is down when the vessel starts: the client must keep trying.
    let td = format!("127.0.0.1:{td_port}");
    let (_fleet, _station, api) = crate::fleet_and_station(
        &["--vessels", "1", "--seed", "4", "--td-server", &td],
        &[],
        vessel_zenoh,
        gs_zenoh,
        http,
        TOKEN,
    )?;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let server = Server::start(td_port, log.clone()).await?;

    // Heartbeats at 1 Hz, disarmed: mode 3, at Marina Bay.
    wait_for(Duration::from_secs(30), "four heartbeats", || {
        let n = heartbeats(&log).len();
        async move { (n >= 4).then_some(()) }
    })
    .await?;
    let counted_from = Instant::now();
    tokio::time::sleep(Duration::from_secs(6)).await;
    let window: Vec<Received> = heartbeats(&log)
        .into_iter()
        .filter(|r| r.at > counted_from)
        .collect();
    assert!(
        (5..=7).contains(&window.len()),
        "{} heartbeats in 6 s",
        window.len()
    );
    let first = &window[0];
    assert_eq!(first.fields[7], "3", "disarmed is mode 3: {first:?}");
    assert_eq!(
        (first.fields[3].as_str(), first.fields[5].as_str()),
        ("N", "E")
    );
    let lat: f64 = first.fields[2].parse()?;
    let lon: f64 = first.fields[4].parse()?;
    assert!(
        (lat - 1.2855).abs() < 0.005 && (lon - 103.8565).abs() < 0.005,
        "{lat}, {lon}"
    );
    assert_eq!(first.fields[6], "UON");
    assert_eq!(first.fields[0].len(), 6, "ddmmyy");
    assert_eq!(first.fields[1].len(), 6, "hhmmss");

    // Armed (no mission: remote), mode 1; after an e-stop, mode 3 and only 3.
    wait_for(Duration::from_secs(20), "vessel on the station", || async {
        let v = api.vessel("wamv-1").await?;
        (v["alive"] == true && v["health_age_s"].is_number()).then_some(())
    })
    .await?;
    let (status, body) = api.post("/api/vessels/wamv-1/arm", None, true).await?;
    assert_eq!(status, 200, "{body}");
    let armed_at = Instant::now();
    wait_for(Duration::from_secs(5), "a mode 1 heartbeat", || {
        let m = mode_after(&log, armed_at);
        async move { (m.as_deref() == Some("1")).then_some(()) }
    })
    .await?;
    let (status, body) = api.post("/api/vessels/wamv-1/estop", None, false).await?;
    assert_eq!(status, 200, "{body}");
    let stopped_at = Instant::now();
    wait_for(Duration::from_secs(5), "a mode 3 heartbeat", || {
        let m = mode_after(&log, stopped_at);
        async move { (m.as_deref() == Some("3")).then_some(()) }
    })
    .await?;
    tokio::time::sleep(Duration::from_secs(3)).await;
    let after: Vec<String> = heartbeats(&log)
        .into_iter()
        .filter(|r| r.at > stopped_at + Duration::from_millis(1500))
        .map(|r| r.fields[7].clone())
        .collect();
    assert!(
        !after.is_empty() && after.iter().all(|m| m == "3"),
        "{after:?}"
    );

    // The server restarts: the client notices, reconnects and goes on.
    server.stop().await;
    let connections = log.lock().map(|l| l.connections).unwrap_or(0);
    tokio::time::sleep(Duration::from_secs(3)).await;
    let server = Server::start(td_port, log.clone()).await?;
    let restarted_at = Instant::now();
    wait_for(
        Duration::from_secs(20),
        "heartbeats after the restart",
        || {
            let n = heartbeats(&log)
                .iter()
                .filter(|r| r.at > restarted_at)
                .count();
            async move { (n >= 2).then_some(()) }
        },
    )
    .await?;
    let (good, bad, now_connections) = {
        let l = log.lock().map_err(|_| anyhow::anyhow!("log poisoned"))?;
        (l.good.len(), l.bad.clone(), l.connections)
    };
    assert!(now_connections > connections, "a new connection");
    assert!(bad.is_empty(), "refused sentences: {bad:?}");
    eprintln!("TD server: {good} good sentences over {now_connections} connections");
    server.stop().await;
    Ok(())
}
