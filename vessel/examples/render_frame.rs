//! Render one frame of a test scene to a PNG: `cargo run -p vessel --example render_frame -- OUT.png [HOUR] [CLOUD]`.

use nalgebra::Vector3;
use shared::messages::{Colour, Symbol};
use vessel::sim::render::{CameraPose, Lighting, Renderer, Scene, VesselShape};
use vessel::sim::world::{ObjectKind, WorldObject};
use vessel::vision::camera::default_rig;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).cloned().unwrap_or_else(|| "frame.png".into());
    let hour: f64 = args.get(2).map_or(Ok(12.0), |s| s.parse())?;
    let cloud: f64 = args.get(3).map_or(Ok(0.0), |s| s.parse())?;
    let mut objects = vec![
        WorldObject::buoy(Colour::Red, 15.0, -3.0, 0.5),
        WorldObject::buoy(Colour::Green, 15.0, 3.0, 0.5),
        WorldObject::buoy(Colour::Black, 25.0, 1.0, 0.25),
        WorldObject::buoy(Colour::Orange, 35.0, -6.0, 0.4),
    ];
    let mut totem = WorldObject::buoy(Colour::Yellow, 10.0, 4.0, 0.23);
    totem.kind = ObjectKind::Totem;
    objects.push(totem);
    let mut placard = WorldObject::buoy(Colour::Blue, 20.0, -6.0, 0.6);
    placard.kind = ObjectKind::Placard;
    placard.symbol = Some(Symbol::Triangle);
    placard.facing_deg = Some(180.0);
    objects.push(placard);
    let mut light = WorldObject::buoy(Colour::Black, 18.0, 7.0, 0.2);
    light.kind = ObjectKind::LightBuoy;
    light.sequence = vec![Colour::Red, Colour::Green, Colour::Blue];
    objects.push(light);
    let vessels = [VesselShape {
        north_m: 30.0,
        east_m: 8.0,
        yaw_rad: 2.0,
    }];
    let rig = default_rig();
    let cam = &rig[1];
    let renderer = Renderer::new(cam.model());
    let pose = CameraPose::of(
        &cam.mount(),
        Vector3::new(0.0, 0.0, 0.0),
        [0.03, 0.01, 70f64.to_radians()],
    );
    let scene = Scene {
        objects: &objects,
        vessels: &vessels,
        time_s: 0.5,
        lighting: Lighting {
            time_of_day_h: hour,
            cloud,
        },
    };
    let t = std::time::Instant::now();
    let frame = renderer.render(&scene, &pose, 1);
    eprintln!("rendered in {:?}", t.elapsed());
    for (o, p) in objects.iter().zip(&frame.objects) {
        eprintln!("{:?} {:?}: {p:?}", o.kind, o.colour);
    }
    frame.image.save(&out)?;
    Ok(())
}
