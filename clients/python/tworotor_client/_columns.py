"""The telemetry CSV's columns: every TelemetrySample field by its proto name, in the order
`tworotor log export --csv` writes them. Generated from crates/tworotor-server/src/record.rs
by tests/generated.rs (`TWOROTOR_BLESS=1 cargo test --test generated`); do not edit.
"""

TELEMETRY_COLUMNS = (
    "t_s",
    "seq",
    "theta_ref_deg",
    "theta_deg",
    "theta_hat_deg",
    "y_a_deg",
    "y_g_dps",
    "u",
    "u_r",
    "u_l",
    "filter",
    "safety",
    "bias_hat_dps",
    "loop_work_us",
    "loop_late_us",
    "dropped",
    "wall_time_unix_ns",
    "rig_healthy",
    "link_rtt_us",
    "late_periods",
)
