//! Debug one object: `cargo run -p vessel --example vision_one -- KIND RANGE [FACING ROLL YAW]`.
//! `HOUR`, `CLOUD` and `SEED` (the renderer's) set the light and the water's noise.

use nalgebra::Vector3;
use shared::messages::{Colour, Symbol};
use vessel::sim::camera_scenes::{CameraScene, calibrated_lut, light_buoy, placard, totem};
use vessel::sim::render::{Lighting, Renderer};
use vessel::sim::world::WorldObject;
use vessel::vision::camera::default_rig;
use vessel::vision::pipeline::{CameraVision, VisionConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).cloned().unwrap_or_else(|| "placard".into());
    let range: f64 = args.get(2).map_or(Ok(12.0), |s| s.parse())?;
    let facing: f64 = args.get(3).map_or(Ok(0.0), |s| s.parse())?;
    let roll: f64 = args.get(4).map_or(Ok(0.0), |s| s.parse())?;
    let yaw: f64 = args
        .get(5)
        .map_or(Ok(0.0), |s| s.parse::<f64>())?
        .to_radians();
    let rig = default_rig();
    // CAMERA=k picks the rig's camera k (0, the long-focus forward one, by default); the
    // object is placed on its axis.
    let k: usize = std::env::var("CAMERA").map_or(Ok(0), |c| c.parse())?;
    let cam = &rig[k.min(rig.len() - 1)];
    let (vessel_yaw, yaw) = (yaw, yaw + cam.yaw_deg.to_radians());
    let o = match kind.as_str() {
        "placard" => placard(
            Colour::Red,
            Symbol::Cross,
            range * yaw.cos(),
            range * yaw.sin(),
            yaw.to_degrees() + 180.0 + facing,
        ),
        // LAMP=yellow shows that colour first (the frame is at 0.2 s).
        "light" => {
            let first = env_colour("LAMP", Colour::Blue);
            light_buoy(vec![first, Colour::Red, Colour::Green], range, 0.0)
        }
        // COLOUR=white is a dock's finger post.
        "totem" => totem(
            env_colour("COLOUR", Colour::Yellow),
            range * yaw.cos(),
            range * yaw.sin(),
        ),
        _ => WorldObject::buoy(env_colour("COLOUR", Colour::Blue), range, 0.0, 0.5),
    };
    let scene = CameraScene {
        objects: vec![o],
        vessels: vec![],
        position_ned_m: Vector3::zeros(),
        rpy_rad: [roll.to_radians(), 0.0, vessel_yaw],
        time_s: 0.2,
        lighting: Lighting {
            time_of_day_h: std::env::var("HOUR").map_or(Ok(12.0), |h| h.parse())?,
            cloud: std::env::var("CLOUD").map_or(Ok(0.0), |c| c.parse())?,
        },
    };
    let mut lut = calibrated_lut(cam);
    let frame = Renderer::new(cam.model()).render(
        &scene.scene(),
        &scene.camera_pose(cam),
        std::env::var("SEED").map_or(Ok(1), |s| s.parse())?,
    );
    frame.image.save("/tmp/one.png")?;
    println!("truth {:?}", frame.objects);
    let v = CameraVision::new(cam, &VisionConfig::default());
    let r = v.process(&frame.image, &mut lut, roll.to_radians(), 0.0);
    for d in &r.detections {
        println!(
            "{:?} {:?} {:?} conf {:.2} bbox {:?} range {:?}",
            d.class, d.colour, d.symbol, d.confidence, d.bbox, d.range
        );
    }
    if let Some((u0, v0, u1, v1)) = frame.objects[0].bbox {
        for y in (v0..=v1).step_by(((v1 - v0) / 12).max(1) as usize) {
            let row: String = (u0..=u1)
                .map(|x| {
                    let l = lut.classify(frame.image.get_pixel(x, y).0);
                    char::from(b'.' + if l == 0 { 0 } else { l + 18 })
                })
                .collect();
            println!("{y:4} {row}");
        }
    }
    Ok(())
}

/// The colour named by the environment variable `var`, or `default`.
fn env_colour(var: &str, default: Colour) -> Colour {
    std::env::var(var)
        .ok()
        .and_then(|c| Colour::ALL.into_iter().find(|x| x.name() == c))
        .unwrap_or(default)
}
