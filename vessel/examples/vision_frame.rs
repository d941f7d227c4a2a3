//! One frame of the evaluation, saved with its labels and detections:
//! `cargo run --release -p vessel --example vision_frame -- FRAME [HOUR] [CLOUD]` → /tmp/vf.png, /tmp/vf-labels.png.

use vessel::sim::camera_scenes::{calibrated_lut, random_scene, score, truth};
use vessel::sim::render::{Lighting, Renderer, albedo};
use vessel::vision::camera::default_rig;
use vessel::vision::lut::colour_of;
use vessel::vision::pipeline::{CameraVision, VisionConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let f: u64 = args.get(1).map_or(Ok(0), |s| s.parse())?;
    let hour: f64 = args.get(2).map_or(Ok(12.0), |s| s.parse())?;
    let cloud: f64 = args
        .get(3)
        .map_or(Ok((f % 5) as f64 * 0.1), |s| s.parse())?;
    let rig = default_rig();
    let camera = &rig[(f % 4) as usize];
    let mut lut = calibrated_lut(camera);
    let scene = random_scene(
        f,
        camera,
        Lighting {
            time_of_day_h: hour,
            cloud,
        },
    );
    let frame = Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), f);
    let t = truth(&scene, camera, &frame, 40.0);
    let r = CameraVision::new(camera, &VisionConfig::default()).process(
        &frame.image,
        &mut lut,
        scene.rpy_rad[0],
        scene.rpy_rad[1],
    );
    let s = score(camera, &t, &r.detections);
    for o in t.iter().filter(|o| o.counts) {
        println!(
            "truth {:?} {:?} {:?} {:.1} m {:?}",
            o.class, o.colour, o.symbol, o.range_m, o.pixels.bbox
        );
    }
    for (d, (_, v)) in r.detections.iter().zip(&s.claimed) {
        println!(
            "det {v:?} {:?} {:?} {:?} bbox {:?} conf {:.2}",
            d.class, d.colour, d.symbol, d.bbox, d.confidence
        );
    }
    frame.image.save("/tmp/vf.png")?;
    let mut labels = frame.image.clone();
    for p in labels.pixels_mut() {
        p.0 = match colour_of(lut.classify(p.0)) {
            None => [p.0[0] / 4, p.0[1] / 4, p.0[2] / 4],
            Some(c) => albedo(c).map(|x| (x * 320.0).min(255.0) as u8).into(),
        };
    }
    labels.save("/tmp/vf-labels.png")?;
    Ok(())
}
