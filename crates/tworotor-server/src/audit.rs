//! The audit trail: one [`AuditRecord`] for every call that changes something (and every refusal of
//! one) and for every failed authentication, with wall time, user, role, peer, method, the
//! request's fields and the result. Each goes to stderr as one structured `tracing` line (target
//! `tworotor::audit`) and, with `--record`, to the MCAP recording's `/audit` channel as JSON
//! (which `tworotor log export --audit` writes out as JSON Lines).

use super::pb;
use prost::Message;
use serde_json::{Value, json};
use std::sync::mpsc;

/// The MCAP channel of the audit trail.
pub const TOPIC: &str = "/audit";

/// The JSON Schema of a [`AuditRecord`] (the MCAP channel's schema; Foxglove shows the fields).
pub const JSON_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "tworotor.AuditRecord",
  "type": "object",
  "properties": {
    "wall_time_unix_ns": {"type": "integer", "description": "when the call was answered (ns since the Unix epoch)"},
    "user": {"type": "string", "description": "the authenticated user; empty when authentication failed or is off"},
    "role": {"type": "string", "description": "observer, operator or admin; empty when authentication failed"},
    "credential": {"type": "string", "description": "token, certificate or none"},
    "peer": {"type": "string", "description": "the caller's address"},
    "method": {"type": "string", "description": "the gRPC method, e.g. /tworotor.v1.Session/Arm"},
    "request": {"type": "object", "description": "the request's fields (lease ids shortened; enums as their numbers)"},
    "result": {"type": "string", "description": "the gRPC status code: OK, PERMISSION_DENIED, UNAUTHENTICATED, ..."},
    "message": {"type": "string", "description": "the status message of a refusal"}
  },
  "required": ["wall_time_unix_ns", "user", "role", "credential", "peer", "method", "request", "result", "message"]
}"#;

/// One audited call.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AuditRecord {
    pub wall_time_unix_ns: u64,
    pub user: String,
    pub role: String,
    pub credential: String,
    pub peer: String,
    pub method: String,
    pub request: Value,
    pub result: String,
    pub message: String,
}

/// Where records go: stderr, and the recorder when the server records.
#[derive(Debug, Clone, Default)]
pub struct Audit {
    recorder: Option<mpsc::Sender<AuditRecord>>,
}

impl Audit {
    pub fn new(recorder: Option<mpsc::Sender<AuditRecord>>) -> Audit {
        Audit { recorder }
    }

    /// Writes a record (never blocks on the recording: its channel is unbounded).
    pub fn write(&self, r: AuditRecord) {
        tracing::info!(
            target: "tworotor::audit",
            user = ?r.user,
            role = %r.role,
            credential = %r.credential,
            peer = %r.peer,
            method = %r.method,
            request = %r.request,
            result = %r.result,
            // (`message` is tracing's own field: the event's text.)
            detail = ?r.message,
            "audit"
        );
        if let Some(tx) = &self.recorder {
            let _ = tx.send(r);
        }
    }
}

/// A gRPC status code's canonical name.
pub fn code_name(c: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match c {
        Ok => "OK",
        Cancelled => "CANCELLED",
        Unknown => "UNKNOWN",
        InvalidArgument => "INVALID_ARGUMENT",
        DeadlineExceeded => "DEADLINE_EXCEEDED",
        NotFound => "NOT_FOUND",
        AlreadyExists => "ALREADY_EXISTS",
        PermissionDenied => "PERMISSION_DENIED",
        ResourceExhausted => "RESOURCE_EXHAUSTED",
        FailedPrecondition => "FAILED_PRECONDITION",
        Aborted => "ABORTED",
        OutOfRange => "OUT_OF_RANGE",
        Unimplemented => "UNIMPLEMENTED",
        Internal => "INTERNAL",
        Unavailable => "UNAVAILABLE",
        DataLoss => "DATA_LOSS",
        Unauthenticated => "UNAUTHENTICATED",
    }
}

fn decode<M: Message + Default + serde::Serialize>(b: &[u8]) -> Value {
    match M::decode(b) {
        Ok(m) => serde_json::to_value(&m).unwrap_or(Value::Null),
        Err(e) => json!({ "undecodable": e.to_string() }),
    }
}

/// A lease id shortened to its first 6 characters: enough to tell leases apart in the trail,
/// not enough to use one.
fn shorten_lease(v: &mut Value) {
    if let Some(Value::String(s)) = v.get_mut("lease_id")
        && s.len() > 6
    {
        s.truncate(6);
        s.push('…');
    }
}

/// The fields of an audited method's request message (its protobuf bytes), as JSON.
pub fn request_fields(path: &str, msg: &[u8]) -> Value {
    let mut v = match path {
        "/tworotor.v1.Session/AcquireControl" => decode::<pb::AcquireControlRequest>(msg),
        "/tworotor.v1.Session/ReleaseControl" => decode::<pb::ReleaseControlRequest>(msg),
        "/tworotor.v1.Session/EmergencyStop" => decode::<pb::EmergencyStopRequest>(msg),
        "/tworotor.v1.Session/Calibrate" => decode::<pb::CalibrateRequest>(msg),
        "/tworotor.v1.Attitude/SetSetpoint" => decode::<pb::SetpointRequest>(msg),
        "/tworotor.v1.Attitude/RunSequence" => decode::<pb::SequenceRequest>(msg),
        "/tworotor.v1.Estimator/SetFilter" => decode::<pb::FilterConfig>(msg),
        "/tworotor.v1.Controller/SetGains" => decode::<pb::Gains>(msg),
        "/tworotor.v1.Controller/DesignGains" => decode::<pb::DesignRequest>(msg),
        "/tworotor.v1.Motors/SetMotorPwm" => decode::<pb::MotorPwmRequest>(msg),
        "/tworotor.v1.Motors/RunThrustTest" => decode::<pb::ThrustTestRequest>(msg),
        // Arm, Disarm, ClearEmergencyStop, CancelSequence, Enter/ExitTestMode: Empty.
        _ => decode::<pb::Empty>(msg),
    };
    shorten_lease(&mut v);
    v
}

/// The request message inside a gRPC-framed body (one uncompressed frame; `None` otherwise).
pub fn unframe(body: &[u8]) -> Option<&[u8]> {
    let (head, rest) = body.split_at_checked(5)?;
    if head[0] != 0 {
        return None;
    }
    let len = u32::from_be_bytes([head[1], head[2], head[3], head[4]]) as usize;
    rest.get(..len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::roles::{PROTO_METHODS, RULES};

    /// Every audited method's request decodes to an object with its fields: a method added to
    /// the protos and the rule table without a decoder here would decode as Empty (no fields).
    #[test]
    fn every_audited_request_decodes_with_its_fields() {
        let sample: &[(&str, Vec<u8>)] = &[
            (
                "/tworotor.v1.Attitude/SetSetpoint",
                pb::SetpointRequest {
                    theta_ref_deg: 12.5,
                    ttl_ms: 700,
                }
                .encode_to_vec(),
            ),
            (
                "/tworotor.v1.Session/AcquireControl",
                pb::AcquireControlRequest {
                    client_name: "web".into(),
                    takeover: true,
                }
                .encode_to_vec(),
            ),
            (
                "/tworotor.v1.Session/ReleaseControl",
                pb::ReleaseControlRequest {
                    lease_id: "0123456789abcdef".into(),
                }
                .encode_to_vec(),
            ),
        ];
        let v = request_fields(sample[0].0, &sample[0].1);
        assert_eq!(v["theta_ref_deg"], 12.5);
        assert_eq!(v["ttl_ms"], 700);
        let v = request_fields(sample[1].0, &sample[1].1);
        assert_eq!(v["client_name"], "web");
        assert_eq!(v["takeover"], true);
        let v = request_fields(sample[2].0, &sample[2].1);
        assert_eq!(v["lease_id"], "012345…");
        let bad = request_fields("/tworotor.v1.Attitude/SetSetpoint", &[0xff, 0xff]);
        assert!(bad.get("undecodable").is_some(), "{bad}");
        // Requests that carry fields have a decoder: their empty message decodes to an object
        // with every field (prost fills defaults), which Empty would not.
        for r in RULES.iter().filter(|r| r.audited) {
            let m = PROTO_METHODS
                .iter()
                .find(|m| m.path == r.path)
                .expect("ours");
            let v = request_fields(m.path, &[]);
            assert!(v.is_object(), "{}: {v}", m.path);
        }
        let with_fields = [
            "/tworotor.v1.Session/EmergencyStop",
            "/tworotor.v1.Session/Calibrate",
            "/tworotor.v1.Attitude/RunSequence",
            "/tworotor.v1.Estimator/SetFilter",
            "/tworotor.v1.Controller/SetGains",
            "/tworotor.v1.Controller/DesignGains",
            "/tworotor.v1.Motors/SetMotorPwm",
            "/tworotor.v1.Motors/RunThrustTest",
        ];
        for p in with_fields {
            let v = request_fields(p, &[]);
            assert!(v.as_object().is_some_and(|o| !o.is_empty()), "{p}: {v}");
        }
    }

    #[test]
    fn frames() {
        assert_eq!(unframe(&[0, 0, 0, 0, 2, 8, 1]), Some(&[8u8, 1][..]));
        assert_eq!(unframe(&[0, 0, 0, 0, 0]), Some(&[][..]));
        assert_eq!(unframe(&[1, 0, 0, 0, 0]), None, "compressed");
        assert_eq!(unframe(&[0, 0, 0, 0, 9, 1]), None, "short");
        assert_eq!(unframe(&[0, 0]), None);
    }

    #[test]
    fn records_round_trip_through_json() {
        let r = AuditRecord {
            wall_time_unix_ns: 1,
            user: "a".into(),
            role: "admin".into(),
            credential: "token".into(),
            peer: "127.0.0.1:1".into(),
            method: "/tworotor.v1.Session/Arm".into(),
            request: json!({}),
            result: "OK".into(),
            message: String::new(),
        };
        let s = serde_json::to_string(&r).expect("json");
        assert_eq!(serde_json::from_str::<AuditRecord>(&s).expect("back"), r);
        let schema: Value = serde_json::from_str(JSON_SCHEMA).expect("schema is JSON");
        let obj = serde_json::to_value(&r).expect("v");
        for k in schema["required"].as_array().expect("required") {
            assert!(obj.get(k.as_str().expect("str")).is_some(), "{k}");
        }
    }
}
