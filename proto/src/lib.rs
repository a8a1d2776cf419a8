//! The `goodbody.v1` wire protocol. The gRPC services are compiled here (and only
//! here) so that no other crate depends on generated protobuf types directly.

/// Protocol version a worker announces at registration; the coordinator refuses others.
pub const PROTOCOL_VERSION: u32 = 1;
