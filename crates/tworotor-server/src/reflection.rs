//! What the server says it serves: the descriptors of its services (ours from `proto/`, the
//! standard health service, both reflection protocols), each file under its canonical name,
//! served by reflection v1 and v1alpha alike, and the list of routes built from the same
//! descriptors, which [`super::routes`] answers unknown calls with.

use super::error::ServerError;
use super::pb;
use prost::Message;
use prost_types::FileDescriptorSet;
use std::collections::BTreeSet;
use tonic_reflection::server::{Builder, v1, v1alpha};

/// The descriptor sets the libraries ship, with the file name each has in the gRPC repository:
/// tonic-health names its file `health.proto` and tonic-reflection `reflection_v1*.proto`, which
/// clash in a client's descriptor pool with the real `grpc/health/v1/health.proto` (a client
/// that imports both gets two definitions of `grpc.health.v1.HealthCheckRequest`).
const STANDARD: [(&[u8], &str); 3] = [
    (
        tonic_health::pb::FILE_DESCRIPTOR_SET,
        "grpc/health/v1/health.proto",
    ),
    (
        tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET,
        "grpc/reflection/v1/reflection.proto",
    ),
    (
        tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET,
        "grpc/reflection/v1alpha/reflection.proto",
    ),
];

fn bad(what: &str, e: impl std::fmt::Display) -> ServerError {
    ServerError::Startup(format!("reflection: {what}: {e}"))
}

/// Every descriptor set the server serves: ours, then the standard ones renamed.
pub fn descriptor_sets() -> Result<Vec<FileDescriptorSet>, ServerError> {
    let mut sets = vec![FileDescriptorSet::decode(pb::DESCRIPTOR).map_err(|e| bad("ours", e))?];
    for (bytes, name) in STANDARD {
        let mut set = FileDescriptorSet::decode(bytes).map_err(|e| bad(name, e))?;
        // Each is one file that imports nothing, so the new name breaks no reference.
        match set.file.as_mut_slice() {
            [f] if f.dependency.is_empty() => f.name = Some(name.to_string()),
            _ => return Err(bad(name, "expected one file without imports")),
        }
        sets.push(set);
    }
    Ok(sets)
}

/// The two reflection services over `sets`, each listing every service (both reflection
/// versions included, since a client may speak either).
#[allow(clippy::type_complexity)]
pub fn services(
    sets: &[FileDescriptorSet],
) -> Result<
    (
        v1::ServerReflectionServer<impl v1::ServerReflection>,
        v1alpha::ServerReflectionServer<impl v1alpha::ServerReflection>,
    ),
    ServerError,
> {
    let builder = || {
        sets.iter()
            .cloned()
            .fold(Builder::configure(), Builder::register_file_descriptor_set)
            // Our renamed copies of the reflection files instead of the library's own.
            .include_reflection_service(false)
    };
    let v1 = builder().build_v1().map_err(|e| bad("v1", e))?;
    let v1alpha = builder().build_v1alpha().map_err(|e| bad("v1alpha", e))?;
    Ok((v1, v1alpha))
}

/// The services and methods the descriptors declare, by full name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Routes {
    /// `package.Service`.
    pub services: BTreeSet<String>,
    /// `package.Service/Method`.
    pub methods: BTreeSet<String>,
}

impl Routes {
    /// The routes of `sets`.
    pub fn of(sets: &[FileDescriptorSet]) -> Routes {
        let mut r = Routes::default();
        for f in sets.iter().flat_map(|s| &s.file) {
            for s in &f.service {
                let svc = format!("{}.{}", f.package(), s.name());
                for m in &s.method {
                    r.methods.insert(format!("{svc}/{}", m.name()));
                }
                r.services.insert(svc);
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_files_have_their_canonical_names_and_every_service_is_routed() {
        let sets = descriptor_sets().expect("sets");
        let names: Vec<&str> = sets
            .iter()
            .flat_map(|s| &s.file)
            .map(|f| f.name())
            .collect();
        for want in [
            "grpc/health/v1/health.proto",
            "grpc/reflection/v1/reflection.proto",
            "grpc/reflection/v1alpha/reflection.proto",
            "tworotor/v1/session.proto",
        ] {
            assert!(names.contains(&want), "{names:?}");
        }
        assert!(!names.iter().any(|n| !n.contains('/')), "{names:?}");
        let r = Routes::of(&sets);
        for m in [
            "grpc.health.v1.Health/Check",
            "grpc.health.v1.Health/Watch",
            "grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
            "grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
            "tworotor.v1.Session/EmergencyStop",
            "tworotor.v1.Telemetry/Follow",
        ] {
            assert!(r.methods.contains(m), "{m} in {:?}", r.methods);
        }
        // Six of ours, health, two reflections.
        assert_eq!(r.services.len(), 9, "{:?}", r.services);
    }
}
