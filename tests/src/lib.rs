//! Harness for end-to-end tests: free loopback ports, child processes that die with the test,
//! an HTTP client for the station's API, a Zenoh observer, and a timeout on every wait.

use std::future::Future;
use std::net::TcpListener;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde_json::Value;

/// A free port on 127.0.0.1 (TCP and UDP), and `count - 1` free ports after it, all below
/// the kernel's ephemeral range. Ports from that range are what the OS hands out for
/// outgoing connections, and fifty vessels each connecting to the station took one inside a
/// run picked from it before the vessel meant to listen there had started (CI: "Address
/// already in use" for the 42nd of 50, and the whole fleet process stopped).
pub fn free_ports(count: u16) -> anyhow::Result<u16> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static TAKEN: AtomicU32 = AtomicU32::new(0);
    const FLOOR: u32 = 10_000;
    let ephemeral_low = ephemeral_low();
    let count32 = u32::from(count);
    let span = ephemeral_low.saturating_sub(FLOOR + count32);
    if span == 0 {
        bail!("no room for {count} ports below the ephemeral range ({ephemeral_low})");
    }
    // Each process starts somewhere of its own, and each call moves on past the last run.
    let start = std::process::id().wrapping_mul(7_919) % span;
    for _ in 0..400 {
        let offset = TAKEN.fetch_add(count32 + 1, Ordering::Relaxed);
        let base = FLOOR + (start + offset) % span;
        let free = (base..base + count32).all(|p| {
            let p = p as u16;
            TcpListener::bind(("127.0.0.1", p)).is_ok()
                && std::net::UdpSocket::bind(("127.0.0.1", p)).is_ok()
        });
        if free {
            return Ok(base as u16);
        }
    }
    bail!("no run of {count} free ports found below {ephemeral_low}")
}

/// The first port of the kernel's ephemeral range (Linux's default when it cannot be read).
fn ephemeral_low() -> u32 {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u32>().ok())
        .unwrap_or(32_768)
}

/// A child process killed when dropped.
#[derive(Debug)]
pub struct Child {
    name: String,
    child: tokio::process::Child,
}

impl Child {
    /// Start `program` with `args`, output to this test's stderr.
    pub fn spawn(
        name: &str,
        program: &str,
        args: &[String],
        env: &[(&str, &str)],
    ) -> anyhow::Result<Self> {
        let mut cmd = tokio::process::Command::new(program);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit())
            .kill_on_drop(true);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {name} ({program})"))?;
        Ok(Self {
            name: name.to_owned(),
            child,
        })
    }

    /// The process id, while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.id()
    }

    /// SIGKILL and reap.
    pub async fn kill(&mut self) -> anyhow::Result<()> {
        self.child
            .kill()
            .await
            .with_context(|| format!("killing {}", self.name))
    }
}

/// Poll `f` every 50 ms until it yields `Some`, or fail after `limit` with `what`.
pub async fn wait_for<T, F, Fut>(limit: Duration, what: &str, mut f: F) -> anyhow::Result<T>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    let start = Instant::now();
    loop {
        if let Some(v) = f().await {
            return Ok(v);
        }
        if start.elapsed() > limit {
            bail!("timed out after {limit:?} waiting for {what}");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The station's HTTP API.
#[derive(Debug, Clone)]
pub struct Api {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// The operator token.
    pub token: String,
    client: reqwest::Client,
}

impl Api {
    /// A client for the station at `base` with `token`.
    pub fn new(base: String, token: String) -> Self {
        let client = reqwest::Client::builder()
            .timeout(Duration::from_secs(5))
            .no_proxy()
            .build()
            .unwrap_or_default();
        Self {
            base,
            token,
            client,
        }
    }

    /// `GET /api/fleet`, `None` while the station is unreachable.
    pub async fn fleet(&self) -> Option<Value> {
        let r = self
            .client
            .get(format!("{}/api/fleet", self.base))
            .send()
            .await
            .ok()?;
        r.json().await.ok()
    }

    /// `GET path`: the status and the JSON body, `None` while the station is unreachable.
    pub async fn get(&self, path: &str) -> Option<(u16, Value)> {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .ok()?;
        let status = r.status().as_u16();
        Some((status, r.json().await.unwrap_or(Value::Null)))
    }

    /// One vessel's row of the fleet.
    pub async fn vessel(&self, id: &str) -> Option<Value> {
        let fleet = self.fleet().await?;
        fleet["vessels"]
            .as_array()?
            .iter()
            .find(|v| v["id"] == id)
            .cloned()
    }

    /// POST `path` with `body`, with or without the token; returns status and JSON.
    pub async fn post(
        &self,
        path: &str,
        body: Option<Value>,
        with_token: bool,
    ) -> anyhow::Result<(u16, Value)> {
        let mut req = self.client.post(format!("{}{path}", self.base));
        if with_token {
            req = req.bearer_auth(&self.token);
        }
        if let Some(b) = body {
            req = req.json(&b);
        }
        let r = req.send().await.with_context(|| format!("POST {path}"))?;
        let status = r.status().as_u16();
        let json = r.json().await.unwrap_or(Value::Null);
        Ok((status, json))
    }
}

/// A Zenoh config for a test observer that connects to `endpoints` and listens nowhere.
pub fn observer_config(endpoints: &[String]) -> anyhow::Result<zenoh::Config> {
    let args = shared::bus::ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], endpoints.to_vec());
    Ok(args.config(&[])?)
}

/// True if `program` is on the PATH.
pub fn have(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|p| p.join(program).is_file()))
}

/// Skip a test that needs `program` on a machine without it, loudly; under CI (`CI` set) the
/// missing tool is a failure, because `.ci/run` installs it.
pub fn require_tool(program: &str, install: &str) -> bool {
    if have(program) {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!("{program} is missing under CI: .ci/run must install it ({install})");
    }
    eprintln!(
        "\n*** SKIPPED: {program} not found. Install it with `{install}` to run this test. ***\n"
    );
    false
}

/// Headless Chromium driven through a ChromeDriver child process, with its own profile
/// directory (removed on [`Browser::close`]).
#[derive(Debug)]
pub struct Browser {
    /// The WebDriver client.
    pub client: fantoccini::Client,
    _driver: Child,
    profile: std::path::PathBuf,
}

impl Drop for Browser {
    /// A test that panics never reaches [`Browser::close`]; killing ChromeDriver leaves its
    /// Chromium running, holding the test's stdout open (a pipe reading it never ends). Kill
    /// every process of this profile.
    fn drop(&mut self) {
        let _ = std::process::Command::new("pkill")
            .arg("-f")
            .arg(format!("user-data-dir={}", self.profile.display()))
            .status();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

impl Browser {
    /// Start ChromeDriver and a headless Chromium window of 1400 × 850; `None` (with the loud
    /// notice of [`require_tool`]) where either is missing.
    pub async fn start(tag: &str) -> anyhow::Result<Option<Self>> {
        let apt = "apt-get install chromium chromium-driver";
        if !require_tool("chromium", apt) || !require_tool("chromedriver", apt) {
            return Ok(None);
        }
        let port = free_ports(1)?;
        let driver = Child::spawn(
            "chromedriver",
            "chromedriver",
            &[format!("--port={port}")],
            &[],
        )?;
        let profile = std::env::temp_dir().join(format!("fleet-{tag}-{}", std::process::id()));
        let caps = serde_json::json!({
            "goog:chromeOptions": {
                "binary": "/usr/bin/chromium",
                "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                         "--disable-background-networking", "--disable-component-update", "--disable-sync",
                         "--window-size=1400,850", format!("--user-data-dir={}", profile.display())]
            }
        });
        let caps = caps.as_object().cloned().unwrap_or_default();
        // Zenoh's TLS and the WebDriver client both bring rustls, with different crypto
        // backends between them, so rustls cannot pick one by itself: name it once per process
        // (a second call finds it installed, which is fine).
        let _ = rustls::crypto::aws_lc_rs::default_provider().install_default();
        let client = wait_for(Duration::from_secs(20), "chromedriver", || {
            let caps = caps.clone();
            async move {
                fantoccini::ClientBuilder::rustls()
                    .ok()?
                    .capabilities(caps)
                    .connect(&format!("http://127.0.0.1:{port}"))
                    .await
                    .ok()
            }
        })
        .await?;
        Ok(Some(Self {
            client,
            _driver: driver,
            profile,
        }))
    }

    /// Close the window, stop the driver and remove the profile.
    pub async fn close(self) {
        let _ = self.client.clone().close().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_ports_are_free_below_the_ephemeral_range_and_never_handed_out_twice() {
        let low = ephemeral_low();
        let a = free_ports(50).expect("a run of 50");
        let b = free_ports(50).expect("another");
        assert!(
            u32::from(a) + 50 <= low && u32::from(b) + 50 <= low,
            "{a} {b} {low}"
        );
        assert!(a.abs_diff(b) >= 50, "{a} and {b} overlap");
        for p in a..a + 50 {
            TcpListener::bind(("127.0.0.1", p)).expect("free");
        }
    }
}
