//! `tworotor identify`: the motor model's a and b fitted to a thrust test.

use super::CliError;
use super::common::print_json;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use tworotor_core::ident::{self, Fit, IdentConfig, Method};

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Thrust-test CSV: t_s,pwm_r,pwm_l,theta_deg,y_g_dps, optionally thrust_r,thrust_l (a load
    /// cell; then the fit uses the thrust instead of the angle).
    #[arg(long, required_unless_present = "log", conflicts_with = "log")]
    input: Option<PathBuf>,
    /// Bar moment of inertia J (kg m^2); default Table 2's.
    #[arg(long = "j")]
    j: Option<f64>,
    /// Rotor-to-pivot distance l (m); default Table 2's.
    #[arg(long = "l")]
    l: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    logs: super::identify_logs::LogArgs,
}

pub fn run(a: &IdentifyArgs) -> Result<(), CliError> {
    let Some(input) = &a.input else {
        return super::identify_logs::run(&a.logs, a.json);
    };
    let d = IdentConfig::default();
    let cfg = IdentConfig {
        j: a.j.unwrap_or(d.j),
        l: a.l.unwrap_or(d.l),
    };
    // Named as the options before the file is read, so the message does not blame the file.
    tworotor_core::positive("--j", cfg.j)?;
    tworotor_core::positive("--l", cfg.l)?;
    let log = tworotor_io::thrust::read_thrust_test(input)?;
    let f = ident::identify(&log.record, &cfg).map_err(|e| {
        let at = e
            .row()
            .and_then(|r| log.lines.get(r))
            .map_or(String::new(), |l| format!(":{l}"));
        CliError::Identify(format!("{}{at}: {e}", input.display()))
    })?;
    if a.json {
        print_json(&json!({
            "input": input.display().to_string(),
            "method": f.method, "a": f.a, "b": f.b, "se_a": f.se_a, "se_b": f.se_b,
            "time_constant_s": f.time_constant, "pole_rad_s": f.pole,
            "residual": { "rms": f.rms, "max": f.max_abs, "unit": f.residual_unit },
            "r2": f.r2, "n": f.n, "residuals": f.residuals, "ts": f.ts, "j": f.j, "l": f.l,
            "initial": f.initial.map(|v| json!({
                "theta_deg": v[0], "omega_dps": v[1], "thrust_difference": v[2],
            })),
            "gyro": f.gyro.map(|g| json!({ "bias_dps": g.bias, "rms_dps": g.rms })),
        }));
    } else {
        print_text(input, &f);
    }
    Ok(())
}

fn print_text(input: &std::path::Path, f: &Fit) {
    let how = match f.method {
        Method::Angle => "fit to the encoder angle",
        Method::Thrust => "fit to the measured thrust",
    };
    say!(
        "{}: {} samples at Ts = {:.6} s, {how} (J = {}, l = {})",
        input.display(),
        f.n,
        f.ts,
        f.j,
        f.l
    );
    say!("a              {:.6} +- {:.2e}", f.a, f.se_a);
    say!("b              {:.6} +- {:.2e}", f.b, f.se_b);
    say!(
        "J/a            {:.6} s (motor pole a/J = {:.4} rad/s)",
        f.time_constant,
        f.pole
    );
    say!(
        "residual       rms {:.4e}, max {:.4e} {}",
        f.rms,
        f.max_abs,
        f.residual_unit
    );
    say!("R^2            {:.8}", f.r2);
    if let Some(g) = f.gyro {
        say!(
            "gyro check     bias {:+.4} deg/s, rms about the fitted rate {:.4} deg/s",
            g.bias,
            g.rms
        );
    }
}
