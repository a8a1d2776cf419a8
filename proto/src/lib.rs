//! The `goodbody.v1` wire protocol. The gRPC services are compiled here (and only
//! here) so that no other crate depends on generated protobuf types except through
//! one conversion module.

/// Protocol version a worker announces at registration; the coordinator refuses others.
pub const PROTOCOL_VERSION: u32 = 1;

/// Generated messages and services of package `goodbody.v1`.
#[allow(missing_docs, clippy::all)]
pub mod v1 {
    tonic::include_proto!("goodbody.v1");
}
