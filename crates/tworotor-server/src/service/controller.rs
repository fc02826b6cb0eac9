//! `tworotor.v1.Controller`: the PI-D / I-PD gains, and their CRA design (Sec. 3 of the paper).

use crate::api::Api;
use crate::control_loop::Cmd;
use crate::convert::{self, finite};
use crate::error::ServerError;
use crate::pb;
use tonic::{Request, Response, Status};
use tworotor_core::controller::Structure;
use tworotor_core::cra::{self, Mode};
use tworotor_core::metrics::StepMetrics;
use tworotor_core::model_design;
use tworotor_core::rig_model::RigModel;

#[tonic::async_trait]
impl pb::controller_server::Controller for Api {
    async fn set_gains(&self, req: Request<pb::Gains>) -> Result<Response<pb::Gains>, Status> {
        self.holder(&req)?;
        let base = self.inner.shared.status().controller.unwrap_or_default();
        let c = convert::gains_core(req.get_ref(), base)?;
        let c = self.ask(|r| Cmd::SetController(c, r)).await?;
        Ok(Response::new(convert::gains_pb(&c)))
    }

    async fn get_gains(&self, _req: Request<pb::Empty>) -> Result<Response<pb::Gains>, Status> {
        Ok(Response::new(convert::gains_pb(
            &self.inner.shared.status().controller.unwrap_or_default(),
        )))
    }

    async fn design_gains(
        &self,
        req: Request<pb::DesignRequest>,
    ) -> Result<Response<pb::DesignReply>, Status> {
        if req.get_ref().apply {
            self.holder(&req)?;
        }
        let r = req.into_inner();
        let alpha1 = finite("alpha1", r.alpha1)?;
        let mode = match r.tau {
            Some(t) => Mode::Tau(finite("tau", t)?),
            None => Mode::Ratios,
        };
        let model: Option<RigModel> = match &r.model_toml {
            Some(text) => Some(
                tworotor_io::rig_model::parse(text, std::path::Path::new("model_toml"))
                    .map_err(|e| ServerError::InvalidArgument(e.to_string()))?,
            ),
            None => self.inner.opts.model.clone(),
        };
        let source = model
            .as_ref()
            .map_or_else(|| "Table 2".to_string(), |m| m.source.clone());
        // The design samples a predicted step response: CPU work that must not hold up the
        // async workers (an EmergencyStop must get through), and one at a time.
        let _permit = self.inner.design.try_acquire().map_err(|_| {
            ServerError::Unavailable("another gain design is running; try again".into())
        })?;
        let structure = if r.structure == 0 {
            Structure::PiD
        } else {
            convert::structure_core(r.structure, "structure")?
        };
        // Without a model, Table 2's parameters exactly as they always were.
        let md = tokio::task::spawn_blocking(move || match model {
            Some(m) => model_design::design(&m, alpha1, mode),
            None => cra::design(&tworotor_core::plant::RigParams::default(), alpha1, mode).map(
                |design| model_design::ModelDesign {
                    design,
                    nonlinear: Vec::new(),
                },
            ),
        })
        .await
        .map_err(|_| ServerError::Unavailable("the gain design failed".into()))?
        .map_err(|e| ServerError::InvalidArgument(e.to_string()))?;
        let shift = md
            .nonlinear
            .iter()
            .find(|s| s.structure == structure.name())
            .copied();
        let a = &md.design.analysis;
        let mut c = self.inner.shared.status().controller.unwrap_or_default();
        c.gains = a.gains;
        c.structure = structure;
        let mut applied = false;
        if r.apply {
            self.ask(|rp| Cmd::SetController(c, rp)).await?;
            applied = true;
        }
        let os = |m: &Option<StepMetrics>| m.map_or(f64::NAN, |m| m.overshoot_pct);
        let st = |m: &Option<StepMetrics>| m.and_then(|m| m.settling_time).unwrap_or(-1.0);
        Ok(Response::new(pb::DesignReply {
            gains: Some(convert::gains_pb(&c)),
            tau: a.tau,
            alphas: a.alphas.clone(),
            stable: a.stable,
            overshoot_pi_d_pct: os(&a.pi_d),
            overshoot_i_pd_pct: os(&a.i_pd),
            settling_pi_d_s: st(&a.pi_d),
            settling_i_pd_s: st(&a.i_pd),
            poles_re: a.poles.iter().map(|p| p[0]).collect(),
            poles_im: a.poles.iter().map(|p| p[1]).collect(),
            applied,
            model_source: source,
            overshoot_model_pct: shift.map_or(f64::NAN, |s| s.model_pct),
            overshoot_linear_pct: shift.map_or(f64::NAN, |s| s.linear_pct),
        }))
    }
}
