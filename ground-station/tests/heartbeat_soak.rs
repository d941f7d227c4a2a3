//! An hour of e-stop heartbeats over a lossy shore link, in virtual time: the station's 10 Hz
//! heartbeats through the link model (Zenoh runs over TCP, so a lost segment is a
//! retransmission later, never a lost heartbeat) into the vessel's heartbeat monitor, ticked
//! every 10 ms as the vessel's loop does. 5% of segments lost at random must not kill once;
//! the same run with a real outage must kill, or the soak proves nothing.

use ground_station::link::{LinkModel, LinkProfile};
use vessel::safety::{HeartbeatMonitor, SafetyConfig, SafetyState};

const HEARTBEAT_PERIOD_S: f64 = 0.1;
const TICK_S: f64 = 0.01;
/// A heartbeat envelope plus Zenoh and TCP/IP framing.
const HEARTBEAT_BYTES: usize = 180;

/// The edge-of-range 802.11g profile with 5% of segments lost independently.
fn lossy_edge() -> LinkProfile {
    let mut p = LinkProfile::named("802.11g-edge").expect("built-in profile");
    p.burst_start = 1.0;
    p.burst_end = 0.0;
    p.loss_in_burst = 0.05;
    p
}

/// Run `duration_s` of heartbeats through `link` (cut for `cut` if given), arming once the
/// first arrives: the monitor's final state and the longest gap between arrivals.
fn soak(mut link: LinkModel, duration_s: f64, cut: Option<(f64, f64)>) -> (SafetyState, f64) {
    if let Some((from, len)) = cut {
        link.cut(from, len);
    }
    let mut arrivals = Vec::new();
    let mut k = 0u64;
    loop {
        let sent = k as f64 * HEARTBEAT_PERIOD_S;
        if sent > duration_s {
            break;
        }
        arrivals.push(link.deliver_at(sent, HEARTBEAT_BYTES));
        k += 1;
    }
    let mut monitor = HeartbeatMonitor::new(SafetyConfig::default());
    let mut next = 0;
    let mut worst_gap: f64 = 0.0;
    let mut last_arrival: Option<f64> = None;
    let ticks = (duration_s / TICK_S) as u64;
    for tick in 0..=ticks {
        let now = tick as f64 * TICK_S;
        while next < arrivals.len() && arrivals[next] <= now {
            if let Some(prev) = last_arrival {
                worst_gap = worst_gap.max(arrivals[next] - prev);
            }
            last_arrival = Some(arrivals[next]);
            monitor.on_heartbeat(arrivals[next], false);
            next += 1;
        }
        if monitor.state() == SafetyState::Disarmed && last_arrival.is_some() {
            monitor.on_arm(now).expect("arms on a fresh heartbeat");
        }
        monitor.tick(now);
        if matches!(monitor.state(), SafetyState::Killed(_)) {
            break;
        }
    }
    (monitor.state(), worst_gap)
}

#[test]
fn an_hour_at_five_percent_loss_gives_no_false_kill() {
    for seed in 0..3 {
        let (state, worst_gap) = soak(LinkModel::new(lossy_edge(), seed), 3600.0, None);
        eprintln!("seed {seed}: 1 h at 5% loss, longest heartbeat gap {worst_gap:.3} s, {state:?}");
        assert_eq!(state, SafetyState::Armed, "seed {seed}: false kill");
        // Losses did stall the link (one retransmission timeout), so the soak was lossy.
        assert!(worst_gap > 0.25, "seed {seed}: worst gap {worst_gap}");
    }
}

#[test]
fn the_same_link_cut_for_longer_than_the_timeout_kills() {
    let (state, _) = soak(LinkModel::new(lossy_edge(), 0), 3600.0, Some((1800.0, 0.6)));
    assert_eq!(
        state,
        SafetyState::Killed(shared::messages::KillReason::HeartbeatLost)
    );
}
