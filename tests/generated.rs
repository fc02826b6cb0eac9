//! The files generated from Rust tables, checked for freshness as `test_stubs_fresh.py` checks
//! the proto stubs: each is rendered here and compared with the committed file byte for byte.
//! `TWOROTOR_BLESS=1 cargo test --test generated` rewrites them.
//!
//! - `clients/python/tworotor_client/_names.py`: the estimator and structure names of
//!   `tworotor_core::names`, so that the Python client accepts exactly what the CLI, the Python
//!   module and the server do.
//! - `clients/python/tworotor_client/_columns.py` and `web/src/gen_columns.ts`: the telemetry
//!   CSV's columns of `tworotor_server::record::CSV_COLUMNS`, so that the client's `telemetry
//!   --out`, the console's CSV download and `log export --csv` share one header.

use std::fmt::Write as _;
use std::path::Path;
use tworotor_core::controller::Structure;
use tworotor_core::estimator::FilterKind;
use tworotor_core::names::{FILTER_NAMES, STRUCTURE_NAMES};
use tworotor_server::record::CSV_COLUMNS;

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

/// Where the column lists come from, said at the top of each generated file.
const COLUMNS_NOTE: [&str; 3] = [
    "The telemetry CSV's columns: every TelemetrySample field by its proto name, in the order",
    "`tworotor log export --csv` writes them. Generated from crates/tworotor-server/src/record.rs",
    "by tests/generated.rs (`TWOROTOR_BLESS=1 cargo test --test generated`); do not edit.",
];

fn columns_py(cols: &[&str]) -> String {
    let mut s = format!(
        "\"\"\"{}\n\"\"\"\n\nTELEMETRY_COLUMNS = (\n",
        COLUMNS_NOTE.join("\n")
    );
    for c in cols {
        let _ = writeln!(s, "    \"{c}\",");
    }
    s.push_str(")\n");
    s
}

/// A proto field name as protobuf-es names its TypeScript property: `_` dropped and the next
/// letter in upper case, digits kept (`y_a_deg` -> `yADeg`).
fn proto_camel(snake: &str) -> String {
    let mut out = String::new();
    let mut up = false;
    for c in snake.chars() {
        match c {
            '_' => up = true,
            _ if up => {
                out.extend(c.to_uppercase());
                up = false;
            }
            _ => out.push(c),
        }
    }
    out
}

fn columns_ts(cols: &[&str]) -> String {
    let mut s = String::new();
    for line in COLUMNS_NOTE {
        let _ = writeln!(s, "// {line}");
    }
    s.push_str("\nexport const TELEMETRY_COLUMNS = [\n");
    for c in cols {
        let _ = writeln!(s, "  \"{c}\",");
    }
    s.push_str(
        "] as const;\n\nexport type TelemetryColumn = (typeof TELEMETRY_COLUMNS)[number];\n\n",
    );
    s.push_str("/** Each column's field of protobuf-es's TelemetrySample (the proto name in lowerCamelCase). */\n");
    s.push_str("export const TELEMETRY_FIELDS = {\n");
    for c in cols {
        let _ = writeln!(s, "  {c}: \"{}\",", proto_camel(c));
    }
    s.push_str("} as const;\n");
    s
}

#[test]
fn telemetry_columns_are_generated_from_the_servers_table() {
    check(
        "clients/python/tworotor_client/_columns.py",
        &columns_py(&CSV_COLUMNS),
    );
    check("web/src/gen_columns.ts", &columns_ts(&CSV_COLUMNS));
}

#[test]
fn a_changed_column_changes_the_generated_files() {
    // The freshness check compares whole files: one column more, or two swapped, differs.
    let mut more = CSV_COLUMNS.to_vec();
    more.push("extra");
    assert_ne!(columns_py(&more), columns_py(&CSV_COLUMNS));
    let mut swapped = CSV_COLUMNS.to_vec();
    swapped.swap(0, 1);
    assert_ne!(columns_ts(&swapped), columns_ts(&CSV_COLUMNS));
    assert_eq!(CSV_COLUMNS[..3], ["t_s", "seq", "theta_ref_deg"]);
}

#[test]
fn field_names_follow_protobuf_es() {
    // The property names web/src/ring.ts reads from protobuf-es's TelemetrySample.
    for (snake, camel) in [
        ("t_s", "tS"),
        ("y_a_deg", "yADeg"),
        ("wall_time_unix_ns", "wallTimeUnixNs"),
        ("u_r", "uR"),
        ("late_periods", "latePeriods"),
    ] {
        assert_eq!(proto_camel(snake), camel);
    }
}
