//! `tworotor.v1.Estimator`: the attitude filter's kind and parameters.

use crate::api::Api;
use crate::control_loop::Cmd;
use crate::convert;
use crate::pb;
use tonic::{Request, Response, Status};
use tworotor_core::estimator::{FilterConfig, FilterKind};

#[tonic::async_trait]
impl pb::estimator_server::Estimator for Api {
    async fn set_filter(
        &self,
        req: Request<pb::FilterConfig>,
    ) -> Result<Response<pb::FilterConfig>, Status> {
        self.holder(&req)?;
        let c = convert::filter_core(req.get_ref())?;
        let c = self.ask(|r| Cmd::SetFilter(c, r)).await?;
        Ok(Response::new(convert::filter_pb(&c)))
    }

    async fn get_filter(
        &self,
        _req: Request<pb::Empty>,
    ) -> Result<Response<pb::FilterConfig>, Status> {
        let c = self
            .inner
            .shared
            .status()
            .filter
            .unwrap_or(FilterConfig::default_for(FilterKind::Cf));
        Ok(Response::new(convert::filter_pb(&c)))
    }
}
