//! The FMI 2.0 and FMI 3.0 C binding layer: the standard's scalar types, status and kind enums,
//! callback and function-pointer types, written once for the FMU exports (`tworotor-fmu`) and
//! the importer (`tworotor::fmi`).
//!
//! Architecture Invariant: every item has the name it has in the official headers
//! (`fmi2FunctionTypes.h`, `fmi2TypesPlatform.h`, `fmi3FunctionTypes.h`,
//! `fmi3PlatformTypes.h`), and `tests/headers.rs` compiles a C file against those headers that
//! checks every type, function type, enum value and struct layout given here (a mismatch fails
//! to compile or fails the test). Enums cross the C boundary as their `c_int` typedef (a value
//! outside the enum is then not undefined behaviour) and are read with `from_raw`.
#![no_std]
#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals)]

#[macro_use]
mod macros;
pub mod fmi2;
pub mod fmi3;

/// A C function type as Rust source text: (header name, return type, parameter types, variadic).
/// `tests/headers.rs` turns it into C and checks it against the header's type of that name.
pub type FunctionText = (&'static str, &'static str, &'static [&'static str], bool);
