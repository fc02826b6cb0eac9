//! The Raspberry Pi Pico board (RP2040, embassy-rp): the firmware core's link over USB CDC-ACM,
//! the two ESCs on PWM slice 1 (GP2 right, GP3 left; 400 Hz, 1000-2000 µs), the MPU-6050 on I2C0
//! (GP4 SDA, GP5 SCL, 400 kHz), the pivot encoder on GP14 (A) and GP15 (B) through a PIO state
//! machine that queues every change of the two channels, and the status LED on GP25. The drivers and the `Hardware` are firmware/drivers';
//! this file only wires them to the chip (docs/firmware.md has the wiring table).
//!
//! Four futures share one executor: the USB device, the link (packets in, the core, frames out),
//! the watchdog tick (the core's deadline check, the LED and the RP2040's own watchdog every
//! 1 ms, independent of USB, so a host that vanished mid-write still trips it) and the encoder
//! (the PIO's states through firmware/drivers' Gray-code decoder).
//! The panic and HardFault handlers put both ESCs on the motors-off pulse before they halt.
#![no_std]
#![no_main]

use core::cell::{Cell, RefCell};
use core::sync::atomic::{AtomicU16, Ordering};
use cortex_m_rt::{ExceptionFrame, exception};
use embassy_executor::Spawner;
use embassy_futures::join::join4;
use embassy_rp::gpio::{Level, Output, Pull};
use embassy_rp::i2c::{self, I2c};
use embassy_rp::peripherals::{PIO0, USB};
use embassy_rp::pio::{self as rp_pio, FifoJoin, Pio, ShiftDirection};
use embassy_rp::pwm::{self, Pwm};
use embassy_rp::usb::{Driver, InterruptHandler};
use embassy_rp::watchdog::Watchdog;
use embassy_rp::{bind_interrupts, pac};
use embassy_time::{Duration, Instant, Ticker, with_timeout};
use embassy_usb::class::cdc_acm::{CdcAcmClass, State};
use tworotor_drivers::mpu6050::{self, Mpu6050};
use tworotor_drivers::quadrature_pio;
use tworotor_drivers::{Axes, Esc, EscConfig, LedState, Monotonic, PwmSlice, Quadrature, RigBoard};
use tworotor_firmware::{DEFAULT_MAX_WATCHDOG_MS, Link, LinkConfig};
use tworotor_wire::FirmwareName;

bind_interrupts!(struct Irqs {
    USBCTRL_IRQ => InterruptHandler<USB>;
    PIO0_IRQ_0 => rp_pio::InterruptHandler<PIO0>;
});

/// The ESCs' PWM slice (GP2 is its channel A, GP3 its channel B).
const ESC_SLICE: usize = 1;
/// The compare level of the motors-off pulse, for the panic handler (0, no pulses at all, until
/// the ESCs are set up: an ESC sees no signal as off).
static ESC_OFF_LEVEL: AtomicU16 = AtomicU16::new(0);
/// The board's settings: the ESC pulse train, the MPU-6050, how it sits on the bar.
const ESC: EscConfig = EscConfig {
    freq_hz: 400,
    min_us: 1000,
    max_us: 2000,
};
const IMU: mpu6050::Config = mpu6050::Config {
    address: mpu6050::Address::Ad0Low,
    dlpf: 3,
    gyro: mpu6050::GyroRange::Dps250,
    accel: mpu6050::AccelRange::G2,
};
const AXES: Axes = Axes {
    bar: tworotor_drivers::SignedAxis::plus(tworotor_drivers::Axis::X),
    normal: tworotor_drivers::SignedAxis::plus(tworotor_drivers::Axis::Z),
    pivot: tworotor_drivers::SignedAxis::plus(tworotor_drivers::Axis::Y),
};
/// A USB write that takes longer than this (no host reading) is dropped: the host sees a gap.
const WRITE_TIMEOUT: Duration = Duration::from_millis(20);

/// embassy-time's 1 MHz RP2040 timer: 64 bits of µs, no wrap.
struct Clock;

impl Monotonic for Clock {
    fn now_us(&mut self) -> u64 {
        Instant::now().as_micros()
    }
}

#[embassy_executor::main]
async fn main(_spawner: Spawner) {
    let p = embassy_rp::init(Default::default());

    // The ESCs first: on the off pulse before anything else runs.
    let sys_hz = embassy_rp::clocks::clk_sys_freq();
    let slice = match PwmSlice::for_rate(sys_hz, ESC.freq_hz) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut pc = pwm::Config::default();
    pc.divider = fixed::FixedU16::from_bits(slice.div16() as u16);
    pc.top = slice.top;
    pc.compare_a = 0;
    pc.compare_b = 0;
    let (right, left) = Pwm::new_output_ab(p.PWM_SLICE1, p.PIN_2, p.PIN_3, pc).split();
    let (Some(right), Some(left)) = (right, left) else {
        panic!("PWM slice 1 without both outputs");
    };
    let (right, left) = match (
        Esc::new(right, ESC, slice.ticks()),
        Esc::new(left, ESC, slice.ticks()),
    ) {
        (Ok(r), Ok(l)) => (r, l),
        (Err(e), _) | (_, Err(e)) => panic!("{e}"),
    };
    ESC_OFF_LEVEL.store(right.level(0), Ordering::SeqCst);

    let mut i2c_config = i2c::Config::default();
    i2c_config.frequency = 400_000;
    // The breakout's own pull-ups (GY-521: 2.2 kΩ) carry 400 kHz; the RP2040's ~50 kΩ do not.
    i2c_config.sda_pullup = false;
    i2c_config.scl_pullup = false;
    let bus = I2c::new_blocking(p.I2C0, p.PIN_5, p.PIN_4, i2c_config);

    // The encoder: PIO0's state machine 0 runs at 1 MHz; its sampling loop is five instructions,
    // so it samples A and B every 5 µs (200 kHz), and it pushes each new (B, A)
    // state to its 8-word RX FIFO (it stalls while the FIFO is full, and samples again once
    // drained), the first word being the state at start. The FIFO carries 8 changes over the
    // times the executor is busy (the 0.4 ms IMU burst).
    let Pio {
        mut common,
        sm0: mut enc_sm,
        ..
    } = Pio::new(p.PIO0, Irqs);
    let mut enc_a = common.make_pio_pin(p.PIN_14);
    let mut enc_b = common.make_pio_pin(p.PIN_15);
    enc_a.set_pull(Pull::Up);
    enc_b.set_pull(Pull::Up);
    enc_sm.set_pin_dirs(rp_pio::Direction::In, &[&enc_a, &enc_b]);
    // firmware/drivers' words, the ones its host tests run through a PIO interpreter.
    let mut code = arrayvec::ArrayVec::<u16, 32>::new();
    code.extend(quadrature_pio::PROGRAM);
    let program = pio::Program {
        code,
        origin: None,
        wrap: pio::Wrap {
            source: quadrature_pio::WRAP_SOURCE,
            target: quadrature_pio::WRAP_TARGET,
        },
        side_set: pio::SideSet::default(),
        version: pio::PioVersion::V0,
    };
    let loaded = common.load_program(&program);
    let mut enc_cfg = rp_pio::Config::default();
    enc_cfg.set_in_pins(&[&enc_a, &enc_b]);
    enc_cfg.fifo_join = FifoJoin::RxOnly;
    enc_cfg.shift_in.direction = ShiftDirection::Left;
    enc_cfg.clock_divider =
        embassy_rp::pio_programs::clock_divider::calculate_pio_clock_divider(1_000_000);
    enc_cfg.use_program(&loaded, &[]);
    enc_sm.set_config(&enc_cfg);
    enc_sm.set_enable(true);
    // Replaced by the PIO's first word (the state at start, count 0).
    let encoder = Cell::new(Quadrature::new(false, false));

    let board = RefCell::new(RigBoard::new(
        Mpu6050::new(bus, IMU),
        [right, left],
        &encoder,
        Clock,
        AXES,
    ));
    let link = RefCell::new(Link::new(LinkConfig {
        firmware: FirmwareName::truncated("tworotor-fw rp2040 0.1"),
        max_duty: u16::MAX,
        max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
    }));
    link.borrow_mut().power_up(&mut *board.borrow_mut());

    let mut led = Output::new(p.PIN_25, Level::Low);
    let mut watchdog = Watchdog::new(p.WATCHDOG);
    watchdog.pause_on_debug(true);
    watchdog.start(Duration::from_millis(100));

    // USB CDC-ACM (pid.codes' test VID:PID; a lab that ships boards takes its own).
    let driver = Driver::new(p.USB, Irqs);
    let mut config = embassy_usb::Config::new(0x1209, 0x0001);
    config.manufacturer = Some("tworotor");
    config.product = Some("tworotor rig (RP2040)");
    config.serial_number = Some("0001");
    config.max_power = 100;
    config.max_packet_size_0 = 64;
    let mut config_descriptor = [0; 256];
    let mut bos_descriptor = [0; 256];
    let mut msos_descriptor = [0; 0];
    let mut control_buf = [0; 64];
    let mut state = State::new();
    let mut builder = embassy_usb::Builder::new(
        driver,
        config,
        &mut config_descriptor,
        &mut bos_descriptor,
        &mut msos_descriptor,
        &mut control_buf,
    );
    let class = CdcAcmClass::new(&mut builder, &mut state, 64);
    let mut usb = builder.build();
    let (mut tx, mut rx) = class.split();

    let link_io = async {
        let mut packet = [0u8; 64];
        let mut out = [0u8; 64];
        loop {
            rx.wait_connection().await;
            loop {
                let n = match rx.read_packet(&mut packet).await {
                    Ok(n) => n,
                    Err(_) => {
                        // Unplugged or the port closed: a half frame is gone with it.
                        link.borrow_mut().drop_partial_frame();
                        break;
                    }
                };
                link.borrow_mut()
                    .on_bytes(&packet[..n], &mut *board.borrow_mut());
                loop {
                    let m = board.borrow_mut().drain_tx(&mut out);
                    if m == 0 {
                        break;
                    }
                    // A full packet ends a transfer only with a zero-length packet after it.
                    let zlp = m == out.len() && board.borrow().pending_tx() == 0;
                    let sent = with_timeout(WRITE_TIMEOUT, tx.write_packet(&out[..m])).await;
                    if !matches!(sent, Ok(Ok(()))) {
                        board.borrow_mut().clear_tx();
                        break;
                    }
                    if zlp {
                        let _ = with_timeout(WRITE_TIMEOUT, tx.write_packet(&[])).await;
                    }
                }
            }
        }
    };

    let tick = async {
        let mut ticker = Ticker::every(Duration::from_millis(1));
        loop {
            ticker.next().await;
            let mut l = link.borrow_mut();
            let mut b = board.borrow_mut();
            l.poll(&mut *b);
            let shown = LedState::of(
                l.in_session(),
                l.state(),
                l.watchdog_latched(),
                b.imu_error().is_some(),
            );
            led.set_level(if shown.lit(Instant::now().as_micros()) {
                Level::High
            } else {
                Level::Low
            });
            watchdog.feed(Duration::from_millis(100));
        }
    };

    let quadrature = async {
        // Bit 0 is A (the IN base pin), bit 1 is B.
        let ab = |v: u32| (v & 1 != 0, v & 2 != 0);
        let (a, b) = ab(enc_sm.rx().wait_pull().await);
        encoder.set(Quadrature::new(a, b));
        loop {
            let (a, b) = ab(enc_sm.rx().wait_pull().await);
            let mut q = encoder.get();
            q.update(a, b);
            encoder.set(q);
        }
    };

    join4(usb.run(), link_io, tick, quadrature).await;
}

/// Both ESCs to the motors-off pulse and halt, for good: the end of a panic and of a HardFault.
/// It writes the compare register straight (the drivers may be mid-borrow), so nothing after it
/// drives the motors again, then stops the RP2040's watchdog, which would otherwise reset the
/// board into a fresh session.
fn motors_off_and_halt() -> ! {
    let off = ESC_OFF_LEVEL.load(Ordering::SeqCst);
    pac::PWM.ch(ESC_SLICE).cc().write(|w| {
        w.set_a(off);
        w.set_b(off);
    });
    cortex_m::interrupt::disable();
    pac::WATCHDOG.ctrl().modify(|w| w.set_enable(false));
    loop {
        cortex_m::asm::nop();
    }
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    motors_off_and_halt()
}

/// A fault the core cannot recover from (a bad memory access, an undefined instruction; on
/// ARMv6-M every fault is a HardFault): the same as a panic.
#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    motors_off_and_halt()
}
