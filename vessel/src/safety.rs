//! The e-stop heartbeat monitor, paper §2.2: "A hand-held remote e-stop continuously transmits
//! heartbeat messages to the USV-mounted receiver. Pressing the e-stop button or a loss of
//! signal causes the contactor to disengage, disabling the motors."
//!
//! A pure state machine over link time (seconds on a monotonic clock, passed in):
//!
//! ```text
//!              arm (heartbeat fresh, kill flag clear)
//!   Disarmed ─────────────────────────────────────────▶ Armed
//!      │  ▲                                              │
//!      │  └──────── arm (same conditions) ───────┐       │ kill flag, e-stop command,
//!      │ kill flag, e-stop command               │       │ or no heartbeat for the timeout
//!      ▼                                          │       ▼
//!   Killed(reason) ◀──────────────────────────────┴── Killed(reason)   (latched)
//! ```
//!
//! Only `Armed` allows thrust. `Killed` latches: no heartbeat, however fresh, clears it; only an
//! operator's arm command does. Loss of signal is measured on the link's clock, not simulated
//! time, because it is a property of the radio link: a fleet simulated faster than real time
//! still receives its heartbeats at 10 Hz of wall time.

use serde::{Deserialize, Serialize};
use shared::messages::KillReason;

/// Safety settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Kill when no heartbeat arrived for this long, seconds. RobotX and ARCHITECTURE.md: 0.5 s.
    pub heartbeat_timeout_s: f64,
    /// What a kill does to the running mission.
    #[serde(default)]
    pub after_kill: AfterKill,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            heartbeat_timeout_s: 0.5,
            after_kill: AfterKill::default(),
        }
    }
}

/// What becomes of a running mission when the vessel is killed. Either way the thrusters stop
/// at once and stay stopped until an operator re-arms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AfterKill {
    /// The mission ends; after the re-arm the vessel idles until given a new one.
    #[default]
    Abort,
    /// The mission is paused where the vessel was; the operator's re-arm resumes it with the
    /// waypoints it still had to visit (a mission the operator had paused stays paused).
    Resume,
}

/// Where the monitor is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyState {
    /// Thrust not allowed; never armed or not re-armed since start.
    Disarmed,
    /// Thrust allowed.
    Armed,
    /// Thrust cut and latched.
    Killed(KillReason),
}

/// Why an arm command was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ArmRefusal {
    /// No heartbeat has arrived yet.
    #[error("no heartbeat received: the e-stop link is down")]
    NoHeartbeat,
    /// The last heartbeat is too old.
    #[error("last heartbeat {age_s:.2} s ago exceeds the {timeout_s} s timeout")]
    HeartbeatStale {
        /// Its age.
        age_s: f64,
        /// The limit.
        timeout_s: f64,
    },
    /// The heartbeat itself says kill.
    #[error("the heartbeat carries the kill flag: release the e-stop first")]
    KillFlagSet,
}

/// The heartbeat monitor.
#[derive(Debug, Clone)]
pub struct HeartbeatMonitor {
    config: SafetyConfig,
    state: SafetyState,
    last_heartbeat_s: Option<f64>,
    last_kill_flag: bool,
}

impl HeartbeatMonitor {
    /// A monitor that starts disarmed.
    pub fn new(config: SafetyConfig) -> Self {
        Self {
            config,
            state: SafetyState::Disarmed,
            last_heartbeat_s: None,
            last_kill_flag: false,
        }
    }

    /// The current state.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// True only when armed.
    pub fn thrust_allowed(&self) -> bool {
        self.state == SafetyState::Armed
    }

    /// Seconds since the last heartbeat, if any came.
    pub fn heartbeat_age_s(&self, now_s: f64) -> Option<f64> {
        self.last_heartbeat_s.map(|t| (now_s - t).max(0.0))
    }

    /// A heartbeat arrived at `now_s`.
    pub fn on_heartbeat(&mut self, now_s: f64, kill: bool) {
        self.last_heartbeat_s = Some(now_s);
        self.last_kill_flag = kill;
        if kill {
            self.kill(KillReason::Estop);
        }
    }

    /// An operator's e-stop command.
    pub fn on_estop(&mut self) {
        self.kill(KillReason::Estop);
    }

    /// An operator's arm command at `now_s`: clears a kill latch and arms, if the link is up.
    pub fn on_arm(&mut self, now_s: f64) -> Result<(), ArmRefusal> {
        let age_s = self.heartbeat_age_s(now_s).ok_or(ArmRefusal::NoHeartbeat)?;
        if age_s > self.config.heartbeat_timeout_s {
            return Err(ArmRefusal::HeartbeatStale {
                age_s,
                timeout_s: self.config.heartbeat_timeout_s,
            });
        }
        if self.last_kill_flag {
            return Err(ArmRefusal::KillFlagSet);
        }
        self.state = SafetyState::Armed;
        Ok(())
    }

    /// Advance to `now_s`: kill on loss of signal while armed.
    pub fn tick(&mut self, now_s: f64) {
        if self.state != SafetyState::Armed {
            return;
        }
        let lost = self
            .heartbeat_age_s(now_s)
            .is_none_or(|age| age > self.config.heartbeat_timeout_s);
        if lost {
            self.kill(KillReason::HeartbeatLost);
        }
    }

    fn kill(&mut self, reason: KillReason) {
        // The first reason sticks: an e-stop after a loss of signal is still a loss of signal.
        if !matches!(self.state, SafetyState::Killed(_)) {
            self.state = SafetyState::Killed(reason);
        }
    }
}

/// The shore sends every heartbeat twice, on Zenoh's UDP link (never held behind a TCP
/// retransmission) and on its TCP link (never lost), and half a period later once more on
/// UDP: the first copy to arrive counts, the others are recognised by their sender, sequence
/// number and stamp and ignored, so a copy that a stalled TCP stream delivers late cannot
/// stretch the time to a kill.
#[derive(Debug, Default, Clone)]
pub struct HeartbeatCopies {
    recent: std::collections::VecDeque<(String, u64, i64)>,
}

/// Heartbeats remembered: the copies of one heartbeat arrive within one TCP stall, a few
/// periods at most, from each of a few stations.
const COPIES_REMEMBERED: usize = 64;

impl HeartbeatCopies {
    /// Whether the heartbeat `seq` stamped `stamp_ns` from `station` is heard here for the
    /// first time (and so counts).
    pub fn first_copy(&mut self, station: &str, seq: u64, stamp_ns: i64) -> bool {
        let seen = self
            .recent
            .iter()
            .any(|(s, q, t)| *q == seq && *t == stamp_ns && s == station);
        if !seen {
            if self.recent.len() == COPIES_REMEMBERED {
                self.recent.pop_front();
            }
            self.recent.push_back((station.to_owned(), seq, stamp_ns));
        }
        !seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn monitor() -> HeartbeatMonitor {
        HeartbeatMonitor::new(SafetyConfig::default())
    }

    #[test]
    fn starts_disarmed_and_refuses_to_arm_without_a_heartbeat() {
        let mut m = monitor();
        assert_eq!(m.state(), SafetyState::Disarmed);
        assert!(!m.thrust_allowed());
        assert_eq!(m.on_arm(0.0), Err(ArmRefusal::NoHeartbeat));
        assert_eq!(m.state(), SafetyState::Disarmed);
    }

    #[test]
    fn arms_on_command_while_heartbeats_are_fresh() {
        let mut m = monitor();
        m.on_heartbeat(1.0, false);
        m.tick(1.05);
        assert_eq!(
            m.state(),
            SafetyState::Disarmed,
            "heartbeats alone never arm"
        );
        assert_eq!(m.on_arm(1.1), Ok(()));
        assert!(m.thrust_allowed());
    }

    #[test]
    fn refuses_to_arm_on_a_stale_heartbeat_or_a_kill_flag() {
        let mut m = monitor();
        m.on_heartbeat(1.0, false);
        assert!(matches!(
            m.on_arm(1.6),
            Err(ArmRefusal::HeartbeatStale { .. })
        ));
        m.on_heartbeat(2.0, true);
        assert_eq!(m.on_arm(2.0), Err(ArmRefusal::KillFlagSet));
        assert_eq!(m.state(), SafetyState::Killed(KillReason::Estop));
    }

    #[test]
    fn kills_and_latches_when_heartbeats_stop() {
        let mut m = monitor();
        m.on_heartbeat(0.0, false);
        m.on_arm(0.0).expect("arms");
        for i in 1..=5 {
            m.on_heartbeat(i as f64 * 0.1, false);
            m.tick(i as f64 * 0.1 + 0.05);
        }
        assert!(m.thrust_allowed());
        m.tick(0.5 + 0.5);
        assert!(m.thrust_allowed(), "exactly the timeout is still alive");
        m.tick(0.5 + 0.501);
        assert_eq!(m.state(), SafetyState::Killed(KillReason::HeartbeatLost));
        // Heartbeats come back: still killed until an operator re-arms.
        for i in 0..20 {
            m.on_heartbeat(2.0 + i as f64 * 0.1, false);
            m.tick(2.0 + i as f64 * 0.1);
        }
        assert_eq!(m.state(), SafetyState::Killed(KillReason::HeartbeatLost));
        m.on_arm(3.95).expect("re-arms with fresh heartbeats");
        assert!(m.thrust_allowed());
    }

    #[test]
    fn kill_flag_and_estop_kill_from_any_state() {
        let mut m = monitor();
        m.on_heartbeat(0.0, false);
        m.on_estop();
        assert_eq!(m.state(), SafetyState::Killed(KillReason::Estop));
        m.on_arm(0.1).expect("re-arm");
        m.on_heartbeat(0.2, true);
        assert_eq!(m.state(), SafetyState::Killed(KillReason::Estop));
        // The first reason is kept.
        let mut m = monitor();
        m.on_heartbeat(0.0, false);
        m.on_arm(0.0).expect("arms");
        m.tick(1.0);
        m.on_estop();
        assert_eq!(m.state(), SafetyState::Killed(KillReason::HeartbeatLost));
    }

    #[test]
    fn a_disarmed_vessel_losing_its_link_stays_disarmed() {
        let mut m = monitor();
        m.on_heartbeat(0.0, false);
        m.tick(10.0);
        assert_eq!(m.state(), SafetyState::Disarmed);
        assert!(matches!(
            m.on_arm(10.0),
            Err(ArmRefusal::HeartbeatStale { .. })
        ));
    }

    #[test]
    fn the_second_copy_of_a_heartbeat_is_ignored_and_a_restarted_station_counts() {
        let mut c = HeartbeatCopies::default();
        assert!(c.first_copy("shore", 1, 100));
        assert!(!c.first_copy("shore", 1, 100), "the twin");
        assert!(c.first_copy("shore", 2, 200));
        // Another station with the same numbers, and a restarted one counting from 1 again.
        assert!(c.first_copy("backup", 2, 200));
        assert!(c.first_copy("shore", 1, 900));
        // A late copy behind many newer heartbeats is still known.
        for k in 3..40 {
            assert!(c.first_copy("shore", k, k as i64 * 100));
        }
        assert!(!c.first_copy("shore", 3, 300));
        // Memory stays bounded.
        for k in 0..10_000 {
            c.first_copy("shore", k, -(k as i64));
        }
        assert_eq!(c.recent.len(), COPIES_REMEMBERED);
    }
}
