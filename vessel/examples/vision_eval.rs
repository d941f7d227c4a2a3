//! Score the vision pipeline on rendered scenes and print what went wrong:
//! `cargo run -p vessel --example vision_eval -- FRAMES [HOUR] [SAVE_DIR]`.

use vessel::sim::camera_scenes::{Verdict, calibrated_lut, random_scene, score, truth};
use vessel::sim::render::{Lighting, Renderer};
use vessel::vision::camera::default_rig;
use vessel::vision::pipeline::{CameraVision, VisionConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let frames: u64 = args.get(1).map_or(Ok(20), |s| s.parse())?;
    let hour: f64 = args.get(2).map_or(Ok(12.0), |s| s.parse())?;
    let save = args.get(3).cloned();
    let mut config = VisionConfig::default();
    config.extend_lut = std::env::var("NO_EXTEND").is_err();
    let rig = default_rig();
    let mut luts: Vec<_> = rig.iter().map(calibrated_lut).collect();
    let visions: Vec<_> = rig.iter().map(|c| CameraVision::new(c, &config)).collect();
    let renderers: Vec<_> = rig.iter().map(|c| Renderer::new(c.model())).collect();
    let (mut tp, mut fn_, mut fp, mut claims) = (0, 0, 0, 0);
    let mut rel = Vec::new();
    let mut px = 0usize;
    for f in 0..frames {
        let k = (f % rig.len() as u64) as usize;
        let cam = &rig[k];
        let lut = &mut luts[k];
        let scene = random_scene(
            f,
            cam,
            Lighting {
                time_of_day_h: hour,
                cloud: 0.2,
            },
        );
        let frame = renderers[k].render(&scene.scene(), &scene.camera_pose(cam), f);
        let t = truth(&scene, cam, &frame, 40.0);
        let r = visions[k].process(&frame.image, lut, scene.rpy_rad[0], scene.rpy_rad[1]);
        px += r.classified_px;
        let s = score(cam, &t, &r.detections);
        let missed: Vec<_> = t
            .iter()
            .zip(&scene.objects)
            .filter(|(t, _)| t.counts)
            .collect();
        let mut bad = false;
        for (c, ok) in &s.found {
            if *ok {
                tp += 1
            } else {
                fn_ += 1;
                bad = true;
                let _ = c;
            }
        }
        for (_, v) in &s.claimed {
            if *v != Verdict::DontCare {
                claims += 1;
            }
            if *v == Verdict::Wrong {
                fp += 1;
                bad = true;
            }
        }
        for (t, d) in &s.ranges {
            if (18.0..22.0).contains(t) {
                rel.push((d - t) / t);
            }
        }
        if bad {
            println!("frame {f} cam {}:", cam.name);
            for ((t, _), (_, ok)) in missed.iter().zip(&s.found) {
                println!(
                    "  truth found={ok} {:?} {:?} {:?} r={:.1} px={:?}",
                    t.class, t.colour, t.symbol, t.range_m, t.pixels.bbox
                );
            }
            for (d, (_, v)) in r.detections.iter().zip(&s.claimed) {
                let p = cam.model().pixel(&d.ray_camera);
                println!(
                    "  det {v:?} {:?} {:?} {:?} at {:?} range {:?} conf {:.2}",
                    d.class,
                    d.colour,
                    d.symbol,
                    p.map(|p| (p.u as i32, p.v as i32)),
                    d.range.as_ref().map(|r| (r.range_m * 10.0).round() / 10.0),
                    d.confidence
                );
            }
            if let Some(dir) = &save {
                frame.image.save(format!("{dir}/frame{f}.png"))?;
                let mut labels = frame.image.clone();
                for p in labels.pixels_mut() {
                    let l = lut.classify(p.0);
                    p.0 = match vessel::vision::lut::colour_of(l) {
                        None => [p.0[0] / 4, p.0[1] / 4, p.0[2] / 4],
                        Some(c) => {
                            let a = vessel::sim::render::albedo(c);
                            [
                                (a.x * 320.0).min(255.0) as u8,
                                (a.y * 320.0).min(255.0) as u8,
                                (a.z * 320.0).min(255.0) as u8,
                            ]
                        }
                    };
                }
                labels.save(format!("{dir}/labels{f}.png"))?;
            }
        }
    }
    let rms = (rel.iter().map(|e| e * e).sum::<f64>() / rel.len().max(1) as f64).sqrt();
    println!(
        "recall {:.3} precision {:.3} (tp {tp} fn {fn_} fp {fp} claims {claims}); 20 m range rel RMS {:.3} over {}; px/frame {}",
        tp as f64 / (tp + fn_) as f64,
        1.0 - fp as f64 / claims as f64,
        rms,
        rel.len(),
        px / frames as usize
    );
    Ok(())
}
