//! The objects the cameras have seen, as tracks in the NED frame: what the RobotX task
//! behaviours reason about (which buoys make a gate, which placard is which bay, where the
//! light buoy is). The occupancy grid (§2.7) says where the water is blocked; this says what
//! blocks it.
//!
//! Each ranged detection is placed from its camera's optical centre along the bearing it was
//! seen at, by the vessel's estimated pose, with a variance from the range fusion (§2.5.5),
//! the bearing and the pose. A detection joins the nearest track of its class, colour and
//! symbol within [`GATE_SIGMAS`] of their combined σ (the 99.9% radius of a 2-D normal; at
//! least [`MIN_GATE_M`]) and the two are combined weighted by
//! their information; otherwise it starts a track. The light buoy is one track whatever
//! colour its lamp shows (the track keeps the latest). A track's variance never falls below
//! [`VARIANCE_FLOOR_M2`]: the estimate it was placed by wanders, and the track must follow.
//! A track is confirmed after [`CONFIRM_HITS`] detections; an unconfirmed one not seen for
//! [`FORGET_S`] is dropped (a noise detection). Pure: time is passed in.

use shared::messages::{Colour, NorthEast, ObjectClass, Symbol};

/// Detections a track needs before behaviours use it.
pub const CONFIRM_HITS: u32 = 3;
/// The association gate in combined standard deviations (χ² with 2 degrees of freedom at
/// 99.9% is 13.8 = 3.72²).
pub const GATE_SIGMAS: f64 = 3.72;
/// The smallest association distance, m.
pub const MIN_GATE_M: f64 = 1.5;
/// A track's variance floor, m² (0.1 m σ, twice the UKF's position error with GPS). At 0.09
/// (0.3 m) a track was little more than the average of its last few detections, and a dock's
/// placard sat 0.3 m off the wall: the docked hull's stern poked out of its bay.
pub const VARIANCE_FLOOR_M2: f64 = 0.01;
/// An unconfirmed track not seen for this long is dropped, s.
pub const FORGET_S: f64 = 10.0;
/// The most tracks kept (a long run over a big course with a drifting estimate).
pub const MAX_TRACKS: usize = 1000;
/// Bearing σ of a detection, rad (the camera model's pixel, and the attitude).
pub const BEARING_STD_RAD: f64 = 0.01;

/// One object as the vessel believes it to be.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedObject {
    /// What it is.
    pub class: ObjectClass,
    /// Its colour.
    pub colour: Colour,
    /// A placard's symbol.
    pub symbol: Option<Symbol>,
    /// Where it is.
    pub position: NorthEast,
    /// Horizontal variance of the position, per axis, m².
    pub variance_m2: f64,
    /// Detections combined.
    pub hits: u32,
    /// When first seen, s.
    pub first_seen_s: f64,
    /// When last seen, s.
    pub last_seen_s: f64,
}

impl TrackedObject {
    /// Whether behaviours may use it.
    pub fn confirmed(&self) -> bool {
        self.hits >= CONFIRM_HITS
    }
}

/// One placed detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedDetection {
    /// What it is.
    pub class: ObjectClass,
    /// Its colour.
    pub colour: Colour,
    /// A placard's symbol.
    pub symbol: Option<Symbol>,
    /// Where it was placed.
    pub position: NorthEast,
    /// Its variance per axis, m².
    pub variance_m2: f64,
}

impl PlacedDetection {
    /// A detection at `range_m` (variance `range_variance_m2`) on NED bearing `bearing_rad`
    /// from the camera centre `from`, by a pose whose position variance per axis is
    /// `pose_variance_m2`.
    #[allow(clippy::too_many_arguments)]
    pub fn place(
        class: ObjectClass,
        colour: Colour,
        symbol: Option<Symbol>,
        from: NorthEast,
        bearing_rad: f64,
        range_m: f64,
        range_variance_m2: f64,
        pose_variance_m2: f64,
    ) -> Self {
        let across = range_m * BEARING_STD_RAD;
        Self {
            class,
            colour,
            symbol,
            position: NorthEast {
                north_m: from.north_m + range_m * bearing_rad.cos(),
                east_m: from.east_m + range_m * bearing_rad.sin(),
            },
            // The larger of the along-ray and across-ray variances, as one circle.
            variance_m2: range_variance_m2.max(across * across) + pose_variance_m2,
        }
    }
}

/// The tracks.
#[derive(Debug, Clone, Default)]
pub struct ObjectTracker {
    tracks: Vec<TrackedObject>,
}

fn distance(a: NorthEast, b: NorthEast) -> f64 {
    (a.north_m - b.north_m).hypot(a.east_m - b.east_m)
}

impl ObjectTracker {
    /// No tracks.
    pub fn new() -> Self {
        Self::default()
    }

    /// Every track, confirmed or not.
    pub fn tracks(&self) -> &[TrackedObject] {
        &self.tracks
    }

    /// The confirmed tracks.
    pub fn confirmed(&self) -> impl Iterator<Item = &TrackedObject> {
        self.tracks.iter().filter(|t| t.confirmed())
    }

    /// Forget everything (a new task starts with what it sees).
    pub fn clear(&mut self) {
        self.tracks.clear();
    }

    /// Combine `d`, seen at `time_s`. Non-finite detections are ignored.
    pub fn on_detection(&mut self, time_s: f64, d: &PlacedDetection) {
        let finite = d.position.north_m.is_finite()
            && d.position.east_m.is_finite()
            && d.variance_m2.is_finite()
            && d.variance_m2 > 0.0;
        if !finite {
            return;
        }
        let nearest = self
            .tracks
            .iter_mut()
            .filter(|t| {
                // The light buoy's lamp changes colour: it is one object whatever it shows.
                t.class == d.class
                    && (d.class == ObjectClass::LightBuoy
                        || (t.colour == d.colour && t.symbol == d.symbol))
            })
            .map(|t| (distance(t.position, d.position), t))
            .filter(|(r, t)| {
                *r <= MIN_GATE_M.max(GATE_SIGMAS * (t.variance_m2 + d.variance_m2).sqrt())
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match nearest {
            Some((_, t)) => {
                let (wt, wd) = (1.0 / t.variance_m2, 1.0 / d.variance_m2);
                let w = wt + wd;
                t.position = NorthEast {
                    north_m: (wt * t.position.north_m + wd * d.position.north_m) / w,
                    east_m: (wt * t.position.east_m + wd * d.position.east_m) / w,
                };
                t.variance_m2 = (1.0 / w).max(VARIANCE_FLOOR_M2);
                t.hits += 1;
                t.last_seen_s = time_s;
                t.colour = d.colour;
            }
            None => self.tracks.push(TrackedObject {
                class: d.class,
                colour: d.colour,
                symbol: d.symbol,
                position: d.position,
                variance_m2: d.variance_m2.max(VARIANCE_FLOOR_M2),
                hits: 1,
                first_seen_s: time_s,
                last_seen_s: time_s,
            }),
        }
    }

    /// Drop unconfirmed tracks not seen since `time_s - FORGET_S`, and beyond
    /// [`MAX_TRACKS`] the ones seen longest ago.
    pub fn prune(&mut self, time_s: f64) {
        self.tracks
            .retain(|t| t.confirmed() || time_s - t.last_seen_s <= FORGET_S);
        if self.tracks.len() > MAX_TRACKS {
            self.tracks
                .sort_by(|a, b| b.last_seen_s.total_cmp(&a.last_seen_s));
            self.tracks.truncate(MAX_TRACKS);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn at(north_m: f64, east_m: f64) -> NorthEast {
        NorthEast { north_m, east_m }
    }

    fn buoy(colour: Colour, p: NorthEast, variance_m2: f64) -> PlacedDetection {
        PlacedDetection {
            class: ObjectClass::Buoy,
            colour,
            symbol: None,
            position: p,
            variance_m2,
        }
    }

    #[test]
    fn placing_follows_the_bearing_from_the_camera() {
        let d = PlacedDetection::place(
            ObjectClass::Buoy,
            Colour::Red,
            None,
            at(10.0, 5.0),
            std::f64::consts::FRAC_PI_2,
            20.0,
            0.25,
            0.01,
        );
        assert!((d.position.north_m - 10.0).abs() < 1e-9);
        assert!((d.position.east_m - 25.0).abs() < 1e-9);
        // Across the ray at 20 m, 0.2 m: the range's 0.5 m dominates.
        assert!((d.variance_m2 - 0.26).abs() < 1e-12);
    }

    #[test]
    fn noisy_detections_of_two_buoys_make_two_tracks_at_their_positions() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.6).expect("sigma");
        let (red, green) = (at(30.0, -5.0), at(30.0, 5.0));
        let mut tracker = ObjectTracker::new();
        for k in 0..50 {
            let t = f64::from(k) * 0.2;
            for (c, p) in [(Colour::Red, red), (Colour::Green, green)] {
                let seen = at(
                    p.north_m + noise.sample(&mut rng),
                    p.east_m + noise.sample(&mut rng),
                );
                tracker.on_detection(t, &buoy(c, seen, 0.36));
            }
        }
        // A black buoy seen once, long ago, is forgotten; the two gate buoys are not.
        tracker.on_detection(0.0, &buoy(Colour::Black, at(0.0, 0.0), 0.36));
        tracker.prune(20.0);
        let tracks = tracker.tracks();
        assert_eq!(tracks.len(), 2, "{tracks:?}");
        for (c, p) in [(Colour::Red, red), (Colour::Green, green)] {
            let t = tracks.iter().find(|t| t.colour == c).expect("tracked");
            assert!(t.hits >= 49, "{c:?}: {} of 50 joined", t.hits);
            // The information-weighted mean of the first 36 (0.36/36 reaches the floor), then
            // each new one weighs 0.01/0.37: about 0.1 m per axis; within 3σ of the truth.
            assert!(distance(t.position, p) < 0.3, "{c:?}: {:?}", t.position);
            assert!((t.variance_m2 - VARIANCE_FLOOR_M2).abs() < 1e-12);
        }
    }

    #[test]
    fn different_colours_never_join_and_far_detections_start_new_tracks() {
        let mut tracker = ObjectTracker::new();
        tracker.on_detection(0.0, &buoy(Colour::Red, at(0.0, 0.0), 0.1));
        tracker.on_detection(0.1, &buoy(Colour::Green, at(0.2, 0.0), 0.1));
        tracker.on_detection(0.2, &buoy(Colour::Red, at(5.0, 0.0), 0.1));
        tracker.on_detection(0.3, &buoy(Colour::Red, at(f64::NAN, 0.0), 0.1));
        assert_eq!(tracker.tracks().len(), 3);
        assert_eq!(tracker.confirmed().count(), 0);
    }
}
