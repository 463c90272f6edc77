//! navfleet-actor: the actor process (K worlds, the pure-Rust policy, transitions out over
//! iceoryx2, weights in). The worlds and the policy themselves live in `navfleet-core`.
//!
//! It owns the rollout loop and its pacing (`pacer.rs`); it never links libtorch, never trains,
//! and never writes a run's files: the learner and the launcher do.
pub(crate) mod pacer;
pub mod process;
