//! The MPU-6050 accelerometer and gyro over I2C (embedded-hal 1.0 `I2c`), after InvenSense's
//! register map RM-MPU-6000A-00 rev 4.2: WHO_AM_I (0x75) must read 0x68; `init` wakes the part from
//! sleep with the X-gyro PLL as its clock (PWR_MGMT_1 0x6B), sets the digital low-pass filter
//! (CONFIG 0x1A), the gyro range (GYRO_CONFIG 0x1B, FS_SEL) and the accelerometer range
//! (ACCEL_CONFIG 0x1C, AFS_SEL); `read` takes the 14 bytes ACCEL_XOUT_H 0x3B .. GYRO_ZOUT_L 0x48
//! in one burst, big-endian i16 each.

use embedded_hal::i2c::{Error as _, ErrorKind, I2c, NoAcknowledgeSource};

pub const WHO_AM_I: u8 = 0x75;
/// What WHO_AM_I reads on every MPU-6050, whatever its AD0 pin (bits 6:1 of the address).
pub const WHO_AM_I_VALUE: u8 = 0x68;
pub const PWR_MGMT_1: u8 = 0x6b;
pub const CONFIG: u8 = 0x1a;
pub const GYRO_CONFIG: u8 = 0x1b;
pub const ACCEL_CONFIG: u8 = 0x1c;
pub const ACCEL_XOUT_H: u8 = 0x3b;
/// ACCEL_XOUT_H 0x3B through GYRO_ZOUT_L 0x48: accel x y z, temperature, gyro x y z.
pub const BURST_LEN: usize = 14;
/// PWR_MGMT_1 after `init`: SLEEP (bit 6) clear, CLKSEL = 1 (PLL with the X gyro reference, the
/// clock the datasheet recommends over the internal 8 MHz oscillator).
pub const PWR_MGMT_1_RUN: u8 = 0x01;

/// The I2C address, set by the AD0 pin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Address {
    /// AD0 low: 0x68.
    Ad0Low,
    /// AD0 high: 0x69.
    Ad0High,
}

impl Address {
    pub fn bits(self) -> u8 {
        match self {
            Address::Ad0Low => 0x68,
            Address::Ad0High => 0x69,
        }
    }
}

/// Gyro full scale (GYRO_CONFIG FS_SEL, bits 4:3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GyroRange {
    Dps250,
    Dps500,
    Dps1000,
    Dps2000,
}

impl GyroRange {
    pub fn fs_sel(self) -> u8 {
        self as u8
    }

    /// Degrees per second per count: full scale / 32768 (131, 65.5, 32.8, 16.4 LSB per deg/s).
    pub fn dps_per_count(self) -> f32 {
        (250u32 << self.fs_sel()) as f32 / 32768.0
    }
}

/// Accelerometer full scale (ACCEL_CONFIG AFS_SEL, bits 4:3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelRange {
    G2,
    G4,
    G8,
    G16,
}

impl AccelRange {
    pub fn afs_sel(self) -> u8 {
        self as u8
    }

    /// Counts per g: 16384, 8192, 4096, 2048 (the calibration's `scale_x`/`scale_z`).
    pub fn counts_per_g(self) -> u16 {
        16384 >> self.afs_sel()
    }
}

/// The MPU-6050's settings (a board's config).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    pub address: Address,
    /// DLPF_CFG, 0..=6: 0 = 260 Hz accel / 256 Hz gyro bandwidth ... 6 = 5 Hz. 7 is reserved.
    pub dlpf: u8,
    pub gyro: GyroRange,
    pub accel: AccelRange,
}

impl Default for Config {
    /// 0x68, DLPF_CFG 3 (44 Hz accel / 42 Hz gyro bandwidth, 4.8 ms delay: it cuts the rotors'
    /// vibration, at 100 Hz and more, before the 41 Hz sampling folds it onto the bar's motion of
    /// a few Hz, for little phase lag in the loop), ±250 deg/s, ±2 g.
    fn default() -> Config {
        Config {
            address: Address::Ad0Low,
            dlpf: 3,
            gyro: GyroRange::Dps250,
            accel: AccelRange::G2,
        }
    }
}

/// One burst read, raw counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Reading {
    pub accel: [i16; 3],
    pub temp: i16,
    pub gyro: [i16; 3],
}

impl Reading {
    /// Decodes the 14 bytes from ACCEL_XOUT_H on (big-endian, high byte first).
    pub fn from_burst(b: &[u8; BURST_LEN]) -> Reading {
        let w = |i: usize| i16::from_be_bytes([b[2 * i], b[2 * i + 1]]);
        Reading {
            accel: [w(0), w(1), w(2)],
            temp: w(3),
            gyro: [w(4), w(5), w(6)],
        }
    }

    /// The die temperature in °C (register map §4.18: counts / 340 + 36.53).
    pub fn temp_c(&self) -> f32 {
        f32::from(self.temp) / 340.0 + 36.53
    }
}

/// What went wrong, naming the register where there is one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// Nobody acknowledged the address: no MPU-6050 at it (wiring, AD0, pull-ups, power).
    NoDevice { address: u8 },
    /// The device at the address answered but is not an MPU-6050.
    WrongWhoAmI { address: u8, got: u8 },
    /// A data byte was not acknowledged while writing this register.
    Nack { register: u8 },
    /// Another bus error (arbitration loss, overrun, ...) at this register.
    Bus { register: u8, kind: ErrorKind },
    /// DLPF_CFG outside 0..=6.
    BadDlpf(u8),
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::NoDevice { address } => {
                write!(f, "MPU-6050: no device acknowledges address {address:#04x}")
            }
            Error::WrongWhoAmI { address, got } => write!(
                f,
                "MPU-6050: WHO_AM_I at {address:#04x} reads {got:#04x}, not {WHO_AM_I_VALUE:#04x}"
            ),
            Error::Nack { register } => {
                write!(
                    f,
                    "MPU-6050: data not acknowledged at register {register:#04x}"
                )
            }
            Error::Bus { register, kind } => {
                write!(f, "MPU-6050: I2C error at register {register:#04x}: {kind}")
            }
            Error::BadDlpf(v) => write!(f, "MPU-6050: DLPF_CFG {v} is not in 0..=6"),
        }
    }
}

/// The driver over a bus.
#[derive(Debug)]
pub struct Mpu6050<I> {
    i2c: I,
    cfg: Config,
}

impl<I: I2c> Mpu6050<I> {
    pub fn new(i2c: I, cfg: Config) -> Mpu6050<I> {
        Mpu6050 { i2c, cfg }
    }

    pub fn config(&self) -> Config {
        self.cfg
    }

    /// The bus (to reach other devices on it, or a test's fake).
    pub fn bus_mut(&mut self) -> &mut I {
        &mut self.i2c
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }

    fn error(&self, register: u8, e: I::Error) -> Error {
        match e.kind() {
            ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data) => Error::Nack { register },
            ErrorKind::NoAcknowledge(_) => Error::NoDevice {
                address: self.cfg.address.bits(),
            },
            kind => Error::Bus { register, kind },
        }
    }

    fn write(&mut self, register: u8, value: u8) -> Result<(), Error> {
        let a = self.cfg.address.bits();
        self.i2c
            .write(a, &[register, value])
            .map_err(|e| self.error(register, e))
    }

    fn read_into(&mut self, register: u8, buf: &mut [u8]) -> Result<(), Error> {
        let a = self.cfg.address.bits();
        self.i2c
            .write_read(a, &[register], buf)
            .map_err(|e| self.error(register, e))
    }

    /// Checks WHO_AM_I, wakes the part and writes the filter and the ranges.
    pub fn init(&mut self) -> Result<(), Error> {
        if self.cfg.dlpf > 6 {
            return Err(Error::BadDlpf(self.cfg.dlpf));
        }
        let mut who = [0u8];
        self.read_into(WHO_AM_I, &mut who)?;
        if who[0] != WHO_AM_I_VALUE {
            return Err(Error::WrongWhoAmI {
                address: self.cfg.address.bits(),
                got: who[0],
            });
        }
        self.write(PWR_MGMT_1, PWR_MGMT_1_RUN)?;
        self.write(CONFIG, self.cfg.dlpf)?;
        self.write(GYRO_CONFIG, self.cfg.gyro.fs_sel() << 3)?;
        self.write(ACCEL_CONFIG, self.cfg.accel.afs_sel() << 3)?;
        Ok(())
    }

    /// One burst read of the accelerometer, temperature and gyro.
    pub fn read(&mut self) -> Result<Reading, Error> {
        let mut b = [0u8; BURST_LEN];
        self.read_into(ACCEL_XOUT_H, &mut b)?;
        Ok(Reading::from_burst(&b))
    }
}

#[cfg(test)]
pub(crate) mod fake {
    //! A register-file MPU-6050 on a fake I2C bus: it answers at one address, auto-increments the
    //! register pointer like the part, and logs every register write.
    extern crate std;
    use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
    use std::vec::Vec;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct FakeError(pub ErrorKind);

    impl embedded_hal::i2c::Error for FakeError {
        fn kind(&self) -> ErrorKind {
            self.0
        }
    }

    #[derive(Debug)]
    pub struct FakeMpu {
        pub address: u8,
        pub regs: [u8; 128],
        pub writes: Vec<(u8, u8)>,
        pub reads: u32,
        /// The next transaction fails with this.
        pub fail: Option<ErrorKind>,
    }

    impl FakeMpu {
        pub fn new(address: u8) -> FakeMpu {
            let mut regs = [0u8; 128];
            regs[0x75] = 0x68;
            // Power-on reset value of PWR_MGMT_1: SLEEP set.
            regs[0x6b] = 0x40;
            FakeMpu {
                address,
                regs,
                writes: Vec::new(),
                reads: 0,
                fail: None,
            }
        }
    }

    impl ErrorType for FakeMpu {
        type Error = FakeError;
    }

    impl I2c for FakeMpu {
        fn transaction(&mut self, address: u8, ops: &mut [Operation<'_>]) -> Result<(), FakeError> {
            if let Some(k) = self.fail.take() {
                return Err(FakeError(k));
            }
            if address != self.address {
                return Err(FakeError(ErrorKind::NoAcknowledge(
                    NoAcknowledgeSource::Address,
                )));
            }
            let mut ptr: Option<u8> = None;
            for op in ops {
                match op {
                    Operation::Write(bytes) => {
                        let Some((&reg, data)) = bytes.split_first() else {
                            continue;
                        };
                        let mut r = reg;
                        for &d in data {
                            self.regs[usize::from(r & 0x7f)] = d;
                            self.writes.push((r, d));
                            r = r.wrapping_add(1);
                        }
                        ptr = Some(r);
                    }
                    Operation::Read(buf) => {
                        self.reads += 1;
                        let mut r = ptr.unwrap_or(0);
                        for b in buf.iter_mut() {
                            *b = self.regs[usize::from(r & 0x7f)];
                            r = r.wrapping_add(1);
                        }
                        ptr = Some(r);
                    }
                }
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fake::FakeMpu;
    use super::*;

    #[test]
    fn init_checks_who_am_i_then_writes_the_datasheet_registers() {
        let cfg = Config {
            address: Address::Ad0High,
            dlpf: 2,
            gyro: GyroRange::Dps1000,
            accel: AccelRange::G8,
        };
        let mut m = Mpu6050::new(FakeMpu::new(0x69), cfg);
        m.init().expect("init");
        let bus = m.release();
        // Exactly these writes, in this order: wake (SLEEP cleared, CLKSEL = 1), DLPF_CFG = 2,
        // FS_SEL = 2 in bits 4:3 (0x10), AFS_SEL = 2 in bits 4:3 (0x10).
        assert_eq!(
            bus.writes,
            [(0x6b, 0x01), (0x1a, 0x02), (0x1b, 0x10), (0x1c, 0x10)]
        );
        assert_eq!(bus.regs[0x6b] & 0x40, 0, "out of sleep");
    }

    #[test]
    fn every_range_lands_in_bits_4_3() {
        let cases = [
            (GyroRange::Dps250, AccelRange::G2, 0x00, 0x00),
            (GyroRange::Dps500, AccelRange::G4, 0x08, 0x08),
            (GyroRange::Dps2000, AccelRange::G16, 0x18, 0x18),
        ];
        for (g, a, gc, ac) in cases {
            let cfg = Config {
                gyro: g,
                accel: a,
                ..Config::default()
            };
            let mut m = Mpu6050::new(FakeMpu::new(0x68), cfg);
            m.init().expect("init");
            let bus = m.release();
            assert_eq!((bus.regs[0x1b], bus.regs[0x1c]), (gc, ac), "{g:?} {a:?}");
            assert_eq!(bus.regs[0x1a], 3, "default DLPF_CFG");
        }
        // The sensitivities of the datasheet's tables 6.1 and 6.2.
        assert_eq!(AccelRange::G2.counts_per_g(), 16384);
        assert_eq!(AccelRange::G16.counts_per_g(), 2048);
        assert!((1.0 / GyroRange::Dps250.dps_per_count() - 131.072).abs() < 1e-3);
        assert!((1.0 / GyroRange::Dps2000.dps_per_count() - 16.384).abs() < 1e-3);
    }

    #[test]
    fn the_burst_decodes_big_endian_counts() {
        let mut bus = FakeMpu::new(0x68);
        // accel x = 0x1234, y = -2 (0xFFFE), z = 16384 (0x4000), temp = -521 (0xFDF7),
        // gyro x = -32768 (0x8000), y = 32767 (0x7FFF), z = 1 (0x0001).
        let bytes = [
            0x12, 0x34, 0xff, 0xfe, 0x40, 0x00, 0xfd, 0xf7, 0x80, 0x00, 0x7f, 0xff, 0x00, 0x01,
        ];
        bus.regs[0x3b..0x49].copy_from_slice(&bytes);
        let mut m = Mpu6050::new(bus, Config::default());
        m.init().expect("init");
        let r = m.read().expect("read");
        assert_eq!(r.accel, [0x1234, -2, 16384]);
        assert_eq!(r.temp, -521);
        assert_eq!(r.gyro, [-32768, 32767, 1]);
        // -521 / 340 + 36.53 = 34.9976... °C
        assert!((r.temp_c() - 34.997_647).abs() < 1e-4);
        assert_eq!(m.release().reads, 2, "WHO_AM_I, then one burst");
    }

    #[test]
    fn a_missing_or_foreign_device_is_named() {
        // Nothing at 0x68 (the part is strapped to 0x69).
        let mut m = Mpu6050::new(FakeMpu::new(0x69), Config::default());
        assert_eq!(m.init(), Err(Error::NoDevice { address: 0x68 }));
        // An MPU-6500 reads 0x70.
        let mut bus = FakeMpu::new(0x68);
        bus.regs[0x75] = 0x70;
        let mut m = Mpu6050::new(bus, Config::default());
        let e = m.init().expect_err("wrong part");
        assert_eq!(
            e,
            Error::WrongWhoAmI {
                address: 0x68,
                got: 0x70
            }
        );
        extern crate std;
        use std::string::ToString;
        assert_eq!(
            e.to_string(),
            "MPU-6050: WHO_AM_I at 0x68 reads 0x70, not 0x68"
        );
        assert!(m.release().writes.is_empty(), "nothing written to it");
    }

    #[test]
    fn bus_errors_name_the_register() {
        let mut m = Mpu6050::new(FakeMpu::new(0x68), Config::default());
        m.init().expect("init");
        let mut bus = m.release();
        bus.fail = Some(ErrorKind::ArbitrationLoss);
        let mut m = Mpu6050::new(bus, Config::default());
        assert_eq!(
            m.read(),
            Err(Error::Bus {
                register: 0x3b,
                kind: ErrorKind::ArbitrationLoss
            })
        );
        let mut bus = m.release();
        bus.fail = Some(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Data));
        let mut m = Mpu6050::new(bus, Config::default());
        assert_eq!(m.read(), Err(Error::Nack { register: 0x3b }));
        let mut m = Mpu6050::new(
            FakeMpu::new(0x68),
            Config {
                dlpf: 7,
                ..Config::default()
            },
        );
        assert_eq!(m.init(), Err(Error::BadDlpf(7)));
    }
}
