//! A standstill calibration run by the loop (`Session.Calibrate`): raw frames collected through
//! [`Standstill`], the same collector `tworotor calibrate` uses, then the fit written to the rig.

use super::Loop;
use super::messages::{Calibrated, LoopError, Reply};
use tworotor_rig::calib::Standstill;

/// A calibration in progress and where its result goes.
#[derive(Debug)]
pub(super) struct CalRun {
    pub run: Standstill,
    pub reply: Reply<Calibrated>,
}

impl Loop {
    /// Collects this period's raw frame for a running calibration, and finishes it.
    pub(super) fn calibration_step(&mut self, read_ok: bool) {
        let Some(c) = self.calibrating.as_mut() else {
            return;
        };
        if !read_ok {
            if let Some(c) = self.calibrating.take() {
                self.reply(
                    c.reply,
                    Err(LoopError::Unavailable(format!(
                        "calibration aborted: the rig link failed after {} frames",
                        c.run.len()
                    ))),
                );
            }
            return;
        }
        if !c.run.push(self.rig.diagnostics().raw) {
            return;
        }
        let Some(c) = self.calibrating.take() else {
            return;
        };
        let res = match self.rig.calibration() {
            None => Err(LoopError::Failed("the rig lost its calibration".into())),
            Some(old) => match c.run.finish(&old) {
                Err(e) => Err(LoopError::Failed(format!("calibration failed: {e}"))),
                Ok(new) => self
                    .rig
                    .set_calibration(new)
                    .map(|()| Calibrated {
                        frames: c.run.len() as u32,
                        old,
                        new,
                    })
                    .map_err(|e| LoopError::Unavailable(e.to_string())),
            },
        };
        self.reply(c.reply, res);
    }
}
