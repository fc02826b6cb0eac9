//! Throttling of failed authentications per peer address. Each address has a bucket of
//! [`BURST`] failures that refills at [`REFILL_PER_S`]; while it is empty, that address's calls
//! are checked one at a time, [`PENALTY`] apart (the wait is asynchronous: nothing else waits,
//! the loop least of all), and a call that would wait more than [`MAX_WAIT`] is refused at once
//! without being checked. So a guessing burst from one address gets a few answers per second,
//! and other addresses (the class, the e-stop) do not notice it.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Failures an address may make before it is slowed down.
pub const BURST: f64 = 10.0;
/// Failures per second that an address may keep up without being slowed down.
pub const REFILL_PER_S: f64 = 1.0;
/// While slowed down, one check per this interval.
pub const PENALTY: Duration = Duration::from_millis(500);
/// A call that would wait longer than this is refused unchecked.
pub const MAX_WAIT: Duration = Duration::from_secs(4);
/// Addresses tracked at most (the oldest are forgotten first).
const MAX_PEERS: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Peer {
    /// Failures left before slowing down.
    tokens: f64,
    updated: Instant,
    /// When the next check may run (slowed down only).
    next_turn: Instant,
}

impl Peer {
    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.updated).as_secs_f64();
        self.tokens = (self.tokens + dt * REFILL_PER_S).min(BURST);
        self.updated = now;
    }
}

/// What a peer's call must do before its credentials are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    /// Go ahead.
    Now,
    /// Wait this long first.
    After(Duration),
    /// Refused: the address is this far behind.
    Refused(Duration),
}

/// The per-address failure buckets.
#[derive(Debug, Default)]
pub struct Throttle {
    peers: Mutex<HashMap<IpAddr, Peer>>,
}

impl Throttle {
    /// The turn of a call from `ip` at `now` (a slowed-down address's call takes the next slot).
    pub fn turn(&self, ip: IpAddr, now: Instant) -> Turn {
        let Ok(mut peers) = self.peers.lock() else {
            return Turn::Now;
        };
        let Some(p) = peers.get_mut(&ip) else {
            return Turn::Now;
        };
        p.refill(now);
        if p.tokens >= 1.0 {
            return Turn::Now;
        }
        let at = p.next_turn.max(now);
        let wait = at - now;
        if wait > MAX_WAIT {
            return Turn::Refused(wait);
        }
        p.next_turn = at + PENALTY;
        if wait.is_zero() {
            Turn::Now
        } else {
            Turn::After(wait)
        }
    }

    /// Counts a failed authentication from `ip`; returns whether the address is now slowed down.
    pub fn failed(&self, ip: IpAddr, now: Instant) -> bool {
        let Ok(mut peers) = self.peers.lock() else {
            return false;
        };
        if peers.len() >= MAX_PEERS && !peers.contains_key(&ip) {
            // Forget the addresses that have refilled, else the longest quiet one.
            peers.retain(|_, p| {
                p.refill(now);
                p.tokens < BURST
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
        p.tokens = (p.tokens - 1.0).max(0.0);
        p.tokens < 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_is_slowed_to_one_check_per_penalty_and_refills() {
        let t = Throttle::default();
        let ip: IpAddr = "10.0.0.7".parse().expect("ip");
        let other: IpAddr = "10.0.0.8".parse().expect("ip");
        let t0 = Instant::now();
        for i in 0..9 {
            assert!(!t.failed(ip, t0), "failure {i}");
            assert_eq!(t.turn(ip, t0), Turn::Now);
        }
        assert!(t.failed(ip, t0), "the 10th failure empties the bucket");
        // Slowed down: each call takes the next slot, PENALTY apart, up to MAX_WAIT.
        assert_eq!(t.turn(ip, t0), Turn::Now);
        assert_eq!(t.turn(ip, t0), Turn::After(PENALTY));
        assert_eq!(t.turn(ip, t0), Turn::After(PENALTY * 2));
        let slots = (MAX_WAIT.as_millis() / PENALTY.as_millis()) as u32;
        for k in 3..=slots {
            assert_eq!(t.turn(ip, t0), Turn::After(PENALTY * k));
        }
        assert!(matches!(t.turn(ip, t0), Turn::Refused(_)));
        // Another address is not affected.
        assert_eq!(t.turn(other, t0), Turn::Now);
        // One failure's worth refills in 1 / REFILL_PER_S.
        let later = t0 + Duration::from_secs_f64(1.0 / REFILL_PER_S);
        assert_eq!(t.turn(ip, later), Turn::Now);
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
