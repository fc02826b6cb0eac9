//! A flight predicted in closed loop: the flight's own reference flown on a rig model with the
//! controller it was flown with, and the step metrics of the prediction beside the measured
//! ones. This is what a lab asks of an identified model before the next flight.

use super::control::LawConfig;
use super::controller::{ControllerConfig, Gains, Limits, Structure};
use super::flight::Flight;
use super::metrics::StepMetrics;
use super::rig_model::RigModel;
use super::scenario::Scenario;
use super::sensors::SensorParams;
use super::sim::{Sample, SimConfig, scenario_metrics, simulate};
use super::{ConfigError, TS_PAPER};

/// The flight's reference as a scenario starting at t = 0 (the flight's first row).
pub fn scenario_of(f: &Flight) -> Scenario {
    let t0 = f.t.first().copied().unwrap_or(0.0);
    let mut steps: Vec<(f64, f64)> = Vec::new();
    for (t, r) in f.t.iter().zip(&f.theta_ref) {
        if steps.last().is_none_or(|s| s.1 != *r) {
            steps.push((t - t0, *r));
        }
    }
    if steps.is_empty() {
        steps.push((0.0, 0.0));
    }
    Scenario::Steps(steps)
}

/// The closed-loop run of `f`'s reference on `model` with gains `g` in `structure` (the
/// paper's complementary filter, noise-free sensors with the model's gyro bias), as long as
/// the flight, at its period.
pub fn fly(
    model: &RigModel,
    f: &Flight,
    g: Gains,
    structure: Structure,
) -> Result<Vec<Sample>, ConfigError> {
    let ts = if f.len() >= 2 {
        (f.t[f.len() - 1] - f.t[0]) / (f.len() - 1) as f64
    } else {
        TS_PAPER
    };
    model.check_period(ts)?;
    let cfg = noise_free(model, g, structure, ts, scenario_of(f), f.len() as f64 * ts);
    simulate(&cfg)
}

/// A run of `model` flown by gains `g` in `structure` at period `ts` over `scenario` for
/// `duration` s, with noise-free sensors (the encoder still quantizes, the gyro keeps the
/// model's bias) and the model's operating point: what a prediction and a design's check fly.
pub fn noise_free(
    model: &RigModel,
    g: Gains,
    structure: Structure,
    ts: f64,
    scenario: Scenario,
    duration: f64,
) -> SimConfig {
    SimConfig {
        rig: model.rig_params(),
        sensors: model.sensor_params(SensorParams {
            noise: false,
            ..SensorParams::default()
        }),
        law: LawConfig {
            controller: ControllerConfig {
                gains: g,
                structure,
                limits: Limits {
                    u_nom: model.u_nom,
                    ..Limits::default()
                },
            },
            ts,
            ..Default::default()
        },
        scenario,
        duration: Some(duration),
        seed: 1,
    }
}

/// The measured step metrics of a flight (its encoder angle against its reference).
pub fn measured_steps(f: &Flight) -> Vec<StepMetrics> {
    let t0 = f.t.first().copied().unwrap_or(0.0);
    let s: Vec<Sample> =
        f.t.iter()
            .zip(&f.theta)
            .map(|(t, th)| Sample {
                t: t - t0,
                theta: *th,
                ..Default::default()
            })
            .collect();
    scenario_metrics(&scenario_of(f), &s)
}

/// The step metrics of a predicted run of `f`.
pub fn predicted_steps(f: &Flight, run: &[Sample]) -> Vec<StepMetrics> {
    scenario_metrics(&scenario_of(f), run)
}

/// RMS of the predicted minus the measured encoder angle (deg).
pub fn rms_against(f: &Flight, run: &[Sample]) -> f64 {
    let n = f.len().min(run.len());
    if n == 0 {
        return f64::NAN;
    }
    let ss: f64 = (0..n).map(|k| (run[k].theta - f.theta[k]).powi(2)).sum();
    (ss / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flight_of_a_model_is_predicted_by_that_model() {
        let m = RigModel {
            viscous: 0.3,
            ..RigModel::default()
        };
        let fake = Flight {
            t: (0..800).map(|k| 3.0 + k as f64 * TS_PAPER).collect(),
            theta_ref: (0..800).map(|k| if k < 100 { 0.0 } else { 10.0 }).collect(),
            ..Default::default()
        };
        let run = fly(&m, &fake, Gains::PAPER_HARDWARE, Structure::PiD).expect("fly");
        let f = Flight {
            theta: run.iter().map(|s| s.theta).collect(),
            ..fake
        };
        assert_eq!(rms_against(&f, &run), 0.0);
        let (a, b) = (measured_steps(&f), predicted_steps(&f, &run));
        assert_eq!(a.len(), 1);
        assert!((a[0].t_step - 100.0 * TS_PAPER).abs() < 1e-9);
        assert_eq!(a[0].overshoot_pct, b[0].overshoot_pct);
    }
}
