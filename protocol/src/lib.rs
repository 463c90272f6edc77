//! navfleet's wire protocol: zero-copy payloads, service names and settings, and ports with
//! navfleet semantics, shared by every process of a run (learner, actors, launcher, tools).
//!
//! This crate is a leaf (iceoryx2, serde, thiserror, blake3 and libc only) so that every process,
//! test and benchmark agrees on one definition of what crosses process boundaries. It never
//! depends on the simulation, the configuration or libtorch (`navfleet-core` is not a dependency,
//! `.ci/run` checks it): it moves bytes and says who may send them.
//!
//! - [`payload`]: the `#[repr(C)]` message types.
//! - [`auth`]: the run's secret (handed over an inherited pipe) and the keyed MAC every message
//!   carries; every port signs and verifies with the key the process [`auth::install`]ed.
//! - [`services`]: one opener per service with identical limits in all processes.
//! - [`isolation`]: the run prefix, per-run iceoryx2 config, node creation, leftover files.
//! - [`root`]: the per-user iceoryx2 root directory (owner-only, checked).
//! - [`leftovers`]: which runs' files are left, which runs are dead, removing theirs; the
//!   launcher's run claim.
//! - [`join`]: the join handshake (run announcement, waiting for it, checking it).
//! - [`transitions`]: lossless-or-counted transition transport with receipts.
//! - [`weights`], [`counters`], [`pace`], [`control`]: one port pair per remaining channel.
//! - [`link_options`]: the host-to-host link's options (TLS or explicit plain TCP), checked by
//!   the launcher and the bridge.
//! - [`relay`]: ports for the host-to-host bridge (it stands in for the other host's processes).
//! - [`error`]: one error enum per operation, [`ProtocolError`] for calls that combine several.
//!
//! Everything a process uses is re-exported here (`navfleet_protocol::create_node`, ...).

pub mod auth;
pub mod control;
pub mod counters;
pub mod error;
pub mod isolation;
pub mod join;
pub mod leftovers;
pub mod link_options;
pub mod pace;
pub mod payload;
mod ports;
pub mod relay;
pub mod root;
pub mod services;
pub mod transitions;
pub mod weights;

pub use auth::{Channel, MacRefusals, RunKey};
pub use control::{ControlPublisher, ControlSubscriber};
pub use counters::{CountersPublisher, CountersReader};
pub use error::{
    AuthError, JoinError, MismatchError, NodeError, OpenError, PollError, PortError, PrefixError,
    ProtocolError, PublishError, RootError, ShapeError,
};
pub use isolation::{
    create_node, iox2_cli_config_toml, iox_config, leftover_files, remove_run_files,
    validate_prefix, MAX_PREFIX_LEN,
};
pub use join::{
    check_join, process_alive, wait_for_run_info, JoinExpectation, RunAnnouncer, RunInfoWatcher,
};
pub use pace::{PacePublisher, PaceSubscriber};
pub use payload::*;
pub use ports::unix_ns;
pub use relay::{AcksRelay, AcksTap, CountersRelay, TransitionRelay, TransitionTap};
pub use services::{names, Limits};
pub use transitions::{
    BatchView, ReceiverStats, SenderStats, TransitionReceiver, TransitionSender,
};
pub use weights::{check_weights, WeightsPublisher, WeightsSubscriber};

/// Version of the wire protocol. Bump it (and the `.vN` suffix of the changed type names) on
/// every layout or semantics change; peers of different versions refuse each other by name.
/// Version 2: every message kind carries a keyed MAC ([`auth`]); batch headers and receipts name
/// the learner incarnation they belong to. Version 3: [`Pace`] carries `min_weights_version`
/// (strict on-policy lock-step). Version 4: [`Counters`] carries the learner's learning signals
/// (`learning_flags`, `mean_value`, `value_bound`). Version 5: [`TransitionMeta`] carries the
/// continuous `command` a Gaussian policy drew.
pub const PROTOCOL_VERSION: u32 = 5;

/// Process-wide iceoryx2 service flavour used by navfleet processes: ports are used from the
/// thread that created them, so the cheaper single-threaded variant suffices.
pub type Ipc = iceoryx2::service::ipc::Service;
