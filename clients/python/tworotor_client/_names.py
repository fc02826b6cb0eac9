"""The names of the estimators and the controller structures, as the server, the `tworotor`
command line and the `tworotor` Python module read them.

Generated from crates/tworotor-core/src/names.rs by tests/generated.rs
(`TWOROTOR_BLESS=1 cargo test --test generated`); do not edit.
"""

#: Every filter name (as `normalize` reads it) -> the kind's long name.
FILTER_NAMES = {
    "cf": "complementary",
    "complementary": "complementary",
    "kf": "kalman",
    "kalman": "kalman",
    "ikf": "indirect-kalman",
    "indirect-kalman": "indirect-kalman",
    "indirect": "indirect-kalman",
    "bkf": "bias-kalman",
    "bias-kalman": "bias-kalman",
    "bias": "bias-kalman",
}

#: Each kind's long name -> its short name.
FILTER_SHORT = {
    "complementary": "cf",
    "kalman": "kf",
    "indirect-kalman": "ikf",
    "bias-kalman": "bkf",
}

#: Every structure name -> the structure's name (one spelling each).
STRUCTURE_NAMES = {
    "pi-d": "pi-d",
    "i-pd": "i-pd",
}


def normalize(name: str) -> str:
    """How a typed name is read: trimmed, in lower case, with `_` as `-`."""
    return name.strip().lower().replace("_", "-")
