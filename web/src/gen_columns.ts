// The telemetry CSV's columns: every TelemetrySample field by its proto name, in the order
// `tworotor log export --csv` writes them. Generated from crates/tworotor-server/src/record.rs
// by tests/generated.rs (`TWOROTOR_BLESS=1 cargo test --test generated`); do not edit.

export const TELEMETRY_COLUMNS = [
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
] as const;

export type TelemetryColumn = (typeof TELEMETRY_COLUMNS)[number];

/** Each column's field of protobuf-es's TelemetrySample (the proto name in lowerCamelCase). */
export const TELEMETRY_FIELDS = {
  t_s: "tS",
  seq: "seq",
  theta_ref_deg: "thetaRefDeg",
  theta_deg: "thetaDeg",
  theta_hat_deg: "thetaHatDeg",
  y_a_deg: "yADeg",
  y_g_dps: "yGDps",
  u: "u",
  u_r: "uR",
  u_l: "uL",
  filter: "filter",
  safety: "safety",
  bias_hat_dps: "biasHatDps",
  loop_work_us: "loopWorkUs",
  loop_late_us: "loopLateUs",
  dropped: "dropped",
  wall_time_unix_ns: "wallTimeUnixNs",
  rig_healthy: "rigHealthy",
  link_rtt_us: "linkRttUs",
  late_periods: "latePeriods",
} as const;
