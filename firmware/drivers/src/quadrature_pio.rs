//! The RP2040 PIO program that samples the encoder's two channels and queues every new state, as
//! machine words (RP2040 datasheet §3.4, instruction encoding), so the host tests run exactly the
//! words the board loads. The board feeds each queued state to the Gray-code decoder
//! (`encoder::Quadrature`). IN base = A, so a word is A in bit 0 and B in bit 1; input shift left,
//! RX FIFO joined (8 words); no side-set, no delays.
//!
//! ```text
//!  0      in   pins, 2       ; the state at start...
//!  1      mov  x, isr        ; ...is the last state seen
//!  2      push block         ; ...and the first word
//!  3 sample:
//!         mov  isr, null     ; clear the ISR and its shift count
//!  4      in   pins, 2
//!  5      mov  y, isr
//!  6      jmp  x!=y changed
//!  7      jmp  sample
//!  8 changed:
//!         mov  x, y
//!  9      push block         ; stalls while the FIFO is full, then samples again
//! 10      jmp  sample
//! ```

/// The program, loaded at any offset (its jumps are relocated by the loader).
pub const PROGRAM: [u16; 11] = [
    0x4002, // in pins, 2: IN (010), source PINS (000), count 2
    0xa026, // mov x, isr: MOV (101), dest X (001), op none, source ISR (110)
    0x8020, // push block: PUSH (100), bit 7 = 0, IfFull 0, Block 1
    0xa0c3, // mov isr, null: dest ISR (110), source NULL (011)
    0x4002, // in pins, 2
    0xa046, // mov y, isr: dest Y (010), source ISR (110)
    0x00a8, // jmp x!=y 8: JMP (000), condition X!=Y (101), address 8
    0x0003, // jmp 3
    0xa022, // mov x, y: dest X (001), source Y (010)
    0x8020, // push block
    0x0003, // jmp 3
];

/// Where the program wraps (it never reaches the end: the last instruction jumps).
pub const WRAP_SOURCE: u8 = 10;
pub const WRAP_TARGET: u8 = 0;

#[cfg(test)]
mod tests {
    //! A PIO state machine interpreter for the instructions the program uses, written from the
    //! datasheet's encoding (it refuses any other), one instruction per clock, so the words are
    //! checked for what they do, not against another assembler.
    use super::*;
    use crate::encoder::{EncoderCounter, Quadrature};
    extern crate std;
    use std::collections::VecDeque;
    use std::vec::Vec;

    struct Sm {
        pc: u8,
        x: u32,
        y: u32,
        isr: u32,
        isr_count: u8,
        fifo: VecDeque<u32>,
    }

    impl Sm {
        fn new() -> Sm {
            Sm {
                pc: 0,
                x: 0,
                y: 0,
                isr: 0,
                isr_count: 0,
                fifo: VecDeque::new(),
            }
        }

        /// One clock with the pins at `pins` (bit 0 = IN base).
        fn step(&mut self, pins: u32) {
            let w = PROGRAM[usize::from(self.pc)];
            assert_eq!(w & 0x1f00, 0, "no delay or side-set in {w:#06x}");
            let next = if self.pc == WRAP_SOURCE {
                WRAP_TARGET
            } else {
                self.pc + 1
            };
            match w >> 13 {
                0b000 => {
                    let cond = (w >> 5) & 0b111;
                    let take = match cond {
                        0b000 => true,
                        0b101 => self.x != self.y,
                        c => panic!("jmp condition {c:03b} not modelled"),
                    };
                    self.pc = if take { (w & 0x1f) as u8 } else { next };
                }
                0b010 => {
                    assert_eq!((w >> 5) & 0b111, 0b000, "in from PINS only");
                    let n = (w & 0x1f) as u8;
                    assert!(n > 0 && n < 32);
                    let mask = (1u32 << n) - 1;
                    // Shift left: the new bits enter at the LSB.
                    self.isr = (self.isr << n) | (pins & mask);
                    self.isr_count += n;
                    self.pc = next;
                }
                0b100 => {
                    assert_eq!(w & 0x80, 0, "push, not pull");
                    assert_eq!(w & 0x40, 0, "no IfFull");
                    let block = w & 0x20 != 0;
                    if self.fifo.len() == 8 {
                        if block {
                            return; // stall: the same instruction next clock
                        }
                    } else {
                        self.fifo.push_back(self.isr);
                    }
                    self.isr = 0;
                    self.isr_count = 0;
                    self.pc = next;
                }
                0b101 => {
                    assert_eq!((w >> 3) & 0b11, 0, "no mov operation");
                    let src = match w & 0b111 {
                        0b001 => self.x,
                        0b010 => self.y,
                        0b011 => 0,
                        0b110 => self.isr,
                        s => panic!("mov source {s:03b} not modelled"),
                    };
                    match (w >> 5) & 0b111 {
                        0b001 => self.x = src,
                        0b010 => self.y = src,
                        0b110 => {
                            self.isr = src;
                            self.isr_count = 0;
                        }
                        d => panic!("mov destination {d:03b} not modelled"),
                    }
                    self.pc = next;
                }
                op => panic!("opcode {op:03b} not modelled"),
            }
        }
    }

    fn pins(a: bool, b: bool) -> u32 {
        u32::from(a) | (u32::from(b) << 1)
    }

    /// Runs the program over `states` (A, B), each held `hold` clocks; the CPU drains the FIFO
    /// every `drain_every` clocks into a decoder made from the first word.
    fn run(states: &[(bool, bool)], hold: usize, drain_every: usize) -> (Quadrature, usize) {
        let mut sm = Sm::new();
        let mut q: Option<Quadrature> = None;
        let mut max_fill = 0;
        let mut t = 0;
        let drain = |sm: &mut Sm, q: &mut Option<Quadrature>| {
            while let Some(v) = sm.fifo.pop_front() {
                let (a, b) = (v & 1 != 0, v & 2 != 0);
                match q {
                    None => *q = Some(Quadrature::new(a, b)),
                    Some(q) => q.update(a, b),
                }
            }
        };
        for &(a, b) in states {
            for _ in 0..hold {
                sm.step(pins(a, b));
                max_fill = max_fill.max(sm.fifo.len());
                t += 1;
                if t % drain_every == 0 {
                    drain(&mut sm, &mut q);
                }
            }
        }
        for _ in 0..64 {
            let last = states.last().copied().unwrap_or_default();
            sm.step(pins(last.0, last.1));
        }
        drain(&mut sm, &mut q);
        (q.expect("the first word"), max_fill)
    }

    fn forward(from: usize, n: usize) -> Vec<(bool, bool)> {
        const SEQ: [(bool, bool); 4] = [(false, false), (true, false), (true, true), (false, true)];
        (from..from + n).map(|i| SEQ[i % 4]).collect()
    }

    #[test]
    fn every_edge_is_queued_and_decoded() {
        // Start at A = B = 1 (idle with pull-ups): 1000 steps forward, 10 clocks apart.
        let mut s = forward(2, 1001);
        let (q, _) = run(&s, 10, 1);
        assert_eq!((q.count(), q.errors()), (1000, 0));
        // And back again.
        s.reverse();
        let (q, _) = run(&s, 10, 1);
        assert_eq!((q.count(), q.errors()), (-1000, 0));
    }

    #[test]
    fn eight_changes_wait_in_the_fifo_while_the_cpu_is_busy() {
        // The CPU drains every 400 clocks (a 0.4 ms burst at a 1 MHz PIO clock); 8 steps in that
        // window, 50 clocks apart, all arrive.
        let s = forward(0, 801);
        let (q, fill) = run(&s, 50, 400);
        assert_eq!((q.count(), q.errors()), (800, 0));
        assert_eq!(fill, 8, "the FIFO filled up and nothing was lost");
    }

    #[test]
    fn an_overrun_stalls_at_push_then_resamples() {
        // 15 states 10 clocks apart and no CPU: the start word and 7 changes fill the FIFO, the
        // 8th change (s8) waits in the ISR at `push`, s9..s14 pass unseen.
        let s = forward(0, 15);
        let mut sm = Sm::new();
        for &(a, b) in &s {
            for _ in 0..10 {
                sm.step(pins(a, b));
            }
        }
        assert_eq!(sm.pc, 9, "stalled at push");
        let words: Vec<u32> = sm.fifo.drain(..).collect();
        let want: Vec<u32> = s[..8].iter().map(|&(a, b)| pins(a, b)).collect();
        assert_eq!(words, want);
        // Drained: the stale s8 goes out, then the state now (s14) is sampled and pushed.
        let (a, b) = s[14];
        for _ in 0..20 {
            sm.step(pins(a, b));
        }
        let late: Vec<u32> = sm.fifo.drain(..).collect();
        assert_eq!(late, [pins(s[8].0, s[8].1), pins(a, b)]);
        // s8 = 00 to s14 = 11 is a double transition: the decoder counts an error instead of a
        // direction (a skip of a whole cycle, 4 steps, could not be seen by any sampler).
        let mut q = Quadrature::new(false, false);
        for v in words.iter().chain(&late).skip(1) {
            q.update(v & 1 != 0, v & 2 != 0);
        }
        assert_eq!((q.count(), q.errors()), (8, 1));
    }
}
