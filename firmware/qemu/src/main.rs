//! The QEMU board (`qemu-system-arm -machine lm3s6965evb`): the firmware core with the rig
//! simulated on the MCU. UART0 is the host link (docs/hardware-protocol.md), UART1 a console
//! that logs the link's events and answers two commands: `stats` (the firmware's counters, the
//! longest period's work in SysTick cycles, and the longest without the simulated plant, the work
//! a board with a real rig does) and `panic` (a deliberate panic, to test that the
//! panic handler leaves both ESC outputs at motors-off).
#![no_std]
#![no_main]

use core::fmt::Write;
use core::sync::atomic::{AtomicU16, AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use tworotor_firmware::sim::{SimParams, OnChipRig};
use tworotor_firmware::{
    Counters, DEFAULT_MAX_WATCHDOG_MS, Hardware, Link, LinkConfig, LinkEvent, Outgoing, RawSample,
};
use tworotor_wire::FirmwareName;

/// The core clock (and SysTick's, with the core clock source) QEMU gives the lm3s6965evb at
/// reset: its stellaris model runs sysclk at 200 MHz / (RCC.SYSDIV + 1), and RCC resets to
/// 0x078E3AC0 (SYSDIV = 15; RCC2, bit 31 clear, is not used), so 12.5 MHz. This firmware never
/// writes RCC.
const CLOCK_HZ: u64 = 12_500_000;
/// SysTick counts down from this and wraps (24 bits).
const SYST_RELOAD: u32 = 0x00ff_ffff;

/// The two ESC outputs (duty, 0 = motors off): this board's stand-in for the PWM compare
/// registers, read back by the console and the panic handler.
static ESC: [AtomicU16; 2] = [AtomicU16::new(0), AtomicU16::new(0)];
/// SysTick wraps since reset.
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// A PL011 UART of the LM3S6965 (QEMU models UART0..2 as PL011).
struct Uart(usize);

const UART0: Uart = Uart(0x4000_c000);
const UART1: Uart = Uart(0x4000_d000);

/// The console UART, as a value to `write!` to.
fn console() -> Uart {
    Uart(UART1.0)
}

impl Uart {
    const DR: usize = 0x000;
    const FR: usize = 0x018;
    const LCRH: usize = 0x02c;
    const CTL: usize = 0x030;
    const FR_RXFE: u32 = 1 << 4;
    const FR_TXFF: u32 = 1 << 5;

    fn reg(&self, off: usize) -> *mut u32 {
        (self.0 + off) as *mut u32
    }

    /// 8N1 with FIFOs, receiver and transmitter on.
    fn init(&self) {
        // SAFETY: these are the UART's documented registers, and nothing else touches them.
        unsafe {
            self.reg(Self::LCRH).write_volatile((0b11 << 5) | (1 << 4));
            self.reg(Self::CTL).write_volatile(1 | (1 << 8) | (1 << 9));
        }
    }

    fn write(&self, bytes: &[u8]) {
        for &b in bytes {
            // SAFETY: as in `init`.
            unsafe {
                while self.reg(Self::FR).read_volatile() & Self::FR_TXFF != 0 {}
                self.reg(Self::DR).write_volatile(u32::from(b));
            }
        }
    }

    fn read(&self) -> Option<u8> {
        // SAFETY: as in `init`.
        unsafe {
            if self.reg(Self::FR).read_volatile() & Self::FR_RXFE != 0 {
                None
            } else {
                Some(self.reg(Self::DR).read_volatile() as u8)
            }
        }
    }
}

impl Write for Uart {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        Uart::write(self, s.as_bytes());
        Ok(())
    }
}

/// SysTick cycles since reset.
fn cycles() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::SeqCst);
        let v = cortex_m::peripheral::SYST::get_current();
        if WRAPS.load(Ordering::SeqCst) == w {
            return u64::from(w) * (u64::from(SYST_RELOAD) + 1) + u64::from(SYST_RELOAD - v);
        }
    }
}

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::SeqCst);
}

fn motors_off() {
    ESC[0].store(0, Ordering::SeqCst);
    ESC[1].store(0, Ordering::SeqCst);
}

struct Board {
    rig: OnChipRig,
    /// SysTick cycles spent in the simulated plant since the counter was last cleared.
    plant_cycles: u64,
}

impl Hardware for Board {
    fn now_us(&mut self) -> u64 {
        cycles() * 1_000_000 / CLOCK_HZ
    }

    fn set_motors(&mut self, right: u16, left: u16) {
        ESC[0].store(right, Ordering::SeqCst);
        ESC[1].store(left, Ordering::SeqCst);
    }

    fn sample(&mut self) -> RawSample {
        self.rig.sample()
    }

    fn send(&mut self, frame: &[u8], _what: Outgoing) {
        UART0.write(frame);
    }

    fn period(&mut self, right: u16, left: u16) {
        let t0 = cycles();
        self.rig.step(right, left);
        self.plant_cycles += cycles() - t0;
    }

    fn event(&mut self, e: LinkEvent) {
        let t = self.now_us();
        let mut c = console();
        let _ = match e {
            LinkEvent::Hello(v) => writeln!(c, "{t} hello (host protocol v{v})"),
            LinkEvent::Armed => writeln!(c, "{t} armed"),
            LinkEvent::Disarmed => writeln!(c, "{t} disarmed"),
            LinkEvent::WatchdogTripped {
                since_us,
                deadline_us,
            } => writeln!(
                c,
                "{t} watchdog: motors off {since_us} us after the last command (deadline {deadline_us} us)"
            ),
            LinkEvent::Refused(e) => writeln!(c, "{t} host frame refused: {e}"),
            LinkEvent::SeqGap(want, got) => {
                writeln!(c, "{t} host seq gap: expected {want}, got {got}")
            }
            LinkEvent::Clamped => writeln!(c, "{t} duty clamped"),
        };
    }
}

fn stats(c: &Counters, worst: u64, worst_link: u64) {
    let _ = writeln!(
        console(),
        "stats frames={} corrupt={} seq_gaps={} stale={} not_armed={} clamped={} watchdog_clamped={} watchdog_trips={} before_hello={} esc={},{} worst_period_cycles={worst} worst_link_cycles={worst_link}",
        c.frames,
        c.corrupt,
        c.seq_gaps,
        c.stale,
        c.not_armed,
        c.clamped,
        c.watchdog_clamped,
        c.watchdog_trips,
        c.before_hello,
        ESC[0].load(Ordering::SeqCst),
        ESC[1].load(Ordering::SeqCst),
    );
}

#[entry]
fn main() -> ! {
    // Motors off before anything else.
    motors_off();
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        panic!("core peripherals taken twice");
    };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(SYST_RELOAD);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();
    UART0.init();
    UART1.init();

    let mut board = Board {
        rig: OnChipRig::new(SimParams::default()),
        plant_cycles: 0,
    };
    let mut link = Link::new(LinkConfig {
        firmware: FirmwareName::truncated("tworotor-fw qemu-lm3s6965 0.1"),
        max_duty: u16::MAX,
        // The longest deadline a host may ask for: the 100 ms flights and the 400 ms of the
        // QEMU test fit; a host that asks for more and dies stops the motors after 1 s.
        max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
    });
    link.power_up(&mut board);
    let _ = writeln!(
        console(),
        "0 tworotor firmware up (lm3s6965evb, simulated rig)"
    );

    let mut line = [0u8; 16];
    let mut line_len = 0;
    let mut worst = 0u64;
    let mut worst_link = 0u64;
    loop {
        while let Some(b) = UART0.read() {
            board.plant_cycles = 0;
            let t0 = cycles();
            link.on_bytes(&[b], &mut board);
            // The byte that ends a Pwm frame carries the period's work: decode, apply, plant,
            // sample, encode and send.
            let work = cycles() - t0;
            worst = worst.max(work);
            worst_link = worst_link.max(work - board.plant_cycles);
        }
        link.poll(&mut board);
        while let Some(b) = UART1.read() {
            if b == b'\n' || b == b'\r' {
                match &line[..line_len] {
                    b"stats" => stats(&link.counters(), worst, worst_link),
                    b"panic" => panic!("deliberate panic from the console"),
                    _ => {}
                }
                line_len = 0;
            } else if line_len < line.len() {
                line[line_len] = b;
                line_len += 1;
            }
        }
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    // Motors off first: nothing after this may drive them again.
    motors_off();
    cortex_m::interrupt::disable();
    let _ = writeln!(
        console(),
        "panic: {} -- motors off (esc={},{})",
        info.message(),
        ESC[0].load(Ordering::SeqCst),
        ESC[1].load(Ordering::SeqCst)
    );
    loop {
        cortex_m::asm::wfi();
    }
}
