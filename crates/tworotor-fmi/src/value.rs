//! Variable values of every FMI 2.0 / 3.0 type (except Clock) as the master moves them: read
//! from an output, parsed from `--set` or a scenario cell, written to a CSV cell.

use super::VarType;

/// One value; integers are widened (FMI 3 UInt64 keeps its own variant so that it stays exact).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Float64, Float32 (widened exactly).
    F64(f64),
    /// Int8 .. Int64, FMI 2 Integer and Enumeration, FMI 3 Enumeration.
    I64(i64),
    /// UInt8 .. UInt64.
    U64(u64),
    Bool(bool),
    Str(String),
    Bin(Vec<u8>),
}

impl VarType {
    /// The standard's name of the type (FMI 2: Real, Integer, ...; FMI 3: Float64, Int32, ...).
    pub fn fmi_name(self, v: super::Version) -> &'static str {
        use super::Version::{V2, V3};
        match (self, v) {
            (VarType::Real, V2) => "Real",
            (VarType::Real, V3) => "Float64",
            (VarType::Integer, V2) => "Integer",
            (VarType::Integer, V3) => "Int32",
            (VarType::Float32, _) => "Float32",
            (VarType::Int8, _) => "Int8",
            (VarType::UInt8, _) => "UInt8",
            (VarType::Int16, _) => "Int16",
            (VarType::UInt16, _) => "UInt16",
            (VarType::UInt32, _) => "UInt32",
            (VarType::Int64, _) => "Int64",
            (VarType::UInt64, _) => "UInt64",
            (VarType::Boolean, _) => "Boolean",
            (VarType::String, _) => "String",
            (VarType::Binary, _) => "Binary",
            (VarType::Enumeration, _) => "Enumeration",
            (VarType::Clock, _) => "Clock",
            (VarType::Other, _) => "an unsupported type",
        }
    }

    /// The integer range of an integer type (Enumeration: FMI 3's Int64; FMI 2's is Integer).
    fn int_range(self) -> Option<(i128, i128)> {
        Some(match self {
            VarType::Int8 => (i8::MIN.into(), i8::MAX.into()),
            VarType::UInt8 => (0, u8::MAX.into()),
            VarType::Int16 => (i16::MIN.into(), i16::MAX.into()),
            VarType::UInt16 => (0, u16::MAX.into()),
            VarType::Integer => (i32::MIN.into(), i32::MAX.into()),
            VarType::UInt32 => (0, u32::MAX.into()),
            VarType::Int64 | VarType::Enumeration => (i64::MIN.into(), i64::MAX.into()),
            VarType::UInt64 => (0, u64::MAX.into()),
            _ => return None,
        })
    }
}

fn int_value(ty: VarType, v: i128) -> Result<Value, String> {
    let (lo, hi) = ty.int_range().ok_or("not an integer type")?;
    if v < lo || v > hi {
        return Err(format!("{v} is out of range [{lo}, {hi}]"));
    }
    Ok(if ty == VarType::UInt64 {
        Value::U64(v as u64)
    } else {
        Value::I64(v as i64)
    })
}

impl Value {
    /// Parses text as a value of type `ty`: a number, true/false/1/0 for Boolean, the text
    /// itself for String, hex digits for Binary.
    pub fn parse(ty: VarType, text: &str) -> Result<Value, String> {
        let t = text.trim();
        match ty {
            VarType::Real | VarType::Float32 => t
                .parse::<f64>()
                .map(Value::F64)
                .map_err(|_| format!("'{t}' is not a number")),
            VarType::Boolean => match t {
                "true" | "1" => Ok(Value::Bool(true)),
                "false" | "0" => Ok(Value::Bool(false)),
                _ => Err(format!("'{t}' is not true, false, 1 or 0")),
            },
            VarType::String => Ok(Value::Str(text.to_string())),
            VarType::Binary => {
                if t.len() % 2 != 0 {
                    return Err(format!("'{t}' is not hex bytes (odd length)"));
                }
                (0..t.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(t.get(i..i + 2).unwrap_or("?"), 16))
                    .collect::<Result<Vec<u8>, _>>()
                    .map(Value::Bin)
                    .map_err(|_| format!("'{t}' is not hex bytes"))
            }
            _ if ty.int_range().is_some() => {
                let v: i128 = match t.parse::<i128>() {
                    Ok(v) => v,
                    // 3.0 from a numeric table is the integer 3.
                    Err(_) => match t.parse::<f64>() {
                        Ok(f) if f.is_finite() && f.fract() == 0.0 && f.abs() < 1.8e19 => f as i128,
                        _ => return Err(format!("'{t}' is not an integer")),
                    },
                };
                int_value(ty, v)
            }
            _ => Err("Clocks are out of scope for this master".into()),
        }
    }

    /// A number (a scenario or connection value) as type `ty`.
    pub fn from_f64(ty: VarType, v: f64) -> Result<Value, String> {
        match ty {
            VarType::Real | VarType::Float32 => Ok(Value::F64(v)),
            VarType::Boolean => Ok(Value::Bool(v != 0.0)),
            VarType::String => Ok(Value::Str(zmij::Buffer::new().format(v).to_string())),
            _ if ty.int_range().is_some() => {
                if v.is_finite() && v.fract() == 0.0 && v.abs() < 1.8e19 {
                    int_value(ty, v as i128)
                } else {
                    Err(format!("{v} is not an integer"))
                }
            }
            _ => Err(format!("a number cannot be a {ty:?}")),
        }
    }

    /// This value as type `ty` (for a connection between variables of different types).
    pub fn to_type(&self, ty: VarType) -> Result<Value, String> {
        match self {
            Value::F64(v) => Value::from_f64(ty, *v),
            Value::Bool(b) if ty == VarType::Boolean => Ok(Value::Bool(*b)),
            Value::Str(s) if ty == VarType::String => Ok(Value::Str(s.clone())),
            Value::Bin(b) if ty == VarType::Binary => Ok(Value::Bin(b.clone())),
            other => Value::parse(ty, &other.to_text()),
        }
    }

    /// Checks that a value of type `ty` fits what the FMI `version`'s call takes: FMI 2's
    /// Integer and Enumeration are a C int (i32); a finite Float32 must not round to an
    /// infinity.
    pub fn fits(&self, ty: VarType, version: super::Version) -> Result<(), String> {
        match (self, ty, version) {
            (Value::I64(i), VarType::Integer | VarType::Enumeration, super::Version::V2)
                if i32::try_from(*i).is_err() =>
            {
                Err(format!(
                    "{i} is out of range [{}, {}] (an FMI 2 {} is a C int)",
                    i32::MIN,
                    i32::MAX,
                    ty.fmi_name(version)
                ))
            }
            (Value::F64(x), VarType::Float32, _) if x.is_finite() && (*x as f32).is_infinite() => {
                Err(format!(
                    "{x:e} is out of the Float32 range [{:e}, {:e}]",
                    f32::MIN,
                    f32::MAX
                ))
            }
            _ => Ok(()),
        }
    }

    /// The CSV cell: shortest round-trip numbers, 1/0 for Boolean, the String itself, Binary
    /// as lower-case hex.
    pub fn to_text(&self) -> String {
        match self {
            Value::F64(v) => zmij::Buffer::new().format(*v).to_string(),
            Value::I64(v) => v.to_string(),
            Value::U64(v) => v.to_string(),
            Value::Bool(b) => if *b { "1" } else { "0" }.to_string(),
            Value::Str(s) => s.clone(),
            Value::Bin(b) => b.iter().map(|x| format!("{x:02x}")).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_by_type_and_refuse_what_does_not_fit() {
        let ok = |ty, t: &str| Value::parse(ty, t).expect(t);
        assert_eq!(ok(VarType::Int8, "-128"), Value::I64(-128));
        assert_eq!(
            ok(VarType::UInt64, "18446744073709551615"),
            Value::U64(u64::MAX)
        );
        assert_eq!(ok(VarType::Integer, "3.0"), Value::I64(3));
        assert_eq!(ok(VarType::Boolean, "true"), Value::Bool(true));
        assert_eq!(
            ok(VarType::Binary, "00ff7A"),
            Value::Bin(vec![0, 255, 0x7a])
        );
        assert_eq!(ok(VarType::String, "a, b"), Value::Str("a, b".into()));
        for (ty, t) in [
            (VarType::Int8, "128"),
            (VarType::UInt8, "-1"),
            (VarType::Integer, "2.5"),
            (VarType::Boolean, "yes"),
            (VarType::Binary, "abc"),
            (VarType::Real, "x"),
            (VarType::Clock, "1"),
        ] {
            assert!(Value::parse(ty, t).is_err(), "{ty:?} {t}");
        }
        assert_eq!(Value::Bin(vec![1, 0xab]).to_text(), "01ab");
        assert_eq!(Value::F64(0.1).to_text(), "0.1");
        assert_eq!(
            Value::from_f64(VarType::UInt16, 65535.0),
            Ok(Value::I64(65535))
        );
        assert!(Value::from_f64(VarType::UInt16, 65536.0).is_err());
    }

    #[test]
    fn fmi2_enumerations_are_c_ints_and_float32_stays_in_its_range() {
        use crate::Version::{V2, V3};
        let e = Value::parse(VarType::Enumeration, "4294967298").expect("an Int64");
        let msg = e
            .fits(VarType::Enumeration, V2)
            .expect_err("wraps to 2 as a C int");
        assert!(msg.contains("[-2147483648, 2147483647]"), "{msg}");
        assert_eq!(e.fits(VarType::Enumeration, V3), Ok(()));
        assert!(
            Value::I64(i32::MAX.into())
                .fits(VarType::Integer, V2)
                .is_ok()
        );
        assert!(
            Value::I64(i64::from(i32::MIN) - 1)
                .fits(VarType::Integer, V2)
                .is_err()
        );
        let big = Value::parse(VarType::Float32, "1e300").expect("a number");
        let msg = big.fits(VarType::Float32, V3).expect_err("would be inf");
        assert!(
            msg.starts_with("1e300 is out of the Float32 range"),
            "{msg}"
        );
        // f32::MAX itself (and 3.4028235e38, which rounds to it), infinities and NaN are
        // Float32 values.
        for x in [
            f64::from(f32::MAX),
            3.4028235e38,
            f64::INFINITY,
            f64::NAN,
            0.2,
        ] {
            assert!(Value::F64(x).fits(VarType::Float32, V3).is_ok(), "{x}");
        }
    }
}
