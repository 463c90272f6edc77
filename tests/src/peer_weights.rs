//! The synthetic weights that `iox-peer weights-pub` publishes and `iox-peer weights-sub` and
//! `transport-bench` check: value `k` of version `v` is `(k ^ v) as f32`, so a subscriber can
//! tell a torn or stale vector from an intact one without a copy of the publisher's data.

use navfleet_protocol::{ProtocolError, WeightsHeader, WeightsPublisher};

/// The layout hash the synthetic weights carry.
pub const LAYOUT_HASH: u64 = 42;

/// Value `k` of weights `version`.
pub fn value(k: usize, version: u64) -> f32 {
    (k as u64 ^ version) as f32
}

/// Fills `params` with weights `version` and publishes them.
pub fn publish<S: iceoryx2::prelude::Service>(
    publisher: &WeightsPublisher<S>,
    params: &mut [f32],
    version: u64,
) -> Result<(), ProtocolError> {
    params
        .iter_mut()
        .enumerate()
        .for_each(|(k, p)| *p = value(k, version));
    publisher.publish(
        WeightsHeader {
            version,
            layout_hash: LAYOUT_HASH,
            ..Default::default()
        },
        params,
    )
}

/// Whether `params` hold weights `version` (checks every 4099th value, cheap on 1 MiB vectors).
pub fn intact(params: &[f32], version: u64) -> bool {
    params
        .iter()
        .enumerate()
        .step_by(4099)
        .all(|(k, v)| *v == value(k, version))
}
