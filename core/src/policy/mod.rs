//! The actors' policy: weight layout shared with the learner, pure-Rust forward pass,
//! action selection helpers. No tch here: actors must not load libtorch (about 500 MB).

pub mod dense;
pub mod forward;
pub mod layout;
pub mod sample;
pub mod shuffle;

pub use dense::Isa;
pub use forward::{argmax, Outputs, Policy, PolicyError};
pub use layout::{
    ActionHead, Activation, LayerSpec, LayoutError, LocalNotionSpec, NetworkKind, NetworkLayout,
    ShuffleMode, Stage, TensorSpec, LAYOUT_FORMAT, LOG_STD_TENSOR,
};
pub use sample::{
    epsilon_greedy, gaussian_log_prob, log_prob, log_softmax, sample_from_logits, sample_gaussian,
    standard_normal, unit_to_box, HALF_LN_2PI,
};
pub use shuffle::{permutation, sample_key};
