//! navfleet learner library: networks on tch built from the shared weight layout, DQN (001) and
//! A2C with optional V-trace (000), replay, ingest staging, checkpoints and metrics.
//!
//! Only this crate links libtorch. The learner process (`main.rs`, IPC) is built on
//! [`Learner`]; see its module docs for the loop.

pub mod a2c;
pub mod adam;
pub mod checkpoint;
pub mod dqn;
pub mod ingest;
pub mod learner;
pub mod metrics;
pub mod net;
pub mod replay;
pub mod returns;

pub use checkpoint::{latest_checkpoint, CheckpointError, Counters};
pub use ingest::{IngestError, IngestHandle, TransitionRef};
pub use learner::{Learner, LearnerError, UpdateStats, WeightsHeader};
pub use metrics::{MetricsRecord, MetricsWriter};
pub use navfleet_core::config::LearnerConfig;

#[cfg(test)]
mod tests;
