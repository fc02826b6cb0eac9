//! TwoRotorController and TwoRotorPlant as FMI 2.0 and FMI 3.0 co-simulation FMUs.
//!
//! `vars` is the one variable table (and the modelDescription.xml it generates), `model` runs
//! the core, `instance` is the version-independent state machine, and `fmi2`/`fmi3` are the
//! thin, panic-safe C boundaries, compiled one at a time (feature `fmi2` or `fmi3`) so that each
//! binary exports exactly one standard's functions.

#[cfg(all(feature = "fmi2", feature = "fmi3"))]
compile_error!(
    "enable one of the features fmi2 and fmi3 per build: each binary exports one standard"
);

#[cfg(any(feature = "fmi2", feature = "fmi3"))]
pub(crate) mod cabi;
#[cfg(feature = "fmi2")]
pub mod fmi2;
#[cfg(feature = "fmi3")]
pub mod fmi3;
pub mod instance;
pub mod model;
pub mod vars;
