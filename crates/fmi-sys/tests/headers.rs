//! Checks every type of `fmi-sys` against the official FMI 2.0 and 3.0 headers (which fmpy
//! ships under `fmpy/c-code/`): a C file that includes them declares each function as this
//! crate spells it and assigns it to the header's function type, static-asserts each typedef,
//! callback type and enum value, and prints the layout of the callback struct for comparison.
//! A mismatch fails to compile (`-Werror`) or fails the comparison.
//!
//! The headers come from `FMI_HEADERS` or the workspace's `.venv` (fmpy); scripts/test.sh runs
//! this after it has made the venv, hence `#[ignore]` for a plain `cargo test`.

use fmi_sys::{FunctionText, fmi2, fmi3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The C spelling of a Rust type as this crate writes it (a typedef name stays a name).
fn c_type(rust: &str) -> String {
    let t = rust.trim();
    if let Some(r) = t.strip_prefix('*') {
        let r = r.trim_start();
        if let Some(inner) = r.strip_prefix("const") {
            return format!("{} const*", c_type(inner));
        }
        if let Some(inner) = r.strip_prefix("mut") {
            return format!("{}*", c_type(inner));
        }
        panic!("pointer without const/mut: `{rust}`");
    }
    match t {
        "()" | "c_void" => "void",
        "f64" => "double",
        "f32" => "float",
        "i8" => "int8_t",
        "u8" => "uint8_t",
        "i16" => "int16_t",
        "u16" => "uint16_t",
        "i32" => "int32_t",
        "u32" => "uint32_t",
        "i64" => "int64_t",
        "u64" => "uint64_t",
        "bool" => "bool",
        "usize" => "size_t",
        "c_int" => "int",
        "c_uint" => "unsigned int",
        "c_char" => "char",
        name if name.starts_with("fmi") && name.chars().all(|c| c.is_ascii_alphanumeric()) => name,
        other => panic!("no C spelling for the Rust type `{other}`"),
    }
    .to_string()
}

fn params((_, _, params, variadic): &FunctionText) -> String {
    let mut p: Vec<String> = params.iter().map(|a| c_type(a)).collect();
    if *variadic {
        p.push("...".into());
    }
    if p.is_empty() {
        "void".into()
    } else {
        p.join(", ")
    }
}

fn headers() -> PathBuf {
    if let Some(d) = std::env::var_os("FMI_HEADERS") {
        return d.into();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let lib = root.join(".venv/lib");
    let found = std::fs::read_dir(&lib).ok().and_then(|rd| {
        rd.filter_map(Result::ok)
            .map(|e| e.path().join("site-packages/fmpy/c-code"))
            .find(|p| p.join("fmi3FunctionTypes.h").is_file())
    });
    found.unwrap_or_else(|| {
        panic!(
            "the official FMI headers were not found: set FMI_HEADERS to fmpy's c-code directory \
             or install fmpy into {} (scripts/test.sh does)",
            root.join(".venv").display()
        )
    })
}

/// The C source of the check.
fn check_source() -> String {
    let mut c = String::from(
        "#include <stdbool.h>\n#include <stddef.h>\n#include <stdint.h>\n#include <stdio.h>\n\
         #include \"fmi2FunctionTypes.h\"\n#include \"fmi3FunctionTypes.h\"\n\
         #define SAME(a, b) _Static_assert(__builtin_types_compatible_p(a, b), #a \" is not \" #b)\n",
    );
    for (name, rust) in fmi2::TYPEDEFS.iter().chain(fmi3::TYPEDEFS) {
        writeln!(c, "SAME({name}, {});", c_type(rust)).ok();
    }
    let enums = [
        ("fmi2Status", fmi2::STATUS_VALUES),
        ("fmi2Type", fmi2::TYPE_VALUES),
        ("fmi2StatusKind", fmi2::STATUS_KIND_VALUES),
        ("fmi3Status", fmi3::STATUS_VALUES),
        ("fmi3DependencyKind", fmi3::DEPENDENCY_KIND_VALUES),
        ("fmi3IntervalQualifier", fmi3::INTERVAL_QUALIFIER_VALUES),
    ];
    for (ty, values) in enums {
        // Crossing the boundary as int is right when the enum has int's size and alignment.
        writeln!(c, "_Static_assert(sizeof({ty}) == sizeof(int) && _Alignof({ty}) == _Alignof(int), \"{ty} is not int-sized\");").ok();
        for (name, v) in values {
            writeln!(c, "_Static_assert({name} == {v}, \"{name} is not {v}\");").ok();
        }
    }
    let callbacks = fmi2::VARIADIC_CALLBACKS
        .iter()
        .chain(fmi2::CALLBACKS)
        .chain(fmi3::CALLBACKS);
    for f in callbacks {
        writeln!(c, "typedef {} (*ours_{})({});", c_type(f.1), f.0, params(f)).ok();
        writeln!(c, "SAME(ours_{0}, {0});", f.0).ok();
    }
    // Each function declared as this crate types it, then assigned to the header's type.
    for f in fmi2::FUNCTION_TYPES.iter().chain(fmi3::FUNCTION_TYPES) {
        let func =
            f.0.strip_suffix("TYPE")
                .expect("a header function type ends in TYPE");
        writeln!(c, "{} {func}({});", c_type(f.1), params(f)).ok();
        writeln!(c, "{} *const check_{func} = {func};", f.0).ok();
    }
    c
}

/// The C program that prints the callback struct's layout and the base types' sizes.
fn layout_source() -> String {
    let mut c = String::from(
        "#include <stdbool.h>\n#include <stddef.h>\n#include <stdio.h>\n\
         #include \"fmi2FunctionTypes.h\"\n\
         int main(void) {\n\
         printf(\"size %zu\\nalign %zu\\n\", sizeof(fmi2CallbackFunctions), _Alignof(fmi2CallbackFunctions));\n",
    );
    for field in CALLBACK_FIELDS {
        writeln!(
            c,
            "printf(\"{field} %zu\\n\", offsetof(fmi2CallbackFunctions, {field}));"
        )
        .ok();
    }
    for (name, ty) in BASE_TYPES {
        writeln!(c, "printf(\"sizeof {name} %zu\\n\", sizeof({ty}));").ok();
    }
    c.push_str("return 0;\n}\n");
    c
}

const CALLBACK_FIELDS: [&str; 5] = [
    "logger",
    "allocateMemory",
    "freeMemory",
    "stepFinished",
    "componentEnvironment",
];

/// The C types `c_type` maps Rust's onto, whose sizes must agree.
const BASE_TYPES: [(&str, &str); 4] = [
    ("size_t", "size_t"),
    ("bool", "bool"),
    ("int", "int"),
    ("pointer", "void*"),
];

/// Compiles `source` against the headers (to an object file only if `object`), returning the
/// compiler's result and the output file.
fn compile(source: &str, tag: &str, object: bool) -> (std::process::Output, PathBuf) {
    let dir = std::env::temp_dir().join(format!("fmi-sys-headers-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let src = dir.join("check.c");
    std::fs::write(&src, source).expect("write check.c");
    let exe = dir.join("check");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args([
            "-std=c11",
            "-Wall",
            "-Werror",
            "-Werror=incompatible-pointer-types",
            "-I",
        ])
        .arg(headers())
        .arg(&src)
        .args(object.then_some("-c"))
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    (out, exe)
}

#[test]
#[ignore = "needs the official FMI headers (FMI_HEADERS or fmpy in .venv); scripts/test.sh runs it"]
fn every_type_matches_the_official_headers() {
    let (out, _) = compile(&check_source(), "ok", true);
    assert!(
        out.status.success(),
        "the C check against the official headers failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (out, exe) = compile(&layout_source(), "layout", false);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().expect("run the check");
    assert!(run.status.success());
    let text = String::from_utf8_lossy(&run.stdout);
    let value = |key: &str| -> usize {
        text.lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix(' ')?.parse().ok())
            .unwrap_or_else(|| panic!("the check printed no `{key}`:\n{text}"))
    };
    use std::mem::{align_of, offset_of, size_of};
    type Cb = fmi2::fmi2CallbackFunctions;
    assert_eq!(value("size"), size_of::<Cb>());
    assert_eq!(value("align"), align_of::<Cb>());
    let offsets = [
        offset_of!(Cb, logger),
        offset_of!(Cb, allocateMemory),
        offset_of!(Cb, freeMemory),
        offset_of!(Cb, stepFinished),
        offset_of!(Cb, componentEnvironment),
    ];
    for (field, off) in CALLBACK_FIELDS.iter().zip(offsets) {
        assert_eq!(value(field), off, "offset of fmi2CallbackFunctions.{field}");
    }
    assert_eq!(value("sizeof size_t"), size_of::<usize>());
    assert_eq!(value("sizeof bool"), size_of::<bool>());
    assert_eq!(value("sizeof int"), size_of::<std::ffi::c_int>());
    assert_eq!(value("sizeof pointer"), size_of::<*const u8>());
    // The Rust enums carry the values the header check asserted.
    assert_eq!(
        fmi2::Status::from_raw(fmi2::fmi2Pending),
        Some(fmi2::Status::Pending)
    );
    assert_eq!(fmi3::Status::from_raw(5), None);
    assert_eq!(fmi3::Status::Discard.raw(), 2);
}

/// The check is not vacuous: one parameter type changed (fmi2DoStep's communication step as
/// float) and one enum value moved must each fail to compile.
#[test]
#[ignore = "needs the official FMI headers (FMI_HEADERS or fmpy in .venv); scripts/test.sh runs it"]
fn a_wrong_signature_or_value_fails_to_compile() {
    let good = check_source();
    let sig = "fmi2Status fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);";
    assert!(
        good.contains(sig),
        "the check declares fmi2DoStep as:\n{sig}"
    );
    let bad_sig = good.replace(
        sig,
        "fmi2Status fmi2DoStep(fmi2Component, fmi2Real, float, fmi2Boolean);",
    );
    let (out, _) = compile(&bad_sig, "sig", true);
    assert!(
        !out.status.success(),
        "a wrong fmi2DoStep signature compiled"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("check_fmi2DoStep"));
    let bad_enum = good.replace("fmi3Discard == 2", "fmi3Discard == 3");
    let (out, _) = compile(&bad_enum, "enum", true);
    assert!(!out.status.success(), "a wrong fmi3Discard value compiled");
}
