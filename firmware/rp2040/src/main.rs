//! The Raspberry Pi Pico board (RP2040, embassy-rp): the firmware core's link over USB CDC-ACM,
//! the two ESCs on PWM slice 1 (GP2 right, GP3 left; 400 Hz, 1000-2000 µs), the MPU-6050 on I2C0
//! (GP4 SDA, GP5 SCL, 400 kHz), the pivot encoder on GP14 (A) and GP15 (B) through a PIO state
//! machine that queues every change of the two channels, and the status LED on GP25. The drivers and the `Hardware` are firmware/drivers';
//! this file only wires them to the chip (docs/firmware.md has the wiring table).
//!
//! `main` sets the peripherals up and spawns one task per concern on one executor: the USB device,
//! the link (packets in, the core, frames out), the 1 ms tick (the core's deadline check, the LED,
//! the counters a debug probe reads and the RP2040's own watchdog, independent of USB, so a host
//! that vanished mid-write still trips it) and the encoder (the PIO's states through
//! firmware/drivers' Gray-code decoder).
//! firmware/rp2040/sim runs this image in an emulator of the chip (docs/firmware.md).
//! The panic and HardFault handlers put both ESCs on the motors-off pulse before they halt.
#![no_std]
#![no_main]

use core::cell::{Cell, RefCell};
use core::sync::atomic::{AtomicU16, Ordering};
use cortex_m_rt::{ExceptionFrame, exception};
use embassy_executor::{SpawnError, SpawnToken, Spawner};
use embassy_rp::Peri;
use embassy_rp::gpio::{Level, Output, Pull};
use embassy_rp::i2c::{self, I2c};
use embassy_rp::peripherals::{
    I2C0, PIN_2, PIN_3, PIN_4, PIN_5, PIN_14, PIN_15, PIO0, PWM_SLICE1, USB,
};
use embassy_rp::pio::{self as rp_pio, FifoJoin, Pio, ShiftDirection};
use embassy_rp::pwm::{self, Pwm, PwmOutput};
use embassy_rp::usb::{Driver, InterruptHandler};
use embassy_rp::watchdog::Watchdog;
use embassy_rp::{bind_interrupts, pac};
use embassy_time::{Duration, Instant, Ticker, with_timeout};
use embassy_usb::UsbDevice;
use embassy_usb::class::cdc_acm::{self, CdcAcmClass, State};
use static_cell::StaticCell;
use tworotor_drivers::mpu6050::{self, Mpu6050};
use tworotor_drivers::quadrature_pio;
use tworotor_drivers::{
    Axes, EncoderCounter, Esc, EscConfig, LedState, Monotonic, PwmSlice, Quadrature, RigBoard,
};
use tworotor_firmware::{DEFAULT_MAX_WATCHDOG_MS, Link, LinkConfig};
use tworotor_wire::FirmwareName;

mod stats;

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

/// The rig's hardware as the core sees it, on this board's peripherals.
type Board = RigBoard<
    I2c<'static, I2C0, i2c::Blocking>,
    PwmOutput<'static>,
    &'static Cell<Quadrature>,
    Clock,
>;
type UsbDriver = Driver<'static, USB>;

/// The firmware's name and version, announced in its Hello (the crate's version).
const FIRMWARE: &str = concat!("tworotor-fw rp2040 ", env!("CARGO_PKG_VERSION"));

/// What the tasks share: `main` puts them here, once, before it spawns the tasks.
static ENCODER: StaticCell<Cell<Quadrature>> = StaticCell::new();
static BOARD: StaticCell<RefCell<Board>> = StaticCell::new();
static LINK: StaticCell<RefCell<Link>> = StaticCell::new();

/// Set up, then one task per concern: the USB device, the link, the 1 ms tick, the encoder.
#[embassy_executor::main]
async fn main(spawner: Spawner) {
    let p = embassy_rp::init(Default::default());
    // The ESCs first: on the off pulse before anything else runs.
    let escs = escs(p.PWM_SLICE1, p.PIN_2, p.PIN_3);
    let bus = imu_bus(p.I2C0, p.PIN_5, p.PIN_4);
    let enc_sm = encoder_sm(p.PIO0, p.PIN_14, p.PIN_15);
    // Replaced by the PIO's first word (the state at start, count 0).
    let encoder: &'static Cell<Quadrature> = ENCODER.init(Cell::new(Quadrature::new(false, false)));
    let board: &'static RefCell<Board> = BOARD.init(RefCell::new(RigBoard::new(
        Mpu6050::new(bus, IMU),
        escs,
        encoder,
        Clock,
        AXES,
    )));
    let link: &'static RefCell<Link> = LINK.init(RefCell::new(Link::new(LinkConfig {
        firmware: FirmwareName::truncated(FIRMWARE),
        max_duty: u16::MAX,
        max_watchdog_ms: DEFAULT_MAX_WATCHDOG_MS,
    })));
    link.borrow_mut().power_up(&mut *board.borrow_mut());

    let led = Output::new(p.PIN_25, Level::Low);
    let mut watchdog = Watchdog::new(p.WATCHDOG);
    watchdog.pause_on_debug(true);
    watchdog.start(Duration::from_millis(100));
    let (usb, tx, rx) = usb_cdc(p.USB);

    spawn(&spawner, usb_task(usb));
    spawn(&spawner, link_task(rx, tx, link, board));
    spawn(&spawner, tick_task(link, board, led, watchdog));
    spawn(&spawner, encoder_task(enc_sm, encoder));
}


/// A task that cannot be spawned (its pool is taken) is a bug at boot: the panic handler stops.
fn spawn<S>(spawner: &Spawner, token: Result<SpawnToken<S>, SpawnError>) {
    match token {
        Ok(t) => spawner.spawn(t),
        Err(e) => panic!("{e}"),
    }
}

/// The two ESCs on PWM slice 1 (right on channel A, left on B), at their off pulse.
fn escs(
    slice1: Peri<'static, PWM_SLICE1>,
    right: Peri<'static, PIN_2>,
    left: Peri<'static, PIN_3>,
) -> [Esc<PwmOutput<'static>>; 2] {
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
    let (right, left) = Pwm::new_output_ab(slice1, right, left, pc).split();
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
    [right, left]
}

/// I2C0 at 400 kHz for the MPU-6050.
fn imu_bus(
    i2c0: Peri<'static, I2C0>,
    scl: Peri<'static, PIN_5>,
    sda: Peri<'static, PIN_4>,
) -> I2c<'static, I2C0, i2c::Blocking> {
    let mut config = i2c::Config::default();
    config.frequency = 400_000;
    // The breakout's own pull-ups (GY-521: 2.2 kΩ) carry 400 kHz; the RP2040's ~50 kΩ do not.
    config.sda_pullup = false;
    config.scl_pullup = false;
    I2c::new_blocking(i2c0, scl, sda, config)
}

/// The encoder's state machine: PIO0's state machine 0 runs at 1 MHz; its sampling loop is five
/// instructions, so it samples A and B every 5 µs (200 kHz), and it pushes each new (B, A)
/// state to its 8-word RX FIFO (it stalls while the FIFO is full, and samples again once
/// drained), the first word being the state at start. The FIFO carries 8 changes over the
/// times the executor is busy (the 0.4 ms IMU burst).
fn encoder_sm(
    pio0: Peri<'static, PIO0>,
    a: Peri<'static, PIN_14>,
    b: Peri<'static, PIN_15>,
) -> rp_pio::StateMachine<'static, PIO0, 0> {
    let Pio {
        mut common,
        sm0: mut sm,
        ..
    } = Pio::new(pio0, Irqs);
    let mut enc_a = common.make_pio_pin(a);
    let mut enc_b = common.make_pio_pin(b);
    enc_a.set_pull(Pull::Up);
    enc_b.set_pull(Pull::Up);
    sm.set_pin_dirs(rp_pio::Direction::In, &[&enc_a, &enc_b]);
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
    let mut cfg = rp_pio::Config::default();
    cfg.set_in_pins(&[&enc_a, &enc_b]);
    cfg.fifo_join = FifoJoin::RxOnly;
    cfg.shift_in.direction = ShiftDirection::Left;
    cfg.clock_divider =
        embassy_rp::pio_programs::clock_divider::calculate_pio_clock_divider(1_000_000);
    cfg.use_program(&loaded, &[]);
    sm.set_config(&cfg);
    sm.set_enable(true);
    // `common` goes here; the state machine, which the encoder task keeps, keeps the PIO's pins.
    sm
}

/// USB CDC-ACM (pid.codes' test VID:PID; a lab that ships boards takes its own).
fn usb_cdc(
    usb: Peri<'static, USB>,
) -> (
    UsbDevice<'static, UsbDriver>,
    cdc_acm::Sender<'static, UsbDriver>,
    cdc_acm::Receiver<'static, UsbDriver>,
) {
    static BUFFERS: StaticCell<UsbBuffers> = StaticCell::new();
    static STATE: StaticCell<State<'static>> = StaticCell::new();
    let bufs = BUFFERS.init(UsbBuffers {
        config_descriptor: [0; 256],
        bos_descriptor: [0; 256],
        msos_descriptor: [0; 0],
        control: [0; 64],
    });
    let driver = Driver::new(usb, Irqs);
    let mut config = embassy_usb::Config::new(0x1209, 0x0001);
    config.manufacturer = Some("tworotor");
    config.product = Some("tworotor rig (RP2040)");
    config.serial_number = Some("0001");
    config.max_power = 100;
    config.max_packet_size_0 = 64;
    let mut builder = embassy_usb::Builder::new(
        driver,
        config,
        &mut bufs.config_descriptor,
        &mut bufs.bos_descriptor,
        &mut bufs.msos_descriptor,
        &mut bufs.control,
    );
    let class = CdcAcmClass::new(&mut builder, STATE.init(State::new()), 64);
    let (tx, rx) = class.split();
    (builder.build(), tx, rx)
}

/// The USB device's descriptor and control buffers, which live as long as the device.
struct UsbBuffers {
    config_descriptor: [u8; 256],
    bos_descriptor: [u8; 256],
    msos_descriptor: [u8; 0],
    control: [u8; 64],
}

#[embassy_executor::task]
async fn usb_task(mut usb: UsbDevice<'static, UsbDriver>) {
    usb.run().await
}

/// The link: USB packets into the core, the core's frames out, one packet at a time.
#[embassy_executor::task]
async fn link_task(
    mut rx: cdc_acm::Receiver<'static, UsbDriver>,
    mut tx: cdc_acm::Sender<'static, UsbDriver>,
    link: &'static RefCell<Link>,
    board: &'static RefCell<Board>,
) {
    let mut packet = [0u8; 64];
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
            send_pending(&mut tx, board).await;
        }
    }
}

/// Writes what the core queued, in packets; a write that takes longer than `WRITE_TIMEOUT` (no
/// host reading) drops the rest: the host sees a gap.
async fn send_pending(tx: &mut cdc_acm::Sender<'static, UsbDriver>, board: &RefCell<Board>) {
    let mut out = [0u8; 64];
    loop {
        let m = board.borrow_mut().drain_tx(&mut out);
        if m == 0 {
            return;
        }
        // A full packet ends a transfer only with a zero-length packet after it.
        let zlp = m == out.len() && board.borrow().pending_tx() == 0;
        let sent = with_timeout(WRITE_TIMEOUT, tx.write_packet(&out[..m])).await;
        if !matches!(sent, Ok(Ok(()))) {
            board.borrow_mut().clear_tx();
            return;
        }
        if zlp {
            let _ = with_timeout(WRITE_TIMEOUT, tx.write_packet(&[])).await;
        }
    }
}

/// Every 1 ms, independent of USB (so a host that vanished mid-write still trips it): the core's
/// deadline check, the LED, the counters a debug probe reads (`stats`), and the RP2040's own
/// watchdog.
#[embassy_executor::task]
async fn tick_task(
    link: &'static RefCell<Link>,
    board: &'static RefCell<Board>,
    mut led: Output<'static>,
    mut watchdog: Watchdog,
) {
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
        stats::publish(&l.counters(), &b.counters(), b.encoder().errors());
        watchdog.feed(Duration::from_millis(100));
    }
}

/// The PIO's encoder states through firmware/drivers' Gray-code decoder.
#[embassy_executor::task]
async fn encoder_task(
    mut sm: rp_pio::StateMachine<'static, PIO0, 0>,
    encoder: &'static Cell<Quadrature>,
) {
    // Bit 0 is A (the IN base pin), bit 1 is B.
    let ab = |v: u32| (v & 1 != 0, v & 2 != 0);
    let (a, b) = ab(sm.rx().wait_pull().await);
    encoder.set(Quadrature::new(a, b));
    loop {
        let (a, b) = ab(sm.rx().wait_pull().await);
        let mut q = encoder.get();
        q.update(a, b);
        encoder.set(q);
    }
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
