//! Fuzzes the bridge's frame decoder and every per-kind check, as both bridges run them on each
//! frame from the network: nothing may panic, and a frame that passes must re-encode to exactly
//! the bytes that came in (nothing is lost or invented between the wire and iceoryx2).

#![no_main]

use libfuzzer_sys::fuzz_target;
use navfleet_bridge::frame::{self, Head, Kind};
use navfleet_fuzz::{floats, mode, mostly, mostly_in, mutate, record, Mode, RUN, SHAPES};
use navfleet_protocol::{
    Acks, Counters, Pace, RunInfo, TransitionBatchHeader, WeightsHeader, PROTOCOL_VERSION,
};

fn check(bytes: &[u8]) {
    let Ok((head, body)) = frame::decode(bytes, RUN, PROTOCOL_VERSION) else {
        return;
    };
    assert_eq!(body.len() + frame::HEAD_LEN, bytes.len());
    let again = |parts: &[&[u8]]| {
        let re = frame::encode(&head, parts);
        // Not assert_eq: the frames are kilobytes; say where they differ.
        let at = re.iter().zip(bytes).position(|(a, b)| a != b);
        assert!(
            re == bytes,
            "{} frame re-encodes differently: {} vs {} bytes, first difference at {at:?}",
            head.kind.name(),
            re.len(),
            bytes.len()
        );
    };
    match head.kind {
        Kind::Transitions => {
            if let Ok((h, p)) = frame::transitions(body, &SHAPES) {
                assert_eq!(p.len(), 2 * h.len as usize * h.obs_dim as usize);
                again(&[frame::record_bytes(&h), frame::float_bytes(&p)]);
            }
        }
        Kind::Weights => {
            if let Ok((h, p)) = frame::weights(body, &SHAPES) {
                assert_eq!(p.len() as u64, SHAPES.n_params);
                again(&[frame::record_bytes(&h), frame::float_bytes(&p)]);
            }
        }
        Kind::Counters => {
            if let Ok(c) = frame::counters(body, &SHAPES) {
                again(&[frame::record_bytes(&c)]);
            }
        }
        Kind::Acks => {
            if let Ok(a) = frame::acks(body) {
                again(&[frame::record_bytes(&a)]);
            }
        }
        Kind::Pace => {
            if let Ok(p) = frame::pace(body) {
                again(&[frame::record_bytes(&p)]);
            }
        }
        Kind::RunInfo => {
            if let Ok(r) = frame::fixed::<RunInfo>(body, Kind::RunInfo) {
                again(&[frame::record_bytes(&r)]);
            }
        }
        Kind::Stop => {
            if frame::stop(body).is_ok() {
                again(&[]);
            }
        }
    }
}

/// A frame of a kind chosen by the input, valid unless the input says otherwise.
fn build(u: &mut arbitrary::Unstructured<'_>) -> arbitrary::Result<Vec<u8>> {
    let kinds = [
        Kind::Transitions,
        Kind::Counters,
        Kind::Weights,
        Kind::Pace,
        Kind::Acks,
        Kind::RunInfo,
        Kind::Stop,
    ];
    let kind = *u.choose(&kinds)?;
    let head = Head {
        kind,
        protocol_version: mostly(u, PROTOCOL_VERSION)?,
        host: u.arbitrary()?,
        run: mostly(u, RUN)?,
        seq: u.arbitrary()?,
    };
    let body: Vec<u8> = match kind {
        Kind::Transitions => {
            let mut h: TransitionBatchHeader = record(u)?;
            h.len = mostly_in(u, 1..=64)?;
            h.obs_dim = mostly(u, SHAPES.obs_dim)?;
            h.actor_id = mostly_in(u, 0..=SHAPES.max_actors - 1)?;
            let n = 2 * (h.len.min(64) * h.obs_dim.min(8)) as usize;
            let p = floats(u, n)?;
            [frame::record_bytes(&h), frame::float_bytes(&p)].concat()
        }
        Kind::Weights => {
            let mut h: WeightsHeader = record(u)?;
            h.n_params = mostly(u, SHAPES.n_params)?;
            let p = floats(u, h.n_params.min(64) as usize)?;
            [frame::record_bytes(&h), frame::float_bytes(&p)].concat()
        }
        Kind::Counters => {
            let mut c: Counters = record(u)?;
            c.id = mostly_in(u, 0..=SHAPES.max_actors - 1)?;
            frame::record_bytes(&c).to_vec()
        }
        Kind::Acks => {
            let mut a: Acks = record(u)?;
            a.len = mostly_in(u, 0..=navfleet_protocol::MAX_ACKS as u32)?;
            frame::record_bytes(&a).to_vec()
        }
        Kind::Pace => frame::record_bytes(&record::<Pace>(u)?).to_vec(),
        Kind::RunInfo => frame::record_bytes(&record::<RunInfo>(u)?).to_vec(),
        Kind::Stop => Vec::new(),
    };
    let mut bytes = frame::encode(&head, &[&body]);
    mutate(u, &mut bytes)?;
    Ok(bytes)
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        Mode::Raw(bytes) => check(bytes),
        Mode::Built(mut u) => {
            if let Ok(bytes) = build(&mut u) {
                check(&bytes);
            }
        }
    }
});
