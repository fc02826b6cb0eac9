//! The firmware's counters where a debug probe reads them: `TWOROTOR_STATS`, a block of 32-bit
//! words at a symbol of that name, refreshed by the 1 ms tick. The block describes itself, so a
//! reader needs only the symbol's address (from the ELF): word 0 is `MAGIC`, words 1 and 2 the
//! address and length of `NAMES` (in flash), then one word per name, in order. With a probe:
//! `probe-rs read --chip RP2040 b32 <address of TWOROTOR_STATS> 16`; the emulator harness
//! (firmware/rp2040/sim) reads it the same way.

use core::sync::atomic::{AtomicU32, Ordering};
use tworotor_drivers::board::BoardCounters;
use tworotor_firmware::Counters;

/// "TWRS": the block has been written at least once.
pub const MAGIC: u32 = 0x5457_5253;
/// The counters' names, comma-separated, in the order of the words after the header.
const NAMES: &str = "frames,corrupt,seq_gaps,stale,not_armed,clamped,watchdog_clamped,\
watchdog_trips,before_hello,imu_errors,tx_overflows,encoder_errors";
const COUNT: usize = 12;
const HEADER: usize = 3;

#[unsafe(no_mangle)]
static TWOROTOR_STATS: [AtomicU32; HEADER + COUNT] = [const { AtomicU32::new(0) }; HEADER + COUNT];

/// Writes the counters of the link, the board and the encoder into the block.
pub fn publish(link: &Counters, board: &BoardCounters, encoder_errors: u32) {
    let values: [u32; COUNT] = [
        link.frames,
        link.corrupt,
        link.seq_gaps,
        link.stale,
        link.not_armed,
        link.clamped,
        link.watchdog_clamped,
        link.watchdog_trips,
        link.before_hello,
        board.imu_errors,
        board.tx_overflows,
        encoder_errors,
    ];
    for (word, v) in TWOROTOR_STATS[HEADER..].iter().zip(values) {
        word.store(v, Ordering::Relaxed);
    }
    // The header last, so that a reader that sees the magic sees a whole block.
    TWOROTOR_STATS[1].store(NAMES.as_ptr() as u32, Ordering::Relaxed);
    TWOROTOR_STATS[2].store(NAMES.len() as u32, Ordering::Relaxed);
    TWOROTOR_STATS[0].store(MAGIC, Ordering::Release);
}

/// The names and the words must agree: one name per counter.
const _: () = {
    let b = NAMES.as_bytes();
    let mut commas = 0;
    let mut i = 0;
    while i < b.len() {
        if b[i] == b',' {
            commas += 1;
        }
        i += 1;
    }
    assert!(commas + 1 == COUNT, "one name per counter in NAMES");
};
