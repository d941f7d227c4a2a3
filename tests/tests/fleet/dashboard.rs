//! The dashboard in a real browser: headless Chromium through ChromeDriver loads the page
//! served by a running station with a simulated fleet, sees the vessels appear, and presses
//! e-stop, one vessel's and then the all-vessels button.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use fantoccini::{ClientBuilder, Locator};
use fleet_tests::{Api, Child, free_ports, require_tool, wait_for};
use ground_station::cli::start;
use ground_station::station::StationConfig;
use shared::bus::ZenohArgs;
use vessel::services::{FleetOptions, Warp, run_fleet};

#[tokio::test(flavor = "multi_thread")]
async fn dashboard_shows_the_fleet_and_its_estop_buttons_work() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let apt = "apt-get install chromium chromium-driver";
    if !require_tool("chromium", apt) || !require_tool("chromedriver", apt) {
        return Ok(());
    }
    let zenoh_port = free_ports(1)?;
    let endpoint = format!("tcp/127.0.0.1:{zenoh_port}");
    let running = start(
        &ZenohArgs::loopback(vec![endpoint.clone()], vec![]),
        "127.0.0.1:0".parse()?,
        "dash-token".into(),
        StationConfig::default(),
    )
    .await?;
    let mut fleet = FleetOptions::new(2);
    fleet.warp = Warp::Factor(1.0);
    fleet.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    let stop = Arc::new(AtomicBool::new(false));
    let sim = tokio::spawn(run_fleet(fleet, stop.clone()));
    let api = Api::new(format!("http://{}", running.http), "dash-token".into());

    let driver_port = free_ports(1)?;
    let _driver = Child::spawn(
        "chromedriver",
        "chromedriver",
        &[format!("--port={driver_port}")],
        &[],
    )?;
    let profile = std::env::temp_dir().join(format!("fleet-dash-{}", std::process::id()));
    let caps = serde_json::json!({
        "goog:chromeOptions": {
            "binary": "/usr/bin/chromium",
            "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     "--window-size=1400,850", format!("--user-data-dir={}", profile.display())]
        }
    });
    let caps = caps.as_object().cloned().unwrap_or_default();
    let browser = wait_for(Duration::from_secs(20), "chromedriver", || {
        let caps = caps.clone();
        async move {
            ClientBuilder::rustls()
                .ok()?
                .capabilities(caps)
                .connect(&format!("http://127.0.0.1:{driver_port}"))
                .await
                .ok()
        }
    })
    .await?;

    let result = async {
        browser.goto(&format!("http://{}/", running.http)).await?;
        for id in ["wamv-1", "wamv-2"] {
            let panel = browser
                .wait()
                .at_most(Duration::from_secs(30))
                .for_element(Locator::Css(&format!(
                    "[data-vessel=\"{id}\"][data-alive=\"true\"]"
                )))
                .await?;
            assert!(panel.text().await?.contains(id));
        }
        browser
            .find(Locator::Css(
                "button[data-action=\"estop\"][data-vessel=\"wamv-1\"]",
            ))
            .await?
            .click()
            .await?;
        wait_for(Duration::from_secs(10), "wamv-1 killed", || async {
            let v = api.vessel("wamv-1").await?;
            (v["killed"] == true).then_some(())
        })
        .await?;
        browser
            .wait()
            .at_most(Duration::from_secs(10))
            .for_element(Locator::Css(
                "[data-vessel=\"wamv-1\"][data-killed=\"true\"]",
            ))
            .await?;
        let other = api.vessel("wamv-2").await.expect("wamv-2 row");
        assert_eq!(other["killed"], false, "only wamv-1 was stopped: {other}");

        browser
            .find(Locator::Id("estop-all"))
            .await?
            .click()
            .await?;
        wait_for(
            Duration::from_secs(10),
            "wamv-2 killed by e-stop all",
            || async {
                let v = api.vessel("wamv-2").await?;
                (v["killed"] == true && v["estop_requested"] == true).then_some(())
            },
        )
        .await?;
        let shot = browser.screenshot().await?;
        std::fs::write(std::env::temp_dir().join("fleet-dashboard.png"), shot)?;
        anyhow::Ok(())
    }
    .await;
    let _ = browser.close().await;
    stop.store(true, Ordering::Relaxed);
    sim.await??;
    running.station.close().await;
    let _ = std::fs::remove_dir_all(&profile);
    result
}
