//! Per-class precision, recall and range error (signed mean and RMS per 10 m): `cargo run --release -p vessel --example vision_stats -- FRAMES [HOUR_FROM HOUR_TO] [noextend]`.
//! `CALIBRATE_AT_H=18` takes the operator's hints at 18:00 instead of noon (what a LUT that
//! had followed the drift perfectly could do). With `NOISE_MODEL=path` it also writes the `--vision detections` noise model measured on
//! the frames (objects counted to 50 m, binned every 10 m) to `path`.

use vessel::sim::camera_scenes::evaluate;
use vessel::sim::detector::DetectionNoise;
use vessel::sim::render::Lighting;
use vessel::vision::camera::default_rig;
use vessel::vision::pipeline::VisionConfig;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let frames: u64 = args.get(1).map_or(Ok(200), |s| s.parse())?;
    let from: f64 = args.get(2).map_or(Ok(10.0), |s| s.parse())?;
    let to: f64 = args.get(3).map_or(Ok(14.0), |s| s.parse())?;
    let config = VisionConfig {
        extend_lut: args.get(4).is_none_or(|s| s != "noextend"),
        ..VisionConfig::default()
    };
    let e = evaluate(
        &default_rig(),
        &config,
        frames,
        |f| Lighting {
            time_of_day_h: from + (to - from) * f as f64 / frames as f64,
            cloud: (f % 5) as f64 * 0.1,
        },
        // The operator's hints at noon, or (to see what the drift costs) at CALIBRATE_AT_H.
        Lighting {
            time_of_day_h: std::env::var("CALIBRATE_AT_H").map_or(Ok(12.0), |h| h.parse())?,
            cloud: 0.0,
        },
        if std::env::var("NOISE_MODEL").is_ok() {
            50.0
        } else {
            40.0
        },
    );
    for (c, (a, b)) in &e.recall {
        let (p, q) = e.precision.get(c).copied().unwrap_or((0, 0));
        println!(
            "{c:10} recall {a}/{b} = {:.3}  precision {p}/{q} = {:.3}",
            *a as f64 / *b as f64,
            p as f64 / q.max(1) as f64
        );
    }
    if std::env::var("MISSES").is_ok() {
        for (f, o) in &e.misses {
            println!(
                "frame {f}: {:?} {:?} {:?} at {:.1} m, {:?}",
                o.class, o.colour, o.symbol, o.range_m, o.pixels.bbox
            );
        }
    }
    let q = e.frames / 4;
    println!(
        "recall by quarter: {:.3} {:.3} {:.3} {:.3}",
        e.recall_over(0..q),
        e.recall_over(q..2 * q),
        e.recall_over(2 * q..3 * q),
        e.recall_over(3 * q..e.frames)
    );
    println!(
        "overall recall {:.3} precision {:.3}; 18-22 m range RMS {:?}; classified px/frame {}",
        e.overall_recall(),
        e.overall_precision(),
        e.range_rms(18.0..22.0),
        e.classified_px / e.frames
    );
    // Range error per class and 10 m bin, signed (a bias shows here, not in the RMS).
    for c in e.recall.keys() {
        for bin in 0..5 {
            let window = f64::from(bin) * 10.0..f64::from(bin + 1) * 10.0;
            let errors: Vec<f64> = e
                .outcomes
                .iter()
                .filter(|o| format!("{:?}", o.class) == *c && window.contains(&o.range_m))
                .filter_map(|o| o.found?.range_m.map(|d| (d - o.range_m) / o.range_m))
                .collect();
            if errors.is_empty() {
                continue;
            }
            let n = errors.len() as f64;
            let mean = errors.iter().sum::<f64>() / n;
            let rms = (errors.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
            println!(
                "{c:10} {:2.0}-{:2.0} m: range error mean {:+.3}, RMS {:.3} of {} ranged",
                window.start, window.end, mean, rms, n
            );
        }
    }
    if let Ok(path) = std::env::var("NOISE_MODEL") {
        let command = format!(
            "NOISE_MODEL={path} cargo run --release -p vessel --example vision_stats -- {}",
            args[1..].join(" ")
        );
        let model = DetectionNoise::measure(&e, &[10.0, 20.0, 30.0, 40.0, 50.0], &command);
        model.check().map_err(anyhow::Error::msg)?;
        std::fs::write(&path, serde_json::to_string_pretty(&model)? + "\n")?;
        println!("wrote {path}");
    }
    Ok(())
}
