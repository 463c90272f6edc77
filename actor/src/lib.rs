//! placeholder
pub mod learner_config;
pub mod policy;
pub mod sim;
