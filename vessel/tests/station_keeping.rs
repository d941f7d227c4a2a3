//! Closed loop, pure cores only: the simulated WAM-V holds a pose in 0.5 m/s current and 5 m/s
//! wind with the tracking law of eq. 7 (LQR gains), SQP allocation (eq. 13-16) and the inverse
//! propeller model (eq. 17) at the measured inflow, at 20 Hz: 60 s to settle, then 90 s in which the worst error is measured.

use nalgebra::Vector3;
use vessel::allocation::{AllocationConfig, ThrustAllocator, ThrusterGeometry};
use vessel::config::VesselConfig;
use vessel::control::{PlanarMotion, TrackingConfig, TrackingController};
use vessel::kinematics::wrap_angle;
use vessel::sim::environment::EnvironmentConfig;
use vessel::sim::world::{SimVessel, World, WorldSpec};
use vessel::thrust::{PropellerModel, ThrusterDemand};

const DT: f64 = 0.01;
const CONTROL_EVERY: usize = 5;

fn run(environment: EnvironmentConfig, seed: u64) -> (f64, f64) {
    let config = VesselConfig::default();
    let spec = WorldSpec::default_world();
    let spawn = spec.spawn(1);
    let mut world = World::with_environment(
        spec,
        vec![SimVessel::new(config.hull, config.thrusters, spawn)],
        environment,
        seed,
    );
    let control_dt = DT * CONTROL_EVERY as f64;
    let controller =
        TrackingController::new(&config.hull, &TrackingConfig::default(), control_dt).expect("LQR");
    let geometry = config
        .thrusters
        .map(|t| ThrusterGeometry::from_config(&t, control_dt));
    let mut allocator =
        ThrustAllocator::new(geometry, AllocationConfig::default()).expect("allocator");
    let propellers = config.thrusters.map(|t| PropellerModel::new(t.propeller));
    let target = PlanarMotion {
        q: Vector3::new(spawn.north_m, spawn.east_m, spawn.yaw_deg.to_radians()),
        q_dot: Vector3::zeros(),
    };
    let (mut worst_m, mut worst_rad) = (0.0f64, 0.0f64);
    for step in 0..(150.0 / DT) as usize {
        if step % CONTROL_EVERY == 0 {
            let v = &world.vessels()[0];
            let pose = v.pose();
            let nu = v.velocity(world.environment().current_ned());
            let (s, c) = pose.yaw_rad.sin_cos();
            let state = PlanarMotion {
                q: Vector3::new(pose.north_m, pose.east_m, pose.yaw_rad),
                q_dot: Vector3::new(
                    c * nu.surge_mps - s * nu.sway_mps,
                    s * nu.surge_mps + c * nu.sway_mps,
                    nu.yaw_rate_radps,
                ),
            };
            let tau = controller.control(&state, &target, &Vector3::zeros());
            let out = allocator.allocate([tau.x, tau.y, tau.z]);
            let readings = v.thruster_readings();
            let demands: [ThrusterDemand; 2] = std::array::from_fn(|i| ThrusterDemand {
                speed_radps: propellers[i]
                    .speed_for_thrust(out.forces_n[i], readings[i].axial_inflow_mps)
                    .speed_radps,
                angle_rad: out.angles_rad[i],
            });
            world.vessel_mut(0).expect("vessel").command(demands, true);
        }
        world.step(DT);
        if world.time_s() > 60.0 {
            let p = world.vessels()[0].pose();
            worst_m = worst_m.max((p.north_m - target.q.x).hypot(p.east_m - target.q.y));
            worst_rad = worst_rad.max(wrap_angle(p.yaw_rad - target.q.z).abs());
        }
    }
    (worst_m, worst_rad)
}

fn holds(current_north_mps: f64, current_east_mps: f64, wind_from_deg: f64) {
    let env = EnvironmentConfig {
        current_north_mps,
        current_east_mps,
        wind_speed_mps: 5.0,
        wind_from_deg,
        gust_std_mps: 1.0,
        gust_direction_std_deg: 10.0,
        gust_time_constant_s: 8.0,
    };
    let (m, rad) = run(env, 1);
    eprintln!(
        "current ({current_north_mps}, {current_east_mps}) m/s, wind 5 m/s from {wind_from_deg}°: worst {m:.2} m, {:.1}°",
        rad.to_degrees()
    );
    assert!(m < 1.0, "position error {m} m");
    assert!(
        rad < 10f64.to_radians(),
        "heading error {}°",
        rad.to_degrees()
    );
}

#[test]
fn holds_station_beam_on_to_current_and_wind() {
    holds(0.0, 0.5, 90.0);
}

#[test]
fn holds_station_head_to_wind_with_current_astern() {
    holds(0.5, 0.0, 0.0);
}

#[test]
fn holds_station_in_quartering_current_and_wind() {
    holds(-0.35, 0.35, 225.0);
}
