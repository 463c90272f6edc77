//! navfleet's wire protocol: zero-copy payloads, service names and settings, and ports with
//! navfleet semantics, shared by every process of a run (learner, actors, launcher, tools).
//!
//! This crate is a leaf (iceoryx2, serde and thiserror only) so that every process, test and
//! benchmark agrees on one definition of what crosses process boundaries.
//!
//! - [`payload`]: the `#[repr(C)]` message types.
//! - [`services`]: one opener per service with identical limits in all processes.
//! - [`transport`]: run isolation, the join handshake, lossless-or-counted transition transport,
//!   the weights broadcast, counters, leftover inspection.

pub mod error;
pub mod payload;
pub mod services;
pub mod transport;

pub use error::ProtocolError;
pub use payload::*;
pub use services::{names, Limits};
pub use transport::*;

/// Version of the wire protocol. Bump it (and the `.vN` suffix of the changed type names) on
/// every layout or semantics change; peers of different versions refuse each other by name.
pub const PROTOCOL_VERSION: u32 = 1;

/// Process-wide iceoryx2 service flavour used by navfleet processes: ports are used from the
/// thread that created them, so the cheaper single-threaded variant suffices.
pub type Ipc = iceoryx2::service::ipc::Service;
