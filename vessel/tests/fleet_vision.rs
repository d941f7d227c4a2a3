//! A simulated fleet's cameras on the bus, at both fidelities: `detections` (drawn from the
//! world with the measured noise) and `render` (drawn frames through the pixel pipeline). A
//! Zenoh subscriber on loopback sees `fleet/{id}/detections` place the start gate's buoys
//! where the world has them, and `fleet/{id}/camera/{n}` carry JPEG thumbnails that decode.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use shared::bus::ZenohArgs;
use shared::codec::decode;
use shared::messages::{CameraFrame, Colour, Detections, ObjectClass};
use vessel::services::{FleetOptions, Warp, run_fleet};
use vessel::sim::cameras::VisionMode;

#[derive(Default)]
struct Seen {
    detections: Vec<Detections>,
    frames: Vec<CameraFrame>,
}

async fn run(vision: VisionMode, duration_s: f64) -> Seen {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let observer = shared::bus::open(
        ZenohArgs::loopback(vec![endpoint.clone()], vec![])
            .config(&[])
            .expect("config"),
    )
    .await
    .expect("observer");
    let seen: Arc<Mutex<Seen>> = Arc::default();
    let sink = seen.clone();
    let _detections = observer
        .declare_subscriber("fleet/wamv-1/detections")
        .callback(move |s| {
            let env = decode::<Detections>(&s.payload().to_bytes()).expect("valid detections");
            sink.lock().expect("lock").detections.push(env.body);
        })
        .await
        .expect("subscriber");
    let sink = seen.clone();
    let _frames = observer
        .declare_subscriber("fleet/wamv-1/camera/*")
        .callback(move |s| {
            let env = decode::<CameraFrame>(&s.payload().to_bytes()).expect("valid frame");
            let key = s.key_expr().as_str().to_owned();
            assert_eq!(
                key,
                format!("fleet/wamv-1/camera/{}", env.body.camera),
                "a frame on its camera's key"
            );
            sink.lock().expect("lock").frames.push(env.body);
        })
        .await
        .expect("subscriber");
    let mut options = FleetOptions::new(1);
    options.vision = vision;
    options.warp = Warp::Factor(20.0);
    options.duration_s = Some(duration_s);
    options.zenoh = ZenohArgs::loopback(vec!["tcp/127.0.0.1:0".into()], vec![endpoint]);
    // Wait for the subscriber to be matched before the fleet starts publishing.
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    run_fleet(options, Arc::new(AtomicBool::new(false)))
        .await
        .expect("fleet runs");
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    observer.close().await.expect("close");
    let mut out = seen.lock().expect("lock");
    std::mem::take(&mut *out)
}

/// The red gate buoy (30 m N, 5 m W of the datum; the vessel starts a few metres south of it)
/// is detected and placed within `tolerance_m`.
fn red_gate_buoy_placed(seen: &Seen, tolerance_m: f64) -> usize {
    seen.detections
        .iter()
        .flat_map(|d| &d.objects)
        .filter(|o| o.class == ObjectClass::Buoy && o.colour == Colour::Red)
        .filter(|o| {
            let p = o.position.expect("placed");
            (p.north_m - 30.0).hypot(p.east_m + 5.0) < tolerance_m
        })
        .count()
}

fn thumbnails_decode(seen: &Seen) {
    assert!(!seen.frames.is_empty(), "no thumbnails");
    for f in &seen.frames {
        let img =
            image::load_from_memory_with_format(&f.jpeg, image::ImageFormat::Jpeg).expect("a JPEG");
        assert_eq!((img.width(), img.height()), (f.width_px, f.height_px));
        assert_eq!(img.width(), 256);
        assert!(
            f.jpeg.len() < 16_000,
            "{} bytes: too big for the link",
            f.jpeg.len()
        );
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn detections_mode_places_the_gate_buoys_and_sends_thumbnails() {
    let seen = run(VisionMode::Detections, 6.0).await;
    // 5 Hz for 6 s, one message per period.
    assert!(
        seen.detections.len() >= 25,
        "{} messages",
        seen.detections.len()
    );
    let placed = red_gate_buoy_placed(&seen, 2.0);
    eprintln!(
        "{} messages, red gate buoy placed {placed} times",
        seen.detections.len()
    );
    assert!(placed >= 15, "red gate buoy placed {placed} times");
    thumbnails_decode(&seen);
}

#[tokio::test(flavor = "multi_thread")]
async fn render_mode_runs_the_pixel_pipeline_on_the_bus() {
    let seen = run(VisionMode::Render, 4.0).await;
    assert!(
        seen.detections.len() >= 15,
        "{} messages",
        seen.detections.len()
    );
    // The cameras take turns, so the forward camera's frames are a quarter of them.
    let placed = red_gate_buoy_placed(&seen, 3.0);
    eprintln!(
        "{} messages, red gate buoy placed {placed} times",
        seen.detections.len()
    );
    assert!(placed >= 2, "red gate buoy placed {placed} times");
    let cameras: std::collections::BTreeSet<u8> = seen
        .detections
        .iter()
        .flat_map(|d| d.objects.iter().map(|o| o.camera))
        .collect();
    assert!(!cameras.is_empty());
    thumbnails_decode(&seen);
}
