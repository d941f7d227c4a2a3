//! An hour of e-stop heartbeats over a lossy shore link, in virtual time: the station's 10 Hz
//! heartbeats through the link model into the vessel's heartbeat monitor, ticked every 10 ms
//! as the vessel's loop does, the operator re-arming after any kill.
//!
//! The station sends every heartbeat twice, and the vessel counts the first copy: best effort,
//! which Zenoh puts on the session's UDP link (lost, or on time), and reliable, on its TCP
//! link (never lost, but a lost segment is retransmitted after a timeout, a lost
//! retransmission after twice that, and every heartbeat behind it waits). Half a period later
//! it repeats the heartbeat, best effort. At 5% loss TCP alone passes the 0.5 s timeout dozens
//! of times an hour, UDP alone about once in ten hours (four heartbeats lost in a row); the
//! station's copies together must not kill once. The `802.11g-edge` profile's loss bursts,
//! which take both copies at once, are harder: the two copies alone false-kill about once in
//! 100 minutes, and the repeat is what takes that to none. A real outage must kill on every
//! path, or the soak proves nothing.

use ground_station::link::{LinkModel, LinkProfile};
use vessel::safety::{HeartbeatMonitor, SafetyConfig, SafetyState};

const HEARTBEAT_PERIOD_S: f64 = 0.1;
const TICK_S: f64 = 0.01;
/// When the station repeats a heartbeat after sending it (`HEARTBEAT_REPEAT_AFTER`), s.
const REPEAT_AFTER_S: f64 = 0.05;
/// A heartbeat envelope plus Zenoh and UDP/IP (or TCP/IP) framing.
const HEARTBEAT_BYTES: usize = 180;

/// The edge-of-range 802.11g profile with 5% of segments lost independently.
fn lossy_edge() -> LinkProfile {
    let mut p = LinkProfile::named("802.11g-edge").expect("built-in profile");
    p.burst_start = 1.0;
    p.burst_end = 0.0;
    p.loss_in_burst = 0.05;
    p
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Path {
    /// Zenoh's UDP link: best effort.
    Datagram,
    /// Zenoh's TCP link alone.
    Stream,
    /// Each heartbeat on both, the first copy counting, without the repeat.
    Both,
    /// What the station does: both, and half a period later the datagram again.
    Station,
}

#[derive(Debug)]
struct Soak {
    /// Kills for heartbeat loss (each followed by the operator's re-arm).
    kills: usize,
    /// Longest time between heartbeat arrivals, s.
    worst_gap_s: f64,
    /// Heartbeats (or their datagram copies) lost.
    lost: usize,
}

/// Run `duration_s` of heartbeats through `link` on `path` (cut for `cut` if given).
fn soak(mut link: LinkModel, path: Path, duration_s: f64, cut: Option<(f64, f64)>) -> Soak {
    if let Some((from, len)) = cut {
        link.cut(from, len);
    }
    let mut arrivals = Vec::new();
    let mut lost = 0;
    let mut k = 0u64;
    loop {
        let sent = k as f64 * HEARTBEAT_PERIOD_S;
        if sent > duration_s {
            break;
        }
        match path {
            Path::Stream => arrivals.push(link.deliver_at(sent, HEARTBEAT_BYTES)),
            Path::Datagram => match link.datagram_at(sent, HEARTBEAT_BYTES) {
                Some(t) => arrivals.push(t),
                None => lost += 1,
            },
            Path::Both | Path::Station => {
                let d = link.datagram_at(sent, HEARTBEAT_BYTES);
                let s = link.deliver_at(sent, HEARTBEAT_BYTES);
                lost += usize::from(d.is_none());
                let mut first = d.map_or(s, |d| d.min(s));
                if path == Path::Station {
                    match link.datagram_at(sent + REPEAT_AFTER_S, HEARTBEAT_BYTES) {
                        Some(r) => first = first.min(r),
                        None => lost += 1,
                    }
                }
                arrivals.push(first);
            }
        }
        k += 1;
    }
    // Datagrams may overtake each other; the monitor hears them in arrival order.
    arrivals.sort_by(f64::total_cmp);
    let mut monitor = HeartbeatMonitor::new(SafetyConfig::default());
    let mut next = 0;
    let mut worst_gap_s: f64 = 0.0;
    let mut last_arrival: Option<f64> = None;
    let mut kills = 0;
    let ticks = (duration_s / TICK_S) as u64;
    for tick in 0..=ticks {
        let now = tick as f64 * TICK_S;
        while next < arrivals.len() && arrivals[next] <= now {
            if let Some(prev) = last_arrival {
                worst_gap_s = worst_gap_s.max(arrivals[next] - prev);
            }
            last_arrival = Some(arrivals[next]);
            monitor.on_heartbeat(arrivals[next], false);
            next += 1;
        }
        if matches!(
            monitor.state(),
            SafetyState::Killed(_) | SafetyState::Disarmed
        ) && last_arrival.is_some_and(|t| now - t < 0.1)
        {
            monitor.on_arm(now).expect("arms on a fresh heartbeat");
        }
        let was_killed = matches!(monitor.state(), SafetyState::Killed(_));
        monitor.tick(now);
        if !was_killed && matches!(monitor.state(), SafetyState::Killed(_)) {
            kills += 1;
        }
    }
    Soak {
        kills,
        worst_gap_s,
        lost,
    }
}

#[test]
fn ten_hours_at_five_percent_loss_give_no_false_kill() {
    for seed in 0..10 {
        let s = soak(
            LinkModel::new(lossy_edge(), seed),
            Path::Station,
            3600.0,
            None,
        );
        eprintln!(
            "seed {seed}: 1 h at 5% loss, each heartbeat over UDP and TCP and repeated over UDP: \
             {} datagram copies lost, longest gap {:.3} s, {} kills",
            s.lost, s.worst_gap_s, s.kills
        );
        assert_eq!(s.kills, 0, "seed {seed}: false kill");
        // The soak was lossy (about 5% of 72,000 datagrams lost) and the stalls showed.
        assert!(
            (2900..4400).contains(&s.lost),
            "seed {seed}: {} lost",
            s.lost
        );
        assert!(
            s.worst_gap_s > 0.2,
            "seed {seed}: worst gap {}",
            s.worst_gap_s
        );
        assert!(
            s.worst_gap_s < 0.4,
            "seed {seed}: worst gap {}",
            s.worst_gap_s
        );
    }
}

#[test]
fn the_edge_profile_itself_gives_no_false_kill_with_the_stations_copies() {
    // `802.11g-edge` as shipped: Gilbert-Elliott bursts (1% of segments start one, half of a
    // burst's segments lost), 25 ms with jitter, 1 Mbit/s. Bursts take the datagram and the
    // stream copies together, and a retransmission inside a burst is often lost too, so this
    // is harder than 5% of independent losses: 20 runs of ten minutes on each path.
    let edge = LinkProfile::named("802.11g-edge").expect("built-in profile");
    let paths = [Path::Station, Path::Both, Path::Datagram, Path::Stream];
    let mut kills = [0usize; 4];
    let mut worst = [0.0f64; 4];
    for seed in 0..20 {
        for (k, path) in paths.into_iter().enumerate() {
            let s = soak(LinkModel::new(edge.clone(), seed), path, 600.0, None);
            assert!(
                s.lost > 0 || path == Path::Stream,
                "{path:?} {seed}: nothing lost"
            );
            kills[k] += s.kills;
            worst[k] = worst[k].max(s.worst_gap_s);
        }
    }
    eprintln!(
        "edge profile, 200 min per path: false kills with the station's copies and repeat {} \
         (longest gap {:.3} s), both copies without the repeat {} ({:.3} s), UDP alone {} \
         ({:.3} s), TCP alone {} ({:.3} s)",
        kills[0], worst[0], kills[1], worst[1], kills[2], worst[2], kills[3], worst[3]
    );
    assert_eq!(kills[0], 0, "{kills:?}");
    // The gaps still came near the timeout: the bursts were there.
    assert!(worst[0] > 0.25, "{worst:?}");
    // Each copy earns its place: fewer kills with both than with either alone.
    assert!(kills[1] * 5 <= kills[2].min(kills[3]), "{kills:?}");
}

#[test]
fn either_link_alone_would_false_kill_at_five_percent_loss() {
    let (mut tcp_kills, mut udp_kills, mut udp_worst) = (0, 0, 0.0f64);
    for seed in 0..10 {
        let tcp = soak(
            LinkModel::new(lossy_edge(), seed),
            Path::Stream,
            3600.0,
            None,
        );
        let udp = soak(
            LinkModel::new(lossy_edge(), seed),
            Path::Datagram,
            3600.0,
            None,
        );
        eprintln!(
            "seed {seed}: 1 h at 5% loss: TCP alone {} false kills (longest gap {:.3} s), \
             UDP alone {} (longest gap {:.3} s)",
            tcp.kills, tcp.worst_gap_s, udp.kills, udp.worst_gap_s
        );
        // A lost retransmission stalls 0.2 + 0.4 s: past the timeout.
        assert!(tcp.worst_gap_s > 0.5, "seed {seed}: {}", tcp.worst_gap_s);
        tcp_kills += tcp.kills;
        udp_kills += udp.kills;
        udp_worst = udp_worst.max(udp.worst_gap_s);
    }
    eprintln!("in 10 h: TCP alone {tcp_kills} false kills, UDP alone {udp_kills}");
    assert!(
        tcp_kills > 100,
        "TCP alone: {tcp_kills} false kills in 10 h"
    );
    // Four datagrams lost in a row come within a few milliseconds of the timeout.
    assert!(udp_worst > 0.45, "UDP alone: longest gap {udp_worst} s");
}

#[test]
fn the_same_link_cut_for_longer_than_the_timeout_kills_on_every_path() {
    for path in [Path::Station, Path::Both, Path::Datagram, Path::Stream] {
        let s = soak(
            LinkModel::new(lossy_edge(), 0),
            path,
            600.0,
            Some((300.0, 0.6)),
        );
        assert!(s.kills >= 1, "{path:?}: {s:?}");
    }
    let s = soak(
        LinkModel::new(lossy_edge(), 0),
        Path::Station,
        600.0,
        Some((300.0, 0.6)),
    );
    assert_eq!(s.kills, 1, "the cut alone: {s:?}");
}
