//! Throttling of failed authentications per peer address. Each address has a bucket of
//! [`BURST`] failures that refills at [`REFILL_PER_S`]. Once it is empty, each further failure
//! from that address is answered only at its turn, [`PENALTY`] after the one before (the wait is
//! asynchronous: nothing else waits, the loop least of all), and while that queue reaches more
//! than [`MAX_WAIT`] ahead, the address's calls are refused without being checked. So a guessing
//! burst gets about one checked guess per `PENALTY`, while a caller with valid credentials at
//! the same address passes at once (unless the queue is full), and other addresses do not
//! notice anything.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Failures an address may make before it is slowed down.
pub const BURST: f64 = 10.0;
/// Failures per second that an address may keep up without being slowed down.
pub const REFILL_PER_S: f64 = 1.0;
/// While slowed down, one failure answered per this interval.
pub const PENALTY: Duration = Duration::from_millis(500);
/// While the answers queued for an address reach further ahead than this, its calls are
/// refused unchecked.
pub const MAX_WAIT: Duration = Duration::from_secs(4);
/// Addresses tracked at most (the quietest are forgotten first).
const MAX_PEERS: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Peer {
    /// Failures left before slowing down.
    tokens: f64,
    updated: Instant,
    /// When the next slowed-down failure may be answered.
    next_turn: Instant,
}

impl Peer {
    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.updated).as_secs_f64();
        self.tokens = (self.tokens + dt * REFILL_PER_S).min(BURST);
        self.updated = now;
    }
}

/// The per-address failure buckets.
#[derive(Debug, Default)]
pub struct Throttle {
    peers: Mutex<HashMap<IpAddr, Peer>>,
}

impl Throttle {
    /// Whether a call from `ip` may be checked at all: `Err(behind)` while its address's queue
    /// of slowed-down answers reaches more than [`MAX_WAIT`] ahead.
    pub fn admit(&self, ip: IpAddr, now: Instant) -> Result<(), Duration> {
        let Ok(peers) = self.peers.lock() else {
            return Ok(());
        };
        match peers.get(&ip) {
            Some(p) if p.next_turn > now + MAX_WAIT => Err(p.next_turn - now),
            _ => Ok(()),
        }
    }

    /// Counts a failed authentication from `ip`; returns how long its answer must wait (zero
    /// while the address is within its burst).
    pub fn failed(&self, ip: IpAddr, now: Instant) -> Duration {
        let Ok(mut peers) = self.peers.lock() else {
            return Duration::ZERO;
        };
        if peers.len() >= MAX_PEERS && !peers.contains_key(&ip) {
            // Forget the addresses that have refilled, else the one quiet for longest.
            peers.retain(|_, p| {
                p.refill(now);
                p.tokens < BURST || p.next_turn > now
            });
            if peers.len() >= MAX_PEERS
                && let Some(oldest) = peers.iter().min_by_key(|(_, p)| p.updated).map(|(k, _)| *k)
            {
                peers.remove(&oldest);
            }
        }
        let p = peers.entry(ip).or_insert(Peer {
            tokens: BURST,
            updated: now,
            next_turn: now,
        });
        p.refill(now);
        if p.tokens >= 1.0 {
            p.tokens -= 1.0;
            return Duration::ZERO;
        }
        let at = p.next_turn.max(now);
        p.next_turn = at + PENALTY;
        at - now
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_is_answered_one_failure_per_penalty_then_refused_unchecked() {
        let t = Throttle::default();
        let ip: IpAddr = "10.0.0.7".parse().expect("ip");
        let other: IpAddr = "10.0.0.8".parse().expect("ip");
        let t0 = Instant::now();
        for i in 0..BURST as u32 {
            assert_eq!(t.failed(ip, t0), Duration::ZERO, "failure {i}");
        }
        // Slowed down: each failure's answer takes the next turn, PENALTY apart.
        for k in 0..=(MAX_WAIT.as_millis() / PENALTY.as_millis()) as u32 {
            assert_eq!(t.admit(ip, t0), Ok(()), "turn {k}");
            assert_eq!(t.failed(ip, t0), PENALTY * k);
        }
        // The queue now reaches more than MAX_WAIT ahead: refused unchecked.
        assert!(t.admit(ip, t0).is_err());
        // Another address is not affected.
        assert_eq!(t.admit(other, t0), Ok(()));
        assert_eq!(t.failed(other, t0), Duration::ZERO);
        // As the turns pass, the address may be checked again; its bucket refills at
        // REFILL_PER_S.
        let later = t0 + MAX_WAIT + PENALTY * 2;
        assert_eq!(t.admit(ip, later), Ok(()));
        let much_later = later + Duration::from_secs_f64(BURST / REFILL_PER_S);
        assert_eq!(t.failed(ip, much_later), Duration::ZERO);
    }

    #[test]
    fn the_table_stays_bounded() {
        let t = Throttle::default();
        let now = Instant::now();
        for i in 0..(MAX_PEERS as u32 + 100) {
            t.failed(IpAddr::from(i.to_be_bytes()), now);
        }
        assert!(t.peers.lock().expect("lock").len() <= MAX_PEERS);
    }
}
