//! Obstacle mapping of paper §2.7: [`grid`] is the log-odds occupancy grid updated from each
//! camera's detections (§2.7.1, eq. 43-46); [`ObstacleMap`] is the vessel's grid, fed one
//! camera frame at a time.

pub mod beams;
pub mod grid;
pub mod link;

use nalgebra::Vector3;

use crate::vision::camera::{CameraConfig, CameraPose, SphericalCamera};
use crate::vision::pipeline::VisionDetection;
use grid::{CameraView, GridConfig, Obstacle, OccupancyGrid, UpdateCount};

/// The vessel's obstacle map: the grid and the camera rig that feeds it.
#[derive(Debug, Clone)]
pub struct ObstacleMap {
    grid: OccupancyGrid,
    cameras: Vec<(CameraConfig, SphericalCamera)>,
    /// When each camera last updated the map, s.
    last_update_s: Vec<Option<f64>>,
    revision: u64,
}

impl ObstacleMap {
    /// An unknown map over `config` for the rig `cameras`.
    pub fn new(config: GridConfig, cameras: &[CameraConfig]) -> Result<Self, String> {
        Ok(Self {
            grid: OccupancyGrid::new(config)?,
            cameras: cameras.iter().map(|c| (c.clone(), c.model())).collect(),
            last_update_s: vec![None; cameras.len()],
            revision: 0,
        })
    }

    /// The grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// Camera `camera`'s configuration, if the rig has it.
    pub fn camera(&self, camera: usize) -> Option<&CameraConfig> {
        self.cameras.get(camera).map(|(c, _)| c)
    }

    /// Whether a frame of camera `camera` at `time_s` would update the map (a known camera
    /// whose last update is at least a period old).
    pub fn due(&self, camera: usize, time_s: f64) -> bool {
        let period = 1.0 / self.grid.config().update_hz;
        time_s.is_finite()
            && self
                .last_update_s
                .get(camera)
                .is_some_and(|last| last.is_none_or(|t| time_s - t >= period - 1e-6))
    }

    /// Bumped by every frame that changed a cell.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// One frame of camera `camera` at vessel time `time_s` (every frame, also one with no
    /// detections: the water it sees is evidence too), taken with the vessel at
    /// `position_ned_m` and attitude `rpy_rad` by its own estimate. A camera updates the map
    /// at most `update_hz`; other frames, unknown cameras and non-finite poses change nothing.
    pub fn on_frame(
        &mut self,
        camera: usize,
        time_s: f64,
        detections: &[VisionDetection],
        position_ned_m: Vector3<f64>,
        rpy_rad: [f64; 3],
    ) -> UpdateCount {
        let finite =
            position_ned_m.iter().all(|v| v.is_finite()) && rpy_rad.iter().all(|v| v.is_finite());
        if !(finite && self.due(camera, time_s)) {
            return UpdateCount::default();
        }
        let (config, model) = &self.cameras[camera];
        self.last_update_s[camera] = Some(time_s);
        let pose = CameraPose::of(&config.mount(), position_ned_m, rpy_rad);
        let obstacles: Vec<Obstacle> = detections
            .iter()
            .filter_map(|d| Obstacle::from_detection(&pose, d))
            .collect();
        let count = self.grid.update(&CameraView {
            camera: model,
            pose,
            obstacles: &obstacles,
        });
        if count.occupied + count.free > 0 {
            self.revision += 1;
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::camera::default_rig;

    #[test]
    fn each_camera_maps_at_most_at_its_rate_and_bad_poses_change_nothing() {
        let rig = default_rig();
        let mut map = ObstacleMap::new(GridConfig::default(), &rig).expect("valid");
        let at = Vector3::new(0.0, 0.0, 0.0);
        let level = [0.0, 0.0, 0.0];
        let first = map.on_frame(0, 10.0, &[], at, level);
        assert!(first.free > 1000, "open water in view: {first:?}");
        assert_eq!(map.revision(), 1);
        // 0.2 s later (the detection rate) is too soon at 2 Hz; another camera is not.
        assert_eq!(
            map.on_frame(0, 10.2, &[], at, level),
            UpdateCount::default()
        );
        assert!(map.on_frame(1, 10.2, &[], at, level).free > 0);
        assert!(map.on_frame(0, 10.5, &[], at, level).free > 0);
        assert_eq!(map.revision(), 3);
        let before = map.grid().cells().to_vec();
        for (camera, time, pose, rpy) in [
            (0, 20.0, Vector3::new(f64::NAN, 0.0, 0.0), level),
            (0, 20.0, at, [0.0, f64::INFINITY, 0.0]),
            (0, f64::NAN, at, level),
            (rig.len(), 20.0, at, level),
        ] {
            assert_eq!(
                map.on_frame(camera, time, &[], pose, rpy),
                UpdateCount::default()
            );
        }
        assert_eq!(map.grid().cells(), &before[..]);
        assert_eq!(map.revision(), 3);
    }
}
