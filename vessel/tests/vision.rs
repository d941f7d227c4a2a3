//! The vision pipeline on rendered frames with ground truth (paper §2.5): detection, ranging,
//! and the sparse pass against the dense baseline. Frames are generated from fixed seeds at
//! test time; nothing rendered is committed.

use shared::messages::{Colour, ObjectClass};
use vessel::sim::camera_scenes::{calibrated_lut, evaluate, random_scene, score, truth};
use vessel::sim::detector::DetectionNoise;
use vessel::sim::render::{Lighting, Renderer};
use vessel::vision::camera::default_rig;
use vessel::vision::lut::label_of;
use vessel::vision::pipeline::{CameraVision, VisionConfig};

/// Forty frames across the four cameras at noon under light cloud. The floors sit below what
/// the pipeline reaches today (buoys, totems and light buoys all found, placards 21 of 25;
/// precision 0.98; 2-3% range error at 20 m): the goal is 0.95 per class, which
/// placards do not yet meet (docs/vision.md).
#[test]
fn rendered_frames_at_noon_are_detected_and_ranged() {
    let e = evaluate(
        &default_rig(),
        &VisionConfig::default(),
        40,
        |_| Lighting {
            time_of_day_h: 12.0,
            cloud: 0.2,
        },
        Lighting::noon(),
        40.0,
    );
    for (class, (found, of)) in &e.recall {
        let (right, claimed) = e.precision.get(class).copied().unwrap_or((0, 0));
        eprintln!("{class}: recall {found}/{of}, precision {right}/{claimed}");
    }
    let (recall, precision) = (e.overall_recall(), e.overall_precision());
    eprintln!("recall {recall:.3}, precision {precision:.3}");
    assert!(recall >= 0.9, "recall {recall:.3}");
    assert!(precision >= 0.95, "precision {precision:.3}");
    for (class, floor) in [
        ("Buoy", 0.85),
        ("Totem", 0.85),
        ("LightBuoy", 0.88),
        ("Placard", 0.7),
    ] {
        let (found, of) = e.recall[class];
        assert!(found as f64 >= floor * of as f64, "{class}: {found}/{of}");
    }
    let rms = e.range_rms(17.0..23.0).expect("objects near 20 m");
    assert!(rms <= 0.05, "range error at 20 m: {rms:.3} RMS");
    // The sparse pass samples under 1% of the pixels.
    let fraction = e.sampled_px as f64 / (e.frames as f64 * 1280.0 * 720.0);
    assert!(fraction < 0.01, "sampled {fraction:.4} of the pixels");

    // `--vision detections` draws from the committed model: it must still say what the
    // pipeline does, class by class, at these objects' ranges.
    let model = DetectionNoise::committed().expect("committed model");
    for class in [ObjectClass::Buoy, ObjectClass::Totem, ObjectClass::Placard] {
        let of: Vec<_> = e.outcomes.iter().filter(|o| o.class == class).collect();
        let measured = of.iter().filter(|o| o.found.is_some()).count() as f64 / of.len() as f64;
        let predicted = of
            .iter()
            .map(|o| model.recall_at(class, o.range_m).expect("in range"))
            .sum::<f64>()
            / of.len() as f64;
        eprintln!(
            "{class:?}: measured {measured:.2}, model {predicted:.2} over {}",
            of.len()
        );
        assert!(
            (measured - predicted).abs() <= 0.15,
            "{class:?}: the model says {predicted:.2}, the pipeline found {measured:.2}: \
             re-measure config/vision-noise.json (docs/vision.md)"
        );
    }
}

/// A detection goes on the wire as `fleet/{id}/detections` carries it, placed where the truth
/// is, and survives the codec.
#[test]
fn detections_go_on_the_wire_placed_in_the_ned_frame() {
    use shared::codec::{Envelope, decode, encode};
    use shared::messages::{Detections, NorthEast};
    let rig = default_rig();
    let camera = &rig[0];
    let buoy = vessel::sim::world::WorldObject::buoy(Colour::Red, 20.0, 3.0, 0.5);
    let scene = vessel::sim::camera_scenes::CameraScene {
        objects: vec![buoy],
        vessels: Vec::new(),
        position_ned_m: nalgebra::Vector3::zeros(),
        rpy_rad: [0.0; 3],
        time_s: 0.0,
        lighting: Lighting::noon(),
    };
    let frame = Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), 3);
    let r = CameraVision::new(camera, &VisionConfig::default()).process(
        &frame.image,
        &mut calibrated_lut(camera),
        0.0,
        0.0,
    );
    assert_eq!(r.detections.len(), 1, "{:?}", r.detections);
    // The forward camera sits 1.5 m ahead of the body origin; the vessel heads north.
    let at = NorthEast {
        north_m: 1.5,
        east_m: 0.0,
    };
    let m = r.detections[0].to_message(0, Some((at, 0.0)));
    let p = m.position.expect("ranged and placed");
    assert!(
        (p.north_m - 20.0).abs() < 0.6 && (p.east_m - 3.0).abs() < 0.3,
        "{p:?}"
    );
    assert!(m.range_variance_m2.expect("variance") > 0.0);
    let body = Detections {
        camera: Some(0),
        objects: vec![m.clone()],
    };
    let bytes = encode(&Envelope::new(1, 2, 3, body)).expect("encodes");
    let back = decode::<Detections>(&bytes).expect("decodes");
    assert_eq!(back.body.objects, vec![m]);
}

/// The sparse pipeline finds what the dense baseline finds on the same frames.
#[test]
fn the_sparse_pass_finds_what_the_dense_baseline_finds() {
    let rig = default_rig();
    let camera = &rig[2];
    let config = VisionConfig {
        extend_lut: false,
        ..VisionConfig::default()
    };
    let vision = CameraVision::new(camera, &config);
    let renderer = Renderer::new(camera.model());
    let lut = calibrated_lut(camera);
    let (mut sparse_found, mut dense_found) = (0, 0);
    for seed in 0..6 {
        let scene = random_scene(500 + seed, camera, Lighting::noon());
        let frame = renderer.render(&scene.scene(), &scene.camera_pose(camera), seed);
        let t = truth(&scene, camera, &frame, 40.0);
        let (roll, pitch) = (scene.rpy_rad[0], scene.rpy_rad[1]);
        let sparse = vision.process(&frame.image, &mut lut.clone(), roll, pitch);
        let dense = vision.process_dense(&frame.image, &mut lut.clone(), roll, pitch);
        let found = |d| score(camera, &t, d).found();
        sparse_found += found(&sparse.detections);
        dense_found += found(&dense.detections);
        // The dense pass classifies every pixel; the sparse one a small share of them.
        assert_eq!(dense.classified_px, 1280 * 720);
        assert!(
            sparse.classified_px < dense.classified_px / 4,
            "{}",
            sparse.classified_px
        );
    }
    eprintln!("found: sparse {sparse_found}, dense {dense_found}");
    assert!(
        sparse_found + 1 >= dense_found,
        "sparse {sparse_found} vs dense {dense_found}"
    );
}

/// However the LUT extends itself over a run of frames, open water never takes a colour that
/// makes a detection on its own. (Bright grazing reflections can take white, which only counts
/// around a placard's symbol; that costs scanning, see docs/vision.md.)
#[test]
fn the_lut_never_takes_open_water_for_an_object_colour() {
    let rig = default_rig();
    let camera = &rig[0];
    let vision = CameraVision::new(camera, &VisionConfig::default());
    let renderer = Renderer::new(camera.model());
    let mut lut = calibrated_lut(camera);
    let before: usize = Colour::ALL.iter().map(|c| lut.cells_of(*c)).sum();
    let (mut added, mut removed) = (0, 0);
    let mut water = Vec::new();
    for seed in 0..8 {
        let light = Lighting {
            time_of_day_h: 12.0 + 0.5 * seed as f64,
            cloud: 0.3,
        };
        let scene = random_scene(900 + seed, camera, light);
        let frame = renderer.render(&scene.scene(), &scene.camera_pose(camera), seed);
        let r = vision.process(&frame.image, &mut lut, scene.rpy_rad[0], scene.rpy_rad[1]);
        added += r.lut_cells_added;
        removed += r.lut_cells_removed;
        // Open water along the bottom of the frame, away from every object.
        let clear = |u: u32| {
            frame.objects.iter().chain(&frame.vessels).all(|o| {
                o.bbox.is_none_or(|(u0, v0, u1, v1)| {
                    u + 3 < u0 || u > u1 + 3 || 700 + 3 < v0 || 700 > v1 + 3
                })
            })
        };
        water.extend(
            (0..1280)
                .step_by(7)
                .filter(|u| clear(*u))
                .map(|u| frame.image.get_pixel(u, 700).0),
        );
    }
    let after: usize = Colour::ALL.iter().map(|c| lut.cells_of(*c)).sum();
    eprintln!("cells {before} -> {after} ({added} added by extension, {removed} given back)");
    assert_eq!(after + removed, before + added);
    assert!(water.len() > 500);
    let white = label_of(Colour::White);
    let taken: Vec<_> = water
        .iter()
        .map(|p| lut.classify(*p))
        .filter(|l| *l != 0 && *l != white)
        .collect();
    assert!(
        taken.is_empty(),
        "{} water pixels took {taken:?}",
        taken.len()
    );
}

/// The RobotX light buoy's lamp shows red, green, blue or yellow: each is found on its black
/// post, as a light buoy, in its colour, by the long-focus forward camera from the
/// scan-the-code standoff and from twice as far. (Yellow was once taken for nothing at all:
/// the lamp patterns knew only red, green and blue.)
#[test]
fn the_lamp_is_read_in_each_of_its_four_colours() {
    use vessel::sim::camera_scenes::light_buoy;
    for lamp in [Colour::Red, Colour::Green, Colour::Blue, Colour::Yellow] {
        for range in [12.0, 24.0] {
            // At 0.3 s: the first colour's second.
            let (_, found) =
                long_focus_view(light_buoy(vec![lamp, Colour::Red], range, 0.0), 0.3, 0.2, 3);
            assert!(
                found
                    .iter()
                    .any(|d| d.class == ObjectClass::LightBuoy && d.colour == lamp),
                "{lamp:?} lamp at {range} m: {:?}",
                found
                    .iter()
                    .map(|d| (d.class, d.colour))
                    .collect::<Vec<_>>()
            );
        }
    }
}

/// A dock's placard filling the long-focus camera from a few metres runs off the image: its
/// angular size is of the part in view, so it is not ranged (it was put up to 1.9 m behind
/// the wall, and a docked hull was driven onto it). Seen whole, it is ranged as before.
#[test]
fn a_placard_cut_off_by_the_image_edge_keeps_its_bearing_and_goes_unranged() {
    use shared::messages::Symbol;
    use vessel::sim::camera_scenes::placard;
    let camera = &default_rig()[0];
    let ahead = camera.position_m[0];
    // Camera to board: 3-3.5 m cuts off its top and bottom (under 4 m), 6.5 m not.
    for (from_camera, whole) in [(9.0, true), (6.5, true), (3.5, false), (3.0, false)] {
        let board = placard(Colour::Red, Symbol::Cross, ahead + from_camera, 0.0, 180.0);
        let (frame, found) = long_focus_view(board, 0.0, 0.0, 5);
        let (u0, v0, u1, v1) = frame.objects[0].bbox.expect("in view");
        let cut = u0 == 0 || v0 == 0 || u1 + 1 >= camera.width || v1 + 1 >= camera.height;
        assert_eq!(cut, !whole, "{from_camera} m: {:?}", frame.objects[0].bbox);
        let found: Vec<_> = found
            .into_iter()
            .filter(|d| d.class == ObjectClass::Placard)
            .collect();
        assert!(!found.is_empty(), "{from_camera} m: no placard");
        for d in &found {
            assert!(
                d.bearing_rad.abs() < 0.02,
                "{from_camera} m: {}",
                d.bearing_rad
            );
            match (&d.range, whole) {
                (None, false) => {}
                (Some(r), true) => assert!(
                    (r.range_m - from_camera).abs() <= 0.05 * from_camera,
                    "{from_camera} m: ranged {}",
                    r.range_m
                ),
                (r, _) => panic!("{from_camera} m: {r:?}"),
            }
        }
    }
}

/// One object alone in front of the vessel at the origin, level, seen by the long-focus
/// forward camera at noon under `cloud`, at `time_s`: the frame (with its truth) and what the
/// pipeline found in it.
fn long_focus_view(
    object: vessel::sim::world::WorldObject,
    time_s: f64,
    cloud: f64,
    seed: u64,
) -> (
    vessel::sim::render::RenderedFrame,
    Vec<vessel::vision::pipeline::VisionDetection>,
) {
    use nalgebra::Vector3;
    use vessel::sim::camera_scenes::CameraScene;
    let camera = &default_rig()[0];
    let scene = CameraScene {
        objects: vec![object],
        vessels: Vec::new(),
        position_ned_m: Vector3::zeros(),
        rpy_rad: [0.0; 3],
        time_s,
        lighting: Lighting {
            time_of_day_h: 12.0,
            cloud,
        },
    };
    let frame =
        Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), seed);
    let mut lut = calibrated_lut(camera);
    let found = CameraVision::new(camera, &VisionConfig::default())
        .process(&frame.image, &mut lut, 0.0, 0.0)
        .detections;
    (frame, found)
}
