//! navfleet-actor: the actor process (K worlds, the pure-Rust policy, transitions out over
//! iceoryx2, weights in). The worlds and the policy themselves live in `navfleet-core`.
pub(crate) mod pacer;
pub mod process;
