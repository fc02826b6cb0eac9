//! The files generated from Rust tables, checked for freshness as `test_stubs_fresh.py` checks
//! the proto stubs: each is rendered here and compared with the committed file byte for byte.
//! `TWOROTOR_BLESS=1 cargo test --test generated` rewrites them.
//!
//! - `clients/python/tworotor_client/_names.py`: the estimator and structure names of
//!   `tworotor_core::names`, so that the Python client accepts exactly what the CLI, the Python
//!   module and the server do.

use std::fmt::Write as _;
use std::path::Path;
use tworotor_core::controller::Structure;
use tworotor_core::estimator::FilterKind;
use tworotor_core::names::{FILTER_NAMES, STRUCTURE_NAMES};

/// Compares `text` with the committed file at `rel` (from the repository root), or writes it
/// when blessing.
fn check(rel: &str, text: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    if std::env::var_os("TWOROTOR_BLESS").is_some() {
        std::fs::write(&path, text).expect("write the generated file");
        return;
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == text,
        "{rel} is stale: regenerate it with `TWOROTOR_BLESS=1 cargo test --test generated`\n--- want ---\n{text}"
    );
}

fn names_py() -> String {
    let mut s = String::from(
        "\"\"\"The names of the estimators and the controller structures, as the server, the `tworotor`\n\
         command line and the `tworotor` Python module read them.\n\n\
         Generated from crates/tworotor-core/src/names.rs by tests/generated.rs\n\
         (`TWOROTOR_BLESS=1 cargo test --test generated`); do not edit.\n\"\"\"\n\n",
    );
    s.push_str("#: Every filter name (as `normalize` reads it) -> the kind's long name.\nFILTER_NAMES = {\n");
    for (n, k) in FILTER_NAMES {
        let _ = writeln!(s, "    \"{n}\": \"{}\",", k.long_name());
    }
    s.push_str("}\n\n#: Each kind's long name -> its short name.\nFILTER_SHORT = {\n");
    for k in FilterKind::ALL {
        let _ = writeln!(s, "    \"{}\": \"{}\",", k.long_name(), k.name());
    }
    s.push_str("}\n\n#: Every structure name -> the structure's name (one spelling each).\nSTRUCTURE_NAMES = {\n");
    for (n, v) in STRUCTURE_NAMES {
        let _ = writeln!(s, "    \"{n}\": \"{}\",", v.name());
    }
    s.push_str(
        "}\n\n\ndef normalize(name: str) -> str:\n    \
         \"\"\"How a typed name is read: trimmed, in lower case, with `_` as `-`.\"\"\"\n    \
         return name.strip().lower().replace(\"_\", \"-\")\n",
    );
    s
}

#[test]
fn python_names_are_generated_from_the_core_tables() {
    check("clients/python/tworotor_client/_names.py", &names_py());
}

#[test]
fn the_tables_name_every_kind_and_structure() {
    for k in FilterKind::ALL {
        assert!(FILTER_NAMES.iter().any(|(n, x)| *x == k && *n == k.name()));
    }
    for st in [Structure::PiD, Structure::IPd] {
        assert!(
            STRUCTURE_NAMES
                .iter()
                .any(|(n, x)| *x == st && *n == st.name())
        );
    }
}
