//! Fuzzes the learner's checks of a transition batch, in the order its ingest thread runs them:
//! the MAC over header and payload, the header against the run (protocol, config hash,
//! observation size, length, payload size), then every record against the run's bounds.
//! Nothing may panic; a batch that passes has exactly the payload its header implies, and a
//! record that passes is finite and in range.

#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use navfleet_core::ingest::{validate, TransitionRef};
use navfleet_fuzz::{floats, key, mode, mostly, mostly_in, record, Mode, BOUNDS, CONFIG_HASH};
use navfleet_protocol::transitions::{check_batch, BatchView};
use navfleet_protocol::{TransitionBatchHeader, MAX_BATCH, PROTOCOL_VERSION};
use zerocopy::FromBytes;

fn check(h: &TransitionBatchHeader, payload: &[f32]) {
    if !key().verify(h, payload) {
        return;
    }
    if check_batch(h, payload.len(), CONFIG_HASH, BOUNDS.obs_dim as u32).is_err() {
        return;
    }
    let n = h.len as usize * h.obs_dim as usize;
    assert!(h.len as usize >= 1 && h.len as usize <= MAX_BATCH);
    assert_eq!(payload.len(), 2 * n);
    let view = BatchView {
        header: h,
        obs: &payload[..n],
        next_obs: &payload[n..],
    };
    for i in 0..view.len() {
        let (m, obs, next_obs) = view.get(i);
        let t = TransitionRef {
            actor_id: h.actor_id,
            env_index: m.env_index,
            seq: m.seq,
            policy_version: m.policy_version,
            obs,
            action: m.action,
            command: m.command,
            reward: m.reward,
            terminated: m.terminated(),
            truncated: m.truncated(),
            next_obs,
            behaviour_log_prob: m.behaviour_log_prob,
        };
        if validate(&t, &BOUNDS).is_ok() {
            assert!(obs.iter().chain(next_obs).all(|v| v.is_finite()));
            assert!(t.reward.is_finite() && (t.action as usize) < BOUNDS.n_actions);
        }
    }
}

/// A batch signed with the run's key unless the input says otherwise, with fields that are
/// usually valid.
fn build(u: &mut Unstructured<'_>) -> arbitrary::Result<(TransitionBatchHeader, Vec<f32>)> {
    let mut h = if u.ratio(1, 4)? {
        record::<TransitionBatchHeader>(u)?
    } else {
        TransitionBatchHeader::default()
    };
    h.protocol_version = mostly(u, PROTOCOL_VERSION)?;
    h.config_hash = mostly(u, CONFIG_HASH)?;
    h.obs_dim = mostly(u, BOUNDS.obs_dim as u32)?;
    h.len = mostly_in(u, 1..=MAX_BATCH as u32)?;
    h.actor_id = mostly_in(u, 0..=BOUNDS.max_actors)?;
    for m in h.meta.iter_mut().take(h.len.min(MAX_BATCH as u32) as usize) {
        m.env_index = mostly_in(u, 0..=BOUNDS.num_envs)?;
        m.action = mostly_in(u, 0..=BOUNDS.n_actions as u32)?;
        m.flags = mostly_in(u, 0..=3)?;
        m.reward = f32::from_bits(mostly(u, 0.5f32.to_bits())?);
        m.behaviour_log_prob = f32::from_bits(mostly(u, (-0.1f32).to_bits())?);
    }
    let want = 2 * (h.len.min(MAX_BATCH as u32) * h.obs_dim.min(16)) as usize;
    let n = if u.ratio(7, 8)? {
        want
    } else {
        u.int_in_range(0..=want + 8)?
    };
    let payload = floats(u, n)?;
    if u.ratio(15, 16)? {
        key().sign(&mut h, &payload);
    }
    Ok((h, payload))
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        // Raw mode: a header's bytes followed by its payload's, as iceoryx2 hands them over.
        Mode::Raw(bytes) => {
            let hl = size_of::<TransitionBatchHeader>();
            if bytes.len() < hl {
                return;
            }
            let h = TransitionBatchHeader::read_from_bytes(&bytes[..hl]).expect("exact size");
            let payload: Vec<f32> = bytes[hl..]
                .chunks_exact(4)
                .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            check(&h, &payload);
        }
        Mode::Built(mut u) => {
            if let Ok((h, payload)) = build(&mut u) {
                check(&h, &payload);
            }
        }
    }
});
