//! navfleet learner library: networks on tch built from the shared weight layout, the
//! [`Algorithm`] interface with DQN (LiDAR-spec study), A2C with optional V-trace (point-pairs
//! paper) and PPO, replay, ingest staging, checkpoints, metrics, and the learner process itself.
//!
//! Only this crate links libtorch; it never starts other processes (the launcher does) and
//! never steps a world except in its evaluation thread. Where to start reading: `dqn.rs` (the DQN loop top to
//! bottom), `a2c.rs`, `ppo.rs`, then `learner.rs` (what drives them) and `process/` (the IPC around it).

pub mod a2c;
pub mod adam;
pub mod algo;
pub mod checkpoint;
pub mod dqn;
pub mod guard;
pub mod ingest;
pub mod learner;
pub mod metrics;
pub mod net;
pub mod ppo;
pub mod precision;
pub mod process;
pub mod replay;
pub mod returns;
pub mod segments;

pub use algo::{Algorithm, TrainingProgress, UpdateSummary};
pub use checkpoint::{latest_checkpoint, CheckpointError};
pub use ingest::{IngestError, IngestHandle, TransitionRef};
pub use learner::{ExportedWeights, Learner, LearnerError};
pub use metrics::{MetricsRecord, MetricsWriter};
pub use navfleet_core::config::LearnerConfig;

#[cfg(test)]
mod tests;
