//! Server reflection as its clients meet it, in both protocol versions: each lists every
//! service (ours, health, and both reflection protocols), and the standard files are served
//! under their canonical names, so they cannot clash in a client's descriptor pool with the real
//! `grpc/health/v1/health.proto`. (grpcurl and grpcio's reflection client, which speak v1alpha,
//! are run against the server in clients/python/tests.)

use crate::support::*;
use prost::Message;
use std::collections::BTreeSet;
use std::time::Duration;
use tonic::transport::Channel;

/// Every service the server routes.
const SERVICES: [&str; 9] = [
    "grpc.health.v1.Health",
    "grpc.reflection.v1.ServerReflection",
    "grpc.reflection.v1alpha.ServerReflection",
    "tworotor.v1.Attitude",
    "tworotor.v1.Controller",
    "tworotor.v1.Estimator",
    "tworotor.v1.Motors",
    "tworotor.v1.Session",
    "tworotor.v1.Telemetry",
];

/// What one reflection version answers: the services it lists, the name of the file that
/// declares `grpc.health.v1.Health`, and whether the file `name` is found. Written once for
/// both versions (their generated types are distinct but alike).
macro_rules! ask {
    ($v:ident, $ch:expr, $name:expr) => {{
        use tonic_reflection::pb::$v::ServerReflectionRequest;
        use tonic_reflection::pb::$v::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::$v::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::$v::server_reflection_response::MessageResponse;
        let req = |m| ServerReflectionRequest {
            host: String::new(),
            message_request: Some(m),
        };
        let reqs = vec![
            req(MessageRequest::ListServices(String::new())),
            req(MessageRequest::FileContainingSymbol(
                "grpc.health.v1.Health".into(),
            )),
            req(MessageRequest::FileByFilename($name.to_string())),
        ];
        let mut c = ServerReflectionClient::new($ch);
        let mut s = within(
            Duration::from_secs(3),
            "reflection",
            c.server_reflection_info(tokio_stream::iter(reqs)),
        )
        .await
        .expect("reflection call")
        .into_inner();
        let mut listed = BTreeSet::new();
        let mut health_file = String::new();
        let mut found = None;
        for k in 0..3 {
            let r = within(Duration::from_secs(3), "reflection answer", s.message()).await;
            // tonic-reflection ends the stream NOT_FOUND for an unknown file.
            let r = match r {
                Err(e) if k == 2 && e.code() == tonic::Code::NotFound => {
                    found = Some(false);
                    break;
                }
                r => r.expect("an answer").expect("not the end"),
            };
            match (k, r.message_response.expect("a response")) {
                (0, MessageResponse::ListServicesResponse(l)) => {
                    listed = l.service.into_iter().map(|s| s.name).collect();
                }
                (1, MessageResponse::FileDescriptorResponse(f)) => {
                    let fd = prost_types::FileDescriptorProto::decode(
                        f.file_descriptor_proto[0].as_slice(),
                    )
                    .expect("a file descriptor");
                    health_file = fd.name().to_string();
                }
                (2, MessageResponse::FileDescriptorResponse(_)) => found = Some(true),
                (k, other) => panic!("answer {k}: {other:?}"),
            }
        }
        (listed, health_file, found.expect("the file answer"))
    }};
}

async fn check_both(ch: Channel) {
    let want: BTreeSet<String> = SERVICES.iter().map(|s| s.to_string()).collect();
    for file in ["grpc/health/v1/health.proto", "health.proto"] {
        let canonical = !file.starts_with("health");
        let v1 = ask!(v1, ch.clone(), file);
        let v1alpha = ask!(v1alpha, ch.clone(), file);
        for (version, (listed, health_file, found)) in [("v1", v1), ("v1alpha", v1alpha)] {
            assert_eq!(listed, want, "{version} lists every service");
            assert_eq!(health_file, "grpc/health/v1/health.proto", "{version}");
            assert_eq!(found, canonical, "{version}: file {file}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn both_reflection_versions_list_every_service_and_canonical_file_names() {
    let _serial = shared().await;
    let srv = Srv::start(opts(10.0)).await;
    check_both(srv.ch.clone()).await;
    srv.stop().await;
}
