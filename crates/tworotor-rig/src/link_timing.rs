//! The serial link's timing, from the host's clock and the MCU's (`SensorFrame::mcu_time_us`):
//! the round trip, an estimate of each one-way latency, and the MCU's sample period and its
//! jitter, over the last [`WINDOW`] answered PWM frames of the session (a handshake starts the
//! window again).
//!
//! For answered PWM frame k, sent at host time s_k, sampled on the MCU at m_k (its
//! `mcu_time_us`, unwrapped) and received at host time r_k:
//!
//! - round trip `r_k - s_k`;
//! - a_k = m_k - s_k is the uplink latency (host send to MCU sample) plus the unknown offset
//!   between the two clocks, and b_k = r_k - m_k the downlink latency minus it. The offset is
//!   estimated as (min a - min b) / 2, which is exact when the fastest frames in the window took
//!   as long up as down (the NTP assumption); `uplink_us` and `downlink_us` are the medians of
//!   a_k and b_k corrected by it. A constant delay added to one direction after the window's
//!   fastest frames shows in that direction only;
//! - the MCU's period, the median of m_k - m_(k-1), and its jitter, the largest
//!   |(m_k - m_(k-1)) - (s_k - s_(k-1))|: how much the link moved the MCU's samples against the
//!   host's own send times (the change of the uplink latency between frames; the host loop's
//!   own lateness is not in it, `Status.late_periods` counts that). Clock drift adds its ppm of
//!   the period, well under a microsecond.

use std::collections::VecDeque;
use std::time::Instant;

/// Exchanges the statistics cover.
pub const WINDOW: usize = 256;

/// One answered PWM frame.
#[derive(Debug, Clone, Copy)]
struct Exchange {
    rtt: f64,
    /// MCU sample time minus host send time (us, with the clock offset in it).
    up: f64,
    /// Host receive time minus MCU sample time (us, minus the clock offset).
    down: f64,
    /// |MCU interval - host send interval| to the previous exchange (us), if there was one.
    jitter: Option<f64>,
    /// MCU interval to the previous exchange (us), if there was one.
    period: Option<f64>,
}

/// What the window says (all in us; 0 before there is data).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TimingStats {
    pub rtt_last_us: f64,
    pub rtt_p50_us: f64,
    pub rtt_max_us: f64,
    pub uplink_us: f64,
    pub downlink_us: f64,
    pub mcu_period_us: f64,
    pub mcu_period_jitter_us: f64,
}

/// The window of exchanges and the previous one's clocks.
#[derive(Debug, Default)]
pub struct LinkTiming {
    base: Option<Instant>,
    window: VecDeque<Exchange>,
    /// The previous exchange: host send time (us since `base`) and unwrapped MCU time (us).
    prev: Option<(f64, f64, u32)>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl LinkTiming {
    /// A new session (handshake): the window starts again, since an MCU that reset restarted
    /// its clock (and the clock offset with it).
    pub fn new_session(&mut self) {
        self.prev = None;
        self.window.clear();
    }

    /// Records a PWM frame sent at `sent`, answered by a sensor frame stamped `mcu_time_us`
    /// that arrived at `received`; returns the statistics of the window.
    pub fn record(&mut self, sent: Instant, received: Instant, mcu_time_us: u32) -> TimingStats {
        let base = *self.base.get_or_insert(sent);
        let us = |t: Instant| t.saturating_duration_since(base).as_secs_f64() * 1e6;
        let (s, r) = (us(sent), us(received));
        // The MCU clock wraps after 2^32 us: unwrap it against the previous exchange.
        let (m, period, jitter) = match self.prev {
            Some((ps, pm, praw)) => {
                let dm = f64::from(mcu_time_us.wrapping_sub(praw));
                (pm + dm, Some(dm), Some((dm - (s - ps)).abs()))
            }
            None => (f64::from(mcu_time_us), None, None),
        };
        self.prev = Some((s, m, mcu_time_us));
        if self.window.len() == WINDOW {
            self.window.pop_front();
        }
        self.window.push_back(Exchange {
            rtt: r - s,
            up: m - s,
            down: r - m,
            jitter,
            period,
        });
        self.stats()
    }

    fn stats(&self) -> TimingStats {
        let w = &self.window;
        let col = |f: fn(&Exchange) -> f64| w.iter().map(f).collect::<Vec<f64>>();
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let (up, down, rtt) = (col(|e| e.up), col(|e| e.down), col(|e| e.rtt));
        // The clock offset that makes the fastest frames as long up as down.
        let offset = (min(&up) - min(&down)) / 2.0;
        TimingStats {
            rtt_last_us: w.back().map_or(0.0, |e| e.rtt),
            rtt_p50_us: median(rtt.clone()),
            rtt_max_us: rtt.iter().copied().fold(0.0, f64::max),
            uplink_us: median(up) - offset,
            downlink_us: median(down) + offset,
            mcu_period_us: median(w.iter().filter_map(|e| e.period).collect()),
            mcu_period_jitter_us: w.iter().filter_map(|e| e.jitter).fold(0.0, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// Exchanges every `period` us with given one-way latencies, against an MCU clock that is
    /// `offset` us ahead of the host's (and wraps).
    fn run(t: &mut LinkTiming, t0: Instant, ks: std::ops::Range<u64>, up: u64, down: u64) {
        let offset: u64 = u64::from(u32::MAX) - 30_000; // wraps within the first exchanges
        for k in ks {
            // The host sends late every third period (its own lateness, not the link's).
            let s = k * 10_000 + if k % 3 == 0 { 700 } else { 0 };
            let m = (s + up + offset) as u32;
            let sent = t0 + Duration::from_micros(s);
            t.record(sent, sent + Duration::from_micros(up + down), m);
        }
    }

    #[test]
    fn one_way_latencies_period_and_jitter_from_the_two_clocks() {
        let t0 = Instant::now();
        let mut t = LinkTiming::default();
        run(&mut t, t0, 0..50, 300, 300);
        let s = t.stats();
        assert!((s.uplink_us - 300.0).abs() < 1e-3, "{s:?}");
        assert!((s.downlink_us - 300.0).abs() < 1e-3, "{s:?}");
        assert!((s.rtt_p50_us - 600.0).abs() < 1e-3, "{s:?}");
        // The host's late sends move the MCU's samples by the same amount: no link jitter.
        assert!((s.mcu_period_us - 10_000.0).abs() < 1e-3, "{s:?}");
        assert!(s.mcu_period_jitter_us < 1e-3, "{s:?}");
        // 20 ms more on the downlink from now on: it shows there, not on the uplink.
        run(&mut t, t0, 50..150, 300, 20_300);
        let s = t.stats();
        assert!((s.uplink_us - 300.0).abs() < 1e-3, "{s:?}");
        assert!((s.downlink_us - 20_300.0).abs() < 1e-3, "{s:?}");
        assert!((s.rtt_max_us - 20_600.0).abs() < 1e-3, "{s:?}");
        assert!(s.mcu_period_jitter_us < 1e-3, "{s:?}");
        // One frame 4 ms late on the uplink: 4 ms of jitter (into that sample and out of it).
        let sent = t0 + Duration::from_micros(150 * 10_000);
        let m = (150 * 10_000 + 4_300 + u64::from(u32::MAX) - 30_000) as u32;
        let s = t.record(sent, sent + Duration::from_micros(4_300 + 20_300), m);
        assert!((s.mcu_period_jitter_us - 4_000.0).abs() < 1e-3, "{s:?}");
        assert!((s.rtt_last_us - 24_600.0).abs() < 1e-3, "{s:?}");
        // A new session with the MCU's clock restarted near 0: no interval across it, and the
        // estimates come from the new session's frames alone.
        t.new_session();
        let sent = t0 + Duration::from_micros(160 * 10_000);
        let s = t.record(sent, sent + Duration::from_micros(800), 1_000);
        assert!((s.uplink_us - 400.0).abs() < 1e-3, "{s:?}");
        assert!((s.rtt_max_us - 800.0).abs() < 1e-3, "{s:?}");
        assert_eq!(
            (s.mcu_period_us, s.mcu_period_jitter_us),
            (0.0, 0.0),
            "{s:?}"
        );
    }
}
