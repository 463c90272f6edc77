//! navfleet's host-to-host bridge: one process per host carries one run's iceoryx2 channels over
//! zenoh, so that actors on other hosts feed the learner as if they were local. Actors and the
//! learner never see the network: they talk iceoryx2 to their host's bridge. Only this crate
//! links zenoh; it never trains, steps worlds or writes checkpoints.
//!
//! - [`frame`]: the wire format and the checks every frame from the network passes.
//! - [`link`]: zenoh session config (star: the learner host listens), TLS, keys and QoS.
//! - [`join`]: the handshake a joining host makes (config, actor ids, refusals by name).
//! - [`serve`]: the learner host's bridge; [`member`]: an actor host's bridge.
//! - [`stats`]: what each bridge forwarded, refused and lost, per host.
//!
//! Without the default `link` feature only `frame`, `join` and `stats` are built (no zenoh):
//! the fuzz targets use that.

pub mod frame;
pub mod join;
#[cfg(feature = "link")]
pub mod link;
#[cfg(feature = "link")]
pub mod member;
#[cfg(feature = "link")]
pub mod serve;
pub mod stats;
