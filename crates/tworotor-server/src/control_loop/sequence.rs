//! The reference the closed loop tracks: a setpoint (with its time to live) or a running step
//! sequence, whose steps are summarized (overshoot, settling, error) as each one ends.

use super::LoopSample;
use super::messages::{Cut, Progress};
use std::time::Instant;
use tworotor_core::metrics::{StepMetrics, step_metrics};

/// Steps smaller than this (deg) get no overshoot summary: a percentage of almost nothing
/// means nothing.
const MIN_STEP_DEG: f64 = 0.5;

/// A sequence in progress.
#[derive(Debug)]
pub(super) struct SequenceRun {
    steps: Vec<(f64, f64)>,
    t0: f64,
    idx: usize,
    every: u32,
    n: u32,
    from: f64,
    buf_t: Vec<f64>,
    buf_y: Vec<f64>,
    progress: tokio::sync::mpsc::UnboundedSender<Progress>,
}

/// The reference state of the closed loop.
#[derive(Debug, Default)]
pub(super) struct ReferenceState {
    pub theta_ref: f64,
    /// When a setpoint with a time to live falls back to 0.
    pub expires: Option<Instant>,
    pub run: Option<SequenceRun>,
}

/// Index of the step that rig time `rel` (since the sequence started) falls in;
/// `steps.len()` once the last hold has passed.
fn step_index(steps: &[(f64, f64)], rel: f64) -> usize {
    let mut end = 0.0;
    for (i, (_, hold)) in steps.iter().enumerate() {
        end += hold;
        if rel < end - 1e-9 {
            return i;
        }
    }
    steps.len()
}

impl SequenceRun {
    /// Tells the stream why the sequence was cut short (the stream ends with that status, not
    /// with a `done` message).
    pub fn cut(self, why: Cut) {
        let _ = self.progress.send(Progress {
            step: self.idx as u32,
            sample: LoopSample::default(),
            summary: None,
            done: false,
            cut: Some(why),
        });
    }
}

impl ReferenceState {
    /// Holds `deg` (for `ttl`, then 0).
    pub fn set(&mut self, deg: f64, ttl: Option<std::time::Duration>) {
        self.theta_ref = deg;
        self.expires = ttl.map(|d| Instant::now() + d);
    }

    /// Starts a sequence at rig time `t`, progress every `every` periods.
    pub fn start(
        &mut self,
        steps: Vec<(f64, f64)>,
        every: u32,
        t: f64,
        progress: tokio::sync::mpsc::UnboundedSender<Progress>,
    ) {
        self.expires = None;
        self.run = Some(SequenceRun {
            steps,
            t0: t,
            idx: 0,
            every: every.max(1),
            n: 0,
            from: self.theta_ref,
            buf_t: Vec::new(),
            buf_y: Vec::new(),
            progress,
        });
    }

    /// Ends a running sequence; the caller publishes the status, then tells the stream.
    pub fn end(&mut self) -> Option<SequenceRun> {
        self.run.take()
    }

    /// The reference for this period, advancing a running sequence.
    pub fn at(&mut self, t: f64) -> f64 {
        if let Some(exp) = self.expires
            && Instant::now() >= exp
        {
            self.theta_ref = 0.0;
            self.expires = None;
        }
        if let Some(s) = &self.run
            && let Some(&(v, _)) = s.steps.get(step_index(&s.steps, t - s.t0))
        {
            self.theta_ref = v;
        }
        self.theta_ref
    }

    /// Records this period's sample in a running sequence: progress every `every` periods and
    /// a summary when a step ends (`ts`: the period, for the error integral).
    pub fn bookkeeping(&mut self, sample: &LoopSample, ts: f64) {
        let Some(s) = &mut self.run else { return };
        let idx = step_index(&s.steps, sample.t - s.t0);
        if idx != s.idx {
            // The step s.idx ended: summarize it.
            let (to, _) = s.steps[s.idx];
            let m = s.buf_t.first().and_then(|&t0| {
                if (to - s.from).abs() >= MIN_STEP_DEG {
                    step_metrics(&s.buf_t, &s.buf_y, t0, f64::INFINITY, s.from, to)
                } else {
                    // A step of almost nothing: no overshoot percentage or settling time, but
                    // the error figures still hold.
                    let last = *s.buf_y.last().unwrap_or(&to);
                    Some(StepMetrics {
                        t_step: t0,
                        from: s.from,
                        to,
                        overshoot_pct: f64::NAN,
                        peak: f64::NAN,
                        rise_time: None,
                        settling_time: None,
                        steady_state_error: to - last,
                        iae: s.buf_y.iter().map(|y| (to - y).abs() * ts).sum(),
                    })
                }
            });
            let _ = s.progress.send(Progress {
                step: s.idx as u32,
                sample: *sample,
                summary: m,
                done: idx >= s.steps.len(),
                cut: None,
            });
            s.from = to;
            s.buf_t.clear();
            s.buf_y.clear();
            s.idx = idx;
            if idx >= s.steps.len() {
                self.run = None;
                return;
            }
        }
        s.buf_t.push(sample.t);
        s.buf_y.push(sample.theta);
        s.n += 1;
        if s.n % s.every == 0 {
            let _ = s.progress.send(Progress {
                step: s.idx as u32,
                sample: *sample,
                summary: None,
                done: false,
                cut: None,
            });
        }
    }
}
