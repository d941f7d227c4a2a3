//! The dashboard in a real browser: headless Chromium through ChromeDriver loads the page
//! served by a running station with a simulated fleet, sees its three vessels appear, plans a
//! mission by clicking the map (refused while disarmed, with the vessel's reason shown; sent
//! once armed), and presses e-stop, one vessel's button and then Space for all. On the way
//! it checks that the vessels' camera thumbnails and detections reach the panel. A second
//! test opens two browsers at once: the one with the operator token commands, the other sees
//! everything and can e-stop, and cannot command.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use fantoccini::Locator;
use fantoccini::actions::{
    InputSource, MOUSE_BUTTON_LEFT, MOUSE_BUTTON_RIGHT, MouseActions, PointerAction,
};
use fleet_tests::{Api, Browser, free_ports, wait_for};

/// Click the element `css` after scrolling it to the middle of its scrolling column: a button
/// at the bottom edge of the vessels' column is partly clipped, and WebDriver clicks its
/// centre, which the column then receives.
async fn click_in_view(browser: &fantoccini::Client, css: &str) -> anyhow::Result<()> {
    let element = browser.find(Locator::Css(css)).await?;
    browser
        .execute(
            "arguments[0].scrollIntoView({block: 'center'});",
            vec![serde_json::to_value(&element)?],
        )
        .await?;
    element.click().await?;
    Ok(())
}
use ground_station::cli::start;
use ground_station::station::StationConfig;
use shared::bus::ZenohArgs;
use vessel::services::{FleetOptions, Warp, run_fleet};

#[tokio::test(flavor = "multi_thread")]
async fn dashboard_shows_the_fleet_and_its_estop_buttons_work() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let Some(browser_handle) = Browser::start("dash").await? else {
        return Ok(());
    };
    let zenoh_port = free_ports(1)?;
    let endpoint = format!("tcp/127.0.0.1:{zenoh_port}");
    let recordings = std::env::temp_dir().join(format!("fleet-dash-rec-{}", std::process::id()));
    let running = start(
        &ZenohArgs::loopback(vec![endpoint.clone()], vec![]),
        "127.0.0.1:0".parse()?,
        "dash-token".into(),
        StationConfig {
            recordings_dir: recordings.clone(),
            ..StationConfig::default()
        },
    )
    .await?;
    let mut fleet = FleetOptions::new(3);
    fleet.warp = Warp::Factor(1.0);
    fleet.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    let stop = Arc::new(AtomicBool::new(false));
    let sim = tokio::spawn(run_fleet(fleet, stop.clone()));
    let api = Api::new(format!("http://{}", running.http), "dash-token".into());

    let browser = &browser_handle.client;

    let result = async {
        browser.goto(&format!("http://{}/", running.http)).await?;
        for id in ["wamv-1", "wamv-2", "wamv-3"] {
            let panel = browser
                .wait()
                .at_most(Duration::from_secs(30))
                .for_element(Locator::Css(&format!(
                    "[data-vessel=\"{id}\"][data-alive=\"true\"]"
                )))
                .await?;
            assert!(panel.text().await?.contains(id));
        }

        // The forward camera sees the start gate's buoys: a thumbnail shows, and the panel
        // lists what was detected.
        let thumb = "[data-vessel=\"wamv-1\"] .cameras img.thumb[data-camera=\"0\"]";
        browser
            .wait()
            .at_most(Duration::from_secs(20))
            .for_element(Locator::Css(thumb))
            .await?;
        let decoded = wait_for(Duration::from_secs(10), "thumbnail decoded", || async {
            let js = format!("return document.querySelector('{thumb}').naturalWidth");
            let w = browser.execute(&js, vec![]).await.ok()?.as_u64()?;
            (w > 0).then_some(w)
        })
        .await?;
        assert_eq!(decoded, 256, "thumbnails are 256 px wide");
        wait_for(Duration::from_secs(10), "detections listed", || async {
            let dd = browser
                .find(Locator::Css("[data-vessel=\"wamv-1\"] .detections"))
                .await
                .ok()?;
            dd.text().await.ok()?.contains("buoy").then_some(())
        })
        .await?;
        // The simulated battery: nearly full a few seconds in, at a pack's voltage.
        let battery = wait_for(Duration::from_secs(10), "battery shown", || async {
            let dd = browser
                .find(Locator::Css("[data-vessel=\"wamv-1\"] .battery"))
                .await
                .ok()?;
            let text = dd.text().await.ok()?;
            let mut parts = text.split(" · ");
            let charge: f64 = parts.next()?.strip_suffix(" %")?.parse().ok()?;
            let volts: f64 = parts.next()?.strip_suffix(" V")?.parse().ok()?;
            Some((charge, volts, text))
        })
        .await?;
        assert!(
            (95.0..=100.0).contains(&battery.0) && (21.0..=29.4).contains(&battery.1),
            "battery {}",
            battery.2
        );

        // The start gate's buoys are mapped: the panel counts obstacle cells and the
        // planner's hulls from the map updates, and the station serves the whole grid.
        let summary = wait_for(Duration::from_secs(20), "wamv-1's map", || async {
            let dd = browser
                .find(Locator::Css("[data-vessel=\"wamv-1\"] .map-summary"))
                .await
                .ok()?;
            let text = dd.text().await.ok()?;
            let count = |k: usize| -> Option<u32> {
                text.split(" · ").nth(k)?.split(' ').next()?.parse().ok()
            };
            (count(1)? > 0 && count(2)? > 0).then_some(text)
        })
        .await?;
        eprintln!("wamv-1's map: {summary}");
        // The grid's image holds painted obstacle cells (opaque red) and open water.
        let js = "const g = window.dashboard.vessels.get('wamv-1').grid; \
                  const d = g.ctx.getImageData(0, 0, g.cols, g.rows).data; \
                  let red = 0, water = 0; \
                  for (let k = 0; k < d.length; k += 4) { \
                    if (d[k + 3] > 128 && d[k] > 200) red++; else if (d[k + 3] > 0) water++; } \
                  return [red, water];";
        let painted = browser.execute(js, vec![]).await?;
        let (red, water) = (
            painted[0].as_u64().unwrap_or(0),
            painted[1].as_u64().unwrap_or(0),
        );
        assert!(
            red > 0 && water > 1000,
            "painted {red} obstacle and {water} water cells"
        );
        let grid: serde_json::Value =
            reqwest::get(format!("http://{}/api/vessels/wamv-1/map", running.http))
                .await?
                .json()
                .await?;
        assert_eq!(grid["full"], true, "a snapshot");
        assert!(
            grid["patches"].as_array().is_some_and(|p| !p.is_empty()),
            "the station holds the vessel's grid"
        );

        // The world's pinger (config/worlds/marina-bay.toml: 40 m south, 35 m west of the
        // datum) is heard: the panel shows the latest bearing and the estimate, and the
        // dashboard holds the fix it draws.
        let pinger = wait_for(
            Duration::from_secs(30),
            "wamv-1's pinger estimate",
            || async {
                let dd = browser
                    .find(Locator::Css("[data-vessel=\"wamv-1\"] .acoustic-summary"))
                    .await
                    .ok()?;
                let text = dd.text().await.ok()?;
                text.contains("pings").then_some(text)
            },
        )
        .await?;
        eprintln!("wamv-1's pinger: {pinger}");
        let js = "const a = window.dashboard.vessels.get('wamv-1').acoustic; \
                  return [a.pinger.north_m, a.pinger.east_m, a.bearing_rad, \
                          a.origin.north_m, a.origin.east_m];";
        let fix = browser.execute(js, vec![]).await?;
        let at = |k: usize| fix[k].as_f64().unwrap_or(f64::NAN);
        // Heard from a vessel drifting near its spawn, range is loose; the bearing is not (a
        // fix that slipped a cycle is 2.5° off).
        let bearing = (-35.0 - at(4)).atan2(-40.0 - at(3));
        let off = (at(2) - bearing).sin().abs();
        assert!(off < 0.08, "bearing {:.3} rad against {bearing:.3}", at(2));
        assert!(
            at(0).is_finite() && at(1).is_finite(),
            "an estimate: {fix:?}"
        );

        // The simulator's world reaches the page (drawn as the "world" layer).
        let objects = wait_for(Duration::from_secs(15), "the simulated world", || async {
            let js = "const v = window.dashboard.vessels.get('wamv-1'); \
                      return v && v.world ? v.world.objects.length : null;";
            browser.execute(js, vec![]).await.ok()?.as_u64()
        })
        .await?;
        assert!(objects >= 4, "{objects} world objects");
        // Layers toggle from their boxes.
        for layer in ["detections", "trails"] {
            let boxed = format!("#layers input[data-layer=\"{layer}\"]");
            let js = format!("return window.dashboard.layers['{layer}'];");
            browser.find(Locator::Css(&boxed)).await?.click().await?;
            assert_eq!(browser.execute(&js, vec![]).await?, false, "{layer} off");
            browser.find(Locator::Css(&boxed)).await?.click().await?;
            assert_eq!(browser.execute(&js, vec![]).await?, true, "{layer} on");
        }
        // The live plots fill with the last seconds of speed, heading and thrust.
        wait_for(Duration::from_secs(15), "plot points", || async {
            let js = "const p = window.dashboard.vessels.get('wamv-1').plots; \
                      return [p.speed.length, p.heading.length, p.thrust.length];";
            let lens = browser.execute(js, vec![]).await.ok()?;
            let len = |k: usize| lens[k].as_u64().unwrap_or(0);
            (len(0) > 20 && len(1) > 20 && len(2) > 2).then_some(())
        })
        .await?;

        // Plan two waypoints north of the fleet by clicking the map.
        let button =
            |action: &str| format!("button[data-action=\"{action}\"][data-vessel=\"wamv-1\"]");
        browser
            .find(Locator::Id("token"))
            .await?
            .send_keys("dash-token")
            .await?;
        // Record the rest of the session from the header's button.
        browser.find(Locator::Id("record")).await?.click().await?;
        let file = wait_for(Duration::from_secs(10), "recording started", || async {
            let text = browser
                .find(Locator::Id("rec-status"))
                .await
                .ok()?
                .text()
                .await
                .ok()?;
            let file = text.split(' ').next()?.to_owned();
            file.ends_with(".mcap").then_some(file)
        })
        .await?;
        click_in_view(browser, &button("plan")).await?;
        let map = browser.find(Locator::Id("map")).await?;
        for dy in [-80.0, -160.0] {
            let click = MouseActions::new("mouse".into())
                .then(PointerAction::MoveToElement {
                    element: map.clone(),
                    duration: None,
                    x: 0.0,
                    y: dy,
                })
                .then(PointerAction::Down {
                    button: MOUSE_BUTTON_LEFT,
                })
                .then(PointerAction::Up {
                    button: MOUSE_BUTTON_LEFT,
                });
            browser.perform_actions(click).await?;
        }
        let plan = browser.find(Locator::Css(&button("plan"))).await?;
        assert_eq!(plan.text().await?, "Planning (2)");
        // A third waypoint, deleted again with a right click; the second dragged 40 px east.
        let at = |x: f64, y: f64| PointerAction::MoveToElement {
            element: map.clone(),
            duration: None,
            x,
            y,
        };
        let press = |button| PointerAction::Down { button };
        let release = |button| PointerAction::Up { button };
        browser
            .perform_actions(
                MouseActions::new("mouse".into())
                    .then(at(60.0, -160.0))
                    .then(press(MOUSE_BUTTON_LEFT))
                    .then(release(MOUSE_BUTTON_LEFT)),
            )
            .await?;
        assert_eq!(plan.text().await?, "Planning (3)");
        browser
            .perform_actions(
                MouseActions::new("mouse".into())
                    .then(at(60.0, -160.0))
                    .then(press(MOUSE_BUTTON_RIGHT))
                    .then(release(MOUSE_BUTTON_RIGHT)),
            )
            .await?;
        assert_eq!(plan.text().await?, "Planning (2)", "right click deletes");
        let second = "const p = window.dashboard.plan().points[1]; return [p[0], p[1]];";
        let before = browser.execute(second, vec![]).await?;
        browser
            .perform_actions(
                MouseActions::new("mouse".into())
                    .then(at(0.0, -160.0))
                    .then(press(MOUSE_BUTTON_LEFT))
                    .then(PointerAction::MoveBy {
                        duration: Some(Duration::from_millis(100)),
                        x: 40.0,
                        y: 0.0,
                    })
                    .then(release(MOUSE_BUTTON_LEFT)),
            )
            .await?;
        let after = browser.execute(second, vec![]).await?;
        let px_per_m = browser
            .execute("return window.dashboard.view.pxPerM;", vec![])
            .await?
            .as_f64()
            .unwrap_or(1.0);
        let moved_east = after[1].as_f64().unwrap_or(0.0) - before[1].as_f64().unwrap_or(0.0);
        let moved_north = after[0].as_f64().unwrap_or(0.0) - before[0].as_f64().unwrap_or(0.0);
        assert!(
            (moved_east - 40.0 / px_per_m).abs() < 2.0 / px_per_m
                && moved_north.abs() < 2.0 / px_per_m,
            "dragged by ({moved_north}, {moved_east}) m at {px_per_m} px/m"
        );
        assert_eq!(plan.text().await?, "Planning (2)", "a drag adds nothing");
        // Disarmed: the vessel refuses, and the operator sees why.
        click_in_view(browser, &button("send-mission")).await?;
        let toast = browser
            .wait()
            .at_most(Duration::from_secs(10))
            .for_element(Locator::Css("#toast.show.error"))
            .await?;
        let text = toast.text().await?;
        assert!(text.contains("not armed"), "toast: {text}");
        click_in_view(browser, &button("arm")).await?;
        wait_for(Duration::from_secs(10), "wamv-1 armed", || async {
            let v = api.vessel("wamv-1").await?;
            (v["armed"] == true).then_some(())
        })
        .await?;
        click_in_view(browser, &button("send-mission")).await?;
        let v = wait_for(Duration::from_secs(10), "wamv-1 on its mission", || async {
            let v = api.vessel("wamv-1").await?;
            (v["mission"] == "waypoints").then_some(v)
        })
        .await?;
        assert_eq!(v["mission_waypoints"], 2, "{v}");
        assert_eq!(v["mode"], "autonomous", "{v}");
        // The vessel moves off towards the first waypoint, north.
        let north0 = v["north_m"].as_f64().unwrap_or(0.0);
        wait_for(Duration::from_secs(20), "wamv-1 under way", || async {
            let v = api.vessel("wamv-1").await?;
            (v["north_m"].as_f64()? > north0 + 1.0).then_some(())
        })
        .await?;
        // The simulator's referee scores the mission in the vessel's panel.
        let score = wait_for(
            Duration::from_secs(10),
            "the referee's score line",
            || async {
                let text = browser
                    .find(Locator::Css(".vessel[data-vessel=\"wamv-1\"] .task-score"))
                    .await
                    .ok()?
                    .text()
                    .await
                    .ok()?;
                text.starts_with("waypoints").then_some(text)
            },
        )
        .await?;
        assert!(score.contains("0 contacts"), "{score}");
        assert!(score.contains("gates 0/1"), "{score}");
        let shot = browser.screenshot().await?;
        std::fs::write(
            std::env::temp_dir().join("fleet-dashboard-mission.png"),
            shot,
        )?;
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

        // E-stop every vessel from the keyboard: Space anywhere but in the token box.
        browser
            .find(Locator::Css("body"))
            .await?
            .send_keys(" ")
            .await?;
        for id in ["wamv-2", "wamv-3"] {
            wait_for(
                Duration::from_secs(10),
                &format!("{id} killed by e-stop all"),
                || async {
                    let v = api.vessel(id).await?;
                    (v["killed"] == true && v["estop_requested"] == true).then_some(())
                },
            )
            .await?;
        }
        let shot = browser.screenshot().await?;
        std::fs::write(std::env::temp_dir().join("fleet-dashboard.png"), shot)?;

        // Stop the recording; the list offers it for download with its figures.
        browser.find(Locator::Id("record")).await?.click().await?;
        wait_for(Duration::from_secs(10), "recording stopped", || async {
            let text = browser
                .find(Locator::Css("#toast.show"))
                .await
                .ok()?
                .text()
                .await
                .ok()?;
            (text.contains(&file) && text.contains("messages")).then_some(())
        })
        .await?;
        browser
            .find(Locator::Css("#recordings summary"))
            .await?
            .click()
            .await?;
        let row = wait_for(Duration::from_secs(10), "the recording listed", || async {
            let li = browser
                .find(Locator::Css("#recording-list li"))
                .await
                .ok()?;
            let text = li.text().await.ok()?;
            text.contains("msgs").then_some(text)
        })
        .await?;
        assert!(row.contains(&file), "{row}");
        let href = browser
            .find(Locator::Css("#recording-list a"))
            .await?
            .attr("href")
            .await?
            .unwrap_or_default();
        let bytes = reqwest::get(format!("http://{}{href}", running.http))
            .await?
            .bytes()
            .await?;
        let messages = ground_station::recording::reader::read_all(&bytes)?;
        assert!(
            messages
                .iter()
                .any(|m| m.topic == "fleet/wamv-1/cmd/mission"),
            "the mission sent from the map is in the recording"
        );

        // The fleet stops: the header raises the alarm for each vessel.
        stop.store(true, Ordering::Relaxed);
        let alarm = wait_for(Duration::from_secs(15), "the stale alarm", || async {
            let el = browser
                .find(Locator::Css("#alarm:not([hidden])"))
                .await
                .ok()?;
            let text = el.text().await.ok()?;
            (text.contains("wamv-1") && text.contains("wamv-2")).then_some(text)
        })
        .await?;
        eprintln!("alarm: {alarm}");
        anyhow::Ok(())
    }
    .await;
    browser_handle.close().await;
    stop.store(true, Ordering::Relaxed);
    sim.await??;
    running.station.close().await;
    let _ = std::fs::remove_dir_all(&recordings);
    result
}

/// Wait until `browser`'s toast shows an error and return its text.
async fn error_toast(browser: &fantoccini::Client) -> anyhow::Result<String> {
    let toast = browser
        .wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("#toast.show.error"))
        .await?;
    Ok(toast.text().await?)
}

/// Wait until `browser` shows `id`'s panel with `attr` = `value`.
async fn panel_shows(
    browser: &fantoccini::Client,
    id: &str,
    attr: &str,
    value: &str,
) -> anyhow::Result<()> {
    browser
        .wait()
        .at_most(Duration::from_secs(15))
        .for_element(Locator::Css(&format!(
            "[data-vessel=\"{id}\"][data-{attr}=\"{value}\"]"
        )))
        .await?;
    Ok(())
}

#[tokio::test(flavor = "multi_thread")]
async fn several_browsers_see_one_fleet_and_only_the_token_holder_commands() -> anyhow::Result<()> {
    let _serial = crate::SERIAL.lock().await;
    let Some(operator_handle) = Browser::start("operator").await? else {
        return Ok(());
    };
    let Some(viewer_handle) = Browser::start("viewer").await? else {
        return Ok(());
    };
    let zenoh_port = free_ports(1)?;
    let endpoint = format!("tcp/127.0.0.1:{zenoh_port}");
    let running = start(
        &ZenohArgs::loopback(vec![endpoint.clone()], vec![]),
        "127.0.0.1:0".parse()?,
        "many-token".into(),
        StationConfig::default(),
    )
    .await?;
    let mut fleet = FleetOptions::new(2);
    fleet.warp = Warp::Factor(1.0);
    fleet.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    let stop = Arc::new(AtomicBool::new(false));
    let sim = tokio::spawn(run_fleet(fleet, stop.clone()));
    let api = Api::new(format!("http://{}", running.http), "many-token".into());
    let (operator, viewer) = (&operator_handle.client, &viewer_handle.client);
    let button =
        |action: &str, id: &str| format!("button[data-action=\"{action}\"][data-vessel=\"{id}\"]");

    let result = async {
        for browser in [operator, viewer] {
            browser.goto(&format!("http://{}/", running.http)).await?;
            for id in ["wamv-1", "wamv-2"] {
                panel_shows(browser, id, "alive", "true").await?;
            }
        }

        // The operator, holding the token, arms wamv-1; the viewer's page shows it armed.
        operator
            .find(Locator::Id("token"))
            .await?
            .send_keys("many-token")
            .await?;
        operator
            .find(Locator::Css(&button("arm", "wamv-1")))
            .await?
            .click()
            .await?;
        panel_shows(viewer, "wamv-1", "armed", "true").await?;

        // The viewer cannot command: without a token the page says so and sends nothing; with
        // a wrong one the station refuses and the page shows its reason.
        viewer
            .find(Locator::Css(&button("arm", "wamv-2")))
            .await?
            .click()
            .await?;
        let text = error_toast(viewer).await?;
        assert!(text.contains("operator token"), "toast: {text}");
        viewer
            .find(Locator::Id("token"))
            .await?
            .send_keys("not-the-token")
            .await?;
        // The first toast fades before the station's answer is read.
        tokio::time::sleep(Duration::from_millis(4500)).await;
        viewer
            .find(Locator::Css(&button("arm", "wamv-2")))
            .await?
            .click()
            .await?;
        let text = error_toast(viewer).await?;
        assert!(text.contains("needs the operator token"), "toast: {text}");
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let v = api.vessel("wamv-2").await.expect("wamv-2 row");
        assert_eq!(v["armed"], false, "a viewer armed a vessel: {v}");

        // But any viewer can e-stop, and every page shows the kill.
        viewer
            .find(Locator::Css(&button("estop", "wamv-1")))
            .await?
            .click()
            .await?;
        for browser in [viewer, operator] {
            panel_shows(browser, "wamv-1", "killed", "true").await?;
        }
        let v = api.vessel("wamv-1").await.expect("wamv-1 row");
        assert_eq!(v["estop_requested"], true, "{v}");

        // Only the operator re-arms; both pages follow.
        operator
            .find(Locator::Css(&button("arm", "wamv-1")))
            .await?
            .click()
            .await?;
        for browser in [operator, viewer] {
            panel_shows(browser, "wamv-1", "armed", "true").await?;
            panel_shows(browser, "wamv-1", "killed", "false").await?;
        }
        anyhow::Ok(())
    }
    .await;
    operator_handle.close().await;
    viewer_handle.close().await;
    stop.store(true, Ordering::Relaxed);
    sim.await??;
    running.station.close().await;
    result
}
