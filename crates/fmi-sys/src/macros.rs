//! The macros that define each C type once and keep its Rust source text for the header check.

/// `c_types! { name = rust type; ... }`: the scalar and pointer typedefs, and `TYPEDEFS`,
/// their (name, Rust type text) list.
macro_rules! c_types {
    ($( $(#[$m:meta])* $name:ident = $t:ty; )*) => {
        $( $(#[$m])* pub type $name = $t; )*
        /// Each typedef as (name, Rust type text), for the header check.
        pub const TYPEDEFS: &[(&str, &str)] = &[$((stringify!($name), stringify!($t))),*];
    };
}

/// `c_enum! { Rust name(typedef) { Variant = header constant = value, ... } }`: a C enum as a
/// Rust enum with `from_raw`/`raw`, its typedef for the C boundary, one constant per value,
/// and `<NAME>_VALUES` (header constant, value) for the header check.
macro_rules! c_enum {
    ($(#[$m:meta])* $rust:ident($c:ident), $list:ident { $( $(#[$vm:meta])* $v:ident = $cname:ident = $n:literal ),* $(,)? }) => {
        /// The C enum as it crosses the boundary (its values are the constants below).
        pub type $c = core::ffi::c_int;
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(i32)]
        pub enum $rust { $( $(#[$vm])* $v = $n ),* }
        impl $rust {
            /// The value a C function returned, or None for one outside the enum.
            pub const fn from_raw(raw: $c) -> Option<Self> {
                match raw { $( $n => Some(Self::$v), )* _ => None }
            }
            /// The C value.
            pub const fn raw(self) -> $c {
                self as $c
            }
            /// The header's name of the value (e.g. `fmi2OK`).
            pub const fn c_name(self) -> &'static str {
                match self { $( Self::$v => stringify!($cname), )* }
            }
        }
        $( pub const $cname: $c = $rust::$v as $c; )*
        /// (header constant, value) of each member, for the header check.
        pub const $list: &[(&str, i32)] = &[$((stringify!($cname), $n)),*];
    };
}

/// `c_functions! { NameTYPE = fn(params) -> ret; ... }`: the header's function types as
/// `unsafe extern "C" fn` pointers, and `FUNCTION_TYPES`, their Rust source text.
macro_rules! c_functions {
    ($list:ident; $( $(#[$m:meta])* $name:ident = fn($($arg:ty),* $(,)?) $(-> $ret:ty)?; )*) => {
        $( $(#[$m])* pub type $name = unsafe extern "C" fn($($arg),*) $(-> $ret)?; )*
        /// Each function type as Rust source text, for the header check.
        pub const $list: &[$crate::FunctionText] = &[$(
            (stringify!($name), c_functions!(@ret $($ret)?), &[$(stringify!($arg)),*], false)
        ),*];
    };
    (@ret) => { "()" };
    (@ret $r:ty) => { stringify!($r) };
}

/// `c_callbacks! { name = fn(params) -> ret; ... }`: the header's callback pointer types (NULL
/// allowed, hence `Option`), and their Rust source text; `c_callbacks!(LIST, variadic; ...)`
/// for C-variadic ones (`...` after the listed parameters).
macro_rules! c_callbacks {
    ($list:ident; $( $(#[$m:meta])* $name:ident = fn($($arg:ty),* $(,)?) $(-> $ret:ty)?; )*) => {
        $( $(#[$m])* pub type $name = Option<unsafe extern "C" fn($($arg),*) $(-> $ret)?>; )*
        /// Each callback type as Rust source text, for the header check.
        pub const $list: &[$crate::FunctionText] = &[$(
            (stringify!($name), c_functions!(@ret $($ret)?), &[$(stringify!($arg)),*], false)
        ),*];
    };
    ($list:ident, variadic; $( $(#[$m:meta])* $name:ident = fn($($arg:ty),* $(,)?) $(-> $ret:ty)?; )*) => {
        $( $(#[$m])* pub type $name = Option<unsafe extern "C" fn($($arg),*, ...) $(-> $ret)?>; )*
        /// Each C-variadic callback type as Rust source text, for the header check.
        pub const $list: &[$crate::FunctionText] = &[$(
            (stringify!($name), c_functions!(@ret $($ret)?), &[$(stringify!($arg)),*], true)
        ),*];
    };
}
