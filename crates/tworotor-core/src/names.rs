//! The names users type for the estimators and the controller structures, in every language:
//! one table each and one reading rule. The Python client's `tworotor_client/_names.py` is
//! generated from these tables (`tests/generated.rs` regenerates it and fails when the
//! committed file differs), so the CLI, the Python module, the server and the client accept
//! the same names.

use super::controller::Structure;
use super::estimator::FilterKind;

/// Every filter name, each kind's short name first, then its long name (the proto's enum
/// name, read by [`normalize`]), then any others.
pub const FILTER_NAMES: [(&str, FilterKind); 10] = [
    ("cf", FilterKind::Cf),
    ("complementary", FilterKind::Cf),
    ("kf", FilterKind::Kf),
    ("kalman", FilterKind::Kf),
    ("ikf", FilterKind::Ikf),
    ("indirect-kalman", FilterKind::Ikf),
    ("indirect", FilterKind::Ikf),
    ("bkf", FilterKind::Bkf),
    ("bias-kalman", FilterKind::Bkf),
    ("bias", FilterKind::Bkf),
];

/// Every structure name: one spelling each (the proto's `PI_D` and `I_PD` read as these).
pub const STRUCTURE_NAMES: [(&str, Structure); 2] =
    [("pi-d", Structure::PiD), ("i-pd", Structure::IPd)];

/// How a typed name is read: trimmed, in lower case, with `_` as `-`.
pub fn normalize(s: &str) -> String {
    s.trim().to_ascii_lowercase().replace('_', "-")
}

/// The entry of `table` that `s` names.
pub fn lookup<T: Copy>(table: &[(&str, T)], s: &str) -> Option<T> {
    let n = normalize(s);
    table.iter().find(|(k, _)| *k == n).map(|(_, v)| *v)
}

/// Every name of `v` in `table`, in the table's order (for a filter kind: its short name, its
/// long name, then the others).
pub fn names_of<T: Copy + PartialEq>(table: &[(&'static str, T)], v: T) -> Vec<&'static str> {
    table
        .iter()
        .filter(|(_, x)| *x == v)
        .map(|(k, _)| *k)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_in_any_case_and_with_underscores() {
        for (s, want) in [
            ("cf", FilterKind::Cf),
            ("COMPLEMENTARY", FilterKind::Cf),
            ("Indirect_Kalman", FilterKind::Ikf),
            ("indirect-kalman", FilterKind::Ikf),
            (" bias_kalman ", FilterKind::Bkf),
            ("KALMAN", FilterKind::Kf),
        ] {
            assert_eq!(lookup(&FILTER_NAMES, s), Some(want), "{s}");
        }
        assert_eq!(lookup(&STRUCTURE_NAMES, "PI_D"), Some(Structure::PiD));
        assert_eq!(lookup(&STRUCTURE_NAMES, "i_pd"), Some(Structure::IPd));
        // One spelling per structure: the old aliases are not names.
        for s in ["pid", "fig4", "ipd", "p-id", ""] {
            assert_eq!(lookup(&STRUCTURE_NAMES, s), None, "{s}");
        }
        assert_eq!(lookup(&FILTER_NAMES, "ekf"), None);
    }

    #[test]
    fn every_kind_has_a_short_and_a_long_name_first() {
        for k in FilterKind::ALL {
            let n = names_of(&FILTER_NAMES, k);
            assert_eq!(n[0], k.name());
            assert_eq!(n[1], k.long_name());
        }
        for s in [Structure::PiD, Structure::IPd] {
            assert_eq!(names_of(&STRUCTURE_NAMES, s), [s.name()]);
        }
    }
}
