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

/// The measure: 200 frames across the four cameras from 10:00 to 14:00 under cloud
/// from 0 to 0.4, one table per camera seeded from the noon hints and learning as it goes,
/// objects counted to 40 m. Every class is found and claimed rightly at least 95% of the time
/// (on 2026-12-22: buoys 0.98 / 0.98, totems 1.0 / 0.99, light buoys 1.0 / 0.98, placards
/// 0.96 / 0.98), and ranged within 5% at 20 m (2.1% RMS).
#[test]
fn rendered_frames_by_day_are_detected_and_ranged() {
    let frames = 200;
    let e = evaluate(
        &default_rig(),
        &VisionConfig::default(),
        frames,
        |f| Lighting {
            time_of_day_h: 10.0 + 4.0 * f as f64 / frames as f64,
            cloud: (f % 5) as f64 * 0.1,
        },
        Lighting::noon(),
        40.0,
    );
    for (class, (found, of)) in &e.recall {
        let (right, claimed) = e.precision.get(class).copied().unwrap_or((0, 0));
        eprintln!("{class}: recall {found}/{of}, precision {right}/{claimed}");
    }
    for class in ["Buoy", "Totem", "LightBuoy", "Placard"] {
        let (found, of) = e.recall[class];
        let (right, claimed) = e.precision[class];
        assert!(
            found as f64 >= 0.95 * of as f64,
            "{class}: recall {found}/{of}"
        );
        assert!(
            right as f64 >= 0.95 * claimed as f64,
            "{class}: precision {right}/{claimed}"
        );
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
        // The dense pass classifies every pixel (and again those of any board it probes for
        // around its symbol); the sparse one a small share of them.
        assert!(dense.classified_px >= 1280 * 720, "{}", dense.classified_px);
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
    let camera = &default_rig()[0];
    camera_view(
        vec![object],
        0,
        0.0,
        time_s,
        cloud,
        seed,
        calibrated_lut(camera),
    )
}

/// `objects` about the vessel at the origin, level, heading `heading_rad`, seen by camera
/// `index` of the rig at noon under `cloud`, at `time_s`, with `lut`: the frame and what the
/// pipeline found in it.
fn camera_view(
    objects: Vec<vessel::sim::world::WorldObject>,
    index: usize,
    heading_rad: f64,
    time_s: f64,
    cloud: f64,
    seed: u64,
    mut lut: vessel::vision::lut::ColourLut,
) -> (
    vessel::sim::render::RenderedFrame,
    Vec<vessel::vision::pipeline::VisionDetection>,
) {
    use nalgebra::Vector3;
    use vessel::sim::camera_scenes::CameraScene;
    let camera = &default_rig()[index];
    let scene = CameraScene {
        objects,
        vessels: Vec::new(),
        position_ned_m: Vector3::zeros(),
        rpy_rad: [0.0, 0.0, heading_rad],
        time_s,
        lighting: Lighting {
            time_of_day_h: 12.0,
            cloud,
        },
    };
    let frame =
        Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), seed);
    let found = CameraVision::new(camera, &VisionConfig::default())
        .process(&frame.image, &mut lut, 0.0, 0.0)
        .detections;
    (frame, found)
}

/// Camera `index`'s LUT as a vessel's would be after a while on the water: calibrated, then
/// extended by the pipeline over `frames` random scenes at noon under `cloud` (a calibrated
/// LUT alone still takes much of the water and the sky by the horizon for white, and finds
/// neither a board nor a post against them).
fn seasoned_lut(index: usize, cloud: f64, frames: u64) -> vessel::vision::lut::ColourLut {
    let camera = &default_rig()[index];
    let renderer = Renderer::new(camera.model());
    let vision = CameraVision::new(camera, &VisionConfig::default());
    let mut lut = calibrated_lut(camera);
    let lighting = Lighting {
        time_of_day_h: 12.0,
        cloud,
    };
    for f in 0..frames {
        let s = random_scene(1000 + f, camera, lighting);
        let frame = renderer.render(&s.scene(), &s.camera_pose(camera), f);
        vision.process(&frame.image, &mut lut, s.rpy_rad[0], s.rpy_rad[1]);
    }
    lut
}

/// The dock's finger posts (white, 0.3 m by 1 m, no symbol) are found as white totems and
/// ranged, from the bay's axis 20 m and 16 m out (the long-focus camera) and from the approach
/// point 10 m out (the bow cameras), beside the bay's placard, with the sun behind the
/// vessel, abeam and ahead of it; the placard, where it is found, is still a placard.
#[test]
fn a_docks_white_finger_posts_are_found_and_ranged_beside_its_placard() {
    use shared::messages::Symbol;
    use vessel::sim::camera_scenes::placard;
    use vessel::sim::world::{ObjectKind, WorldObject};
    let rig = default_rig();
    let mut luts = std::collections::HashMap::new();
    for heading in [180.0f64, 90.0, 0.0] {
        let heading_rad = heading.to_radians();
        // Body frame (ahead, to starboard) to north, east.
        let world = |(x, y): (f64, f64)| {
            let (s, c) = heading_rad.sin_cos();
            (x * c - y * s, x * s + y * c)
        };
        let post = |at: (f64, f64)| {
            let (n, e) = world(at);
            WorldObject {
                kind: ObjectKind::Totem,
                height_m: Some(1.0),
                ..WorldObject::buoy(Colour::White, n, e, 0.15)
            }
        };
        for (out_m, cloud) in [(20.0, 0.0f64), (20.0, 0.2), (16.0, 0.2), (10.0, 0.2)] {
            // The wall `out_m` ahead of the vessel, the bay opening towards it; its fingers'
            // tips 6 m out, 2.5 m either side of the axis.
            let tips = [(out_m - 6.0, -2.5), (out_m - 6.0, 2.5)];
            let (n, e) = world((out_m, 0.0));
            let mut objects = vec![placard(
                Colour::Green,
                Symbol::Triangle,
                n,
                e,
                heading + 180.0,
            )];
            objects.extend(tips.iter().map(|&at| post(at)));
            // The long-focus camera sees both from 16 m and more; nearer, each bow camera one.
            let cameras: Vec<usize> = if out_m >= 16.0 { vec![0] } else { vec![1, 2] };
            let mut seen = Vec::new();
            let case = format!("heading {heading}°, {out_m} m, cloud {cloud}");
            for &index in &cameras {
                let camera = &rig[index];
                let lut = luts
                    .entry((index, cloud.to_bits()))
                    .or_insert_with(|| seasoned_lut(index, cloud, 12))
                    .clone();
                let (_, found) =
                    camera_view(objects.clone(), index, heading_rad, 0.0, cloud, 7, lut);
                for d in &found {
                    eprintln!(
                        "{case}, camera {index}: {:?} {:?} bearing {:.3} range {:?}",
                        d.class,
                        d.colour,
                        d.bearing_rad,
                        d.range.as_ref().map(|r| r.range_m)
                    );
                }
                // Bearing and range from the camera, body frame.
                let from = |(x, y): (f64, f64)| {
                    let (dx, dy) = (x - camera.position_m[0], y - camera.position_m[1]);
                    (dy.atan2(dx), dx.hypot(dy))
                };
                for &at in &tips {
                    let (bearing, range) = from(at);
                    if (bearing - camera.yaw_deg.to_radians()).abs()
                        > camera.horizontal_fov_deg.to_radians() / 2.0 - 0.05
                    {
                        continue;
                    }
                    let d = found
                        .iter()
                        .find(|d| {
                            d.class == ObjectClass::Totem && (d.bearing_rad - bearing).abs() < 0.02
                        })
                        .unwrap_or_else(|| panic!("{case}: no post at {at:?} ({found:?})"));
                    assert_eq!(d.colour, Colour::White);
                    let r = d.range.as_ref().expect("ranged").range_m;
                    assert!(
                        (r - range).abs() <= 0.08 * range,
                        "{case}: post at {range:.2} m ranged {r:.2}"
                    );
                    seen.push(at);
                }
                // Nothing else is taken for a post, and the placard keeps its class.
                let posts = found.iter().filter(|d| d.class == ObjectClass::Totem);
                assert!(posts.count() <= 2, "{case}: {found:?}");
                assert!(
                    found
                        .iter()
                        .filter(|d| d.class == ObjectClass::Placard)
                        .all(|d| d.colour == Colour::Green && d.symbol == Some(Symbol::Triangle)),
                    "{case}: {found:?}"
                );
            }
            seen.sort_by(|a, b| a.1.total_cmp(&b.1));
            seen.dedup();
            assert_eq!(seen, tips.to_vec(), "{case}: both posts");
        }
    }
}

/// Seen from in front of a dock, the post at the tip of a finger can stand right below the
/// next bay's board in the image, nearer the camera and touching it (here the docking course
/// of seed 14 from 15 m out, 25° off the dock's axis, with the dock in the port bow and the
/// starboard bow cameras and, looking straight at it, the long-focus one). The board's white
/// runs on down the post, and the post has more rows than the board: the rectangle was the
/// post's, and a placard was claimed at a third of the board's range, where the docking task
/// tracked it as a bay's board. Every placard claimed is a board, of its colour and symbol,
/// and ranged within 10 %.
#[test]
fn a_finger_post_below_a_board_does_not_make_the_board_a_phantom_at_the_posts_range() {
    use nalgebra::Vector3;
    use vessel::sim::camera_scenes::{CameraScene, Verdict};
    let (world, dock) = vessel::sim::courses::docking_course(14).expect("the course");
    let spec = dock.spec;
    let rig = default_rig();
    let normal = spec.facing_deg.to_radians();
    let mut placards = 0;
    for (side_deg, look_deg, index) in [(-25.0f64, -40.0f64, 2), (-25.0, 0.0, 0), (25.0, 40.0, 1)] {
        let a = normal + side_deg.to_radians();
        let (n, e) = (spec.north_m + 15.0 * a.cos(), spec.east_m + 15.0 * a.sin());
        let yaw = (spec.east_m - e).atan2(spec.north_m - n) + look_deg.to_radians();
        let camera = &rig[index];
        let scene = CameraScene {
            objects: world.file().objects.clone(),
            vessels: Vec::new(),
            position_ned_m: Vector3::new(n, e, 0.0),
            rpy_rad: [0.0, 0.0, yaw],
            time_s: 0.0,
            lighting: Lighting::noon(),
        };
        let frame =
            Renderer::new(camera.model()).render(&scene.scene(), &scene.camera_pose(camera), 7);
        let t = truth(&scene, camera, &frame, 40.0);
        let mut lut = seasoned_lut(index, 0.0, 12);
        let found = CameraVision::new(camera, &VisionConfig::default())
            .process(&frame.image, &mut lut, 0.0, 0.0)
            .detections;
        let case = format!("{side_deg}° off the axis, camera {}", camera.name);
        let s = score(camera, &t, &found);
        for (d, (class, verdict)) in found.iter().zip(&s.claimed) {
            assert!(
                *class != ObjectClass::Placard || *verdict == Verdict::Right,
                "{case}: {:?} {:?} {:?} ranged {:?}, box {:?}",
                d.class,
                d.colour,
                d.symbol,
                d.range.as_ref().map(|r| r.range_m),
                d.bbox
            );
        }
        for o in s.objects.iter().filter(|o| o.class == ObjectClass::Placard) {
            let Some(r) = o.found.and_then(|f| f.range_m) else {
                continue;
            };
            placards += 1;
            assert!(
                (r - o.range_m).abs() <= 0.1 * o.range_m,
                "{case}: a board {:.1} m off ranged {r:.1} m",
                o.range_m
            );
        }
    }
    assert!(placards >= 5, "{placards} boards found and ranged");
}

/// A board whose white the table does not hold (here a table that knows only the symbol's
/// red) is found around its symbol, read and ranged; a red buoy on the water, under the same
/// table, is not taken for a board. (The table then learns the board's white where its cells
/// border white ones it holds: this table holds none.)
#[test]
fn a_board_the_table_has_no_white_for_is_found_around_its_symbol() {
    use shared::messages::Symbol;
    use vessel::sim::camera_scenes::placard;
    use vessel::sim::world::WorldObject;
    use vessel::vision::lut::{ColourLut, Hint};
    let camera = &default_rig()[0];
    let ahead = camera.position_m[0];
    // The table: red only, from a box on the symbol of a board 10 m out.
    let mut lut = ColourLut::new();
    let (frame, _) = long_focus_view(
        placard(Colour::Red, Symbol::Cross, ahead + 10.0, 0.0, 180.0),
        0.0,
        0.0,
        3,
    );
    let (u0, v0, u1, v1) = frame.objects[0].bbox.expect("in view");
    let (cu, cv) = ((u0 + u1) / 2, (v0 + v1) / 2);
    lut.seed(
        &frame.image,
        Hint::Box(cu - 2, cv - 2, cu + 2, cv + 2),
        Colour::Red,
    );
    assert_eq!(lut.cells_of(Colour::White), 0);
    for (from_camera, symbol, facing) in [
        (10.0, Symbol::Cross, 180.0),
        (14.0, Symbol::Triangle, 200.0),
        (20.0, Symbol::Circle, 170.0),
    ] {
        let board = placard(Colour::Red, symbol, ahead + from_camera, 0.0, facing);
        let (_, found) = camera_view(vec![board], 0, 0.0, 0.0, 0.0, 5, lut.clone());
        let placards: Vec<_> = found
            .iter()
            .filter(|d| d.class == ObjectClass::Placard)
            .collect();
        assert_eq!(placards.len(), 1, "{from_camera} m: {found:?}");
        let d = placards[0];
        assert_eq!((d.colour, d.symbol), (Colour::Red, Some(symbol)));
        assert!(
            d.bearing_rad.abs() < 0.02,
            "{from_camera} m: {}",
            d.bearing_rad
        );
        let r = d.range.as_ref().expect("ranged").range_m;
        assert!(
            (r - from_camera).abs() <= 0.05 * from_camera,
            "{from_camera} m: ranged {r:.2}"
        );
    }
    // A red buoy on the water, its surround the water's colour, is not a board.
    for from_camera in [8.0, 15.0, 25.0] {
        let buoy = WorldObject::buoy(Colour::Red, ahead + from_camera, 0.0, 0.5);
        let (_, found) = camera_view(vec![buoy], 0, 0.0, 0.0, 0.0, 5, lut.clone());
        assert!(
            found.iter().all(|d| d.class != ObjectClass::Placard),
            "{from_camera} m: {found:?}"
        );
    }
}

/// The drift measure: 400 frames from noon to 18:20 (cloud 0-0.4), one table per
/// camera seeded from the noon hints and carried through. Learning, the table keeps recall at
/// 0.9 or more in every quarter of the afternoon, dusk included; frozen, it falls below 0.9
/// (on 2026-12-22: 0.970 / 0.988 / 0.959 / 0.907 learning, 0.881 / 0.929 / 0.903 / 0.851
/// not).
#[test]
fn the_learning_lut_keeps_recall_from_noon_to_dusk_where_a_frozen_one_falls() {
    let frames = 400;
    let run = |extend_lut: bool| {
        evaluate(
            &default_rig(),
            &VisionConfig {
                extend_lut,
                ..VisionConfig::default()
            },
            frames,
            |f| Lighting {
                time_of_day_h: 12.0 + (18.33 - 12.0) * f as f64 / frames as f64,
                cloud: (f % 5) as f64 * 0.1,
            },
            Lighting::noon(),
            40.0,
        )
    };
    let quarters = |e: &vessel::sim::camera_scenes::Evaluation| {
        let q = e.frames / 4;
        [0, 1, 2, 3].map(|k| e.recall_over(k * q..if k == 3 { e.frames } else { (k + 1) * q }))
    };
    let learning = quarters(&run(true));
    let frozen = quarters(&run(false));
    eprintln!("recall by quarter: learning {learning:.3?}, frozen {frozen:.3?}");
    assert!(
        learning.iter().all(|r| *r >= 0.9),
        "learning {learning:.3?}"
    );
    assert!(frozen[3] < 0.9, "frozen at dusk {:.3}", frozen[3]);
}
