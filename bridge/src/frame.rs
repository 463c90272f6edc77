//! The bridge's wire format: one frame per zenoh message, a fixed 40-byte head and the bytes of
//! one protocol record (plus its `f32` payload for transitions and weights), and the checks every
//! frame from the network passes before anything of it reaches iceoryx2.
//!
//! ```text
//! head (native byte order; the magic doubles as a byte-order mark):
//!   magic u32 "NVFB" | wire version u16 | kind u8 | reserved u8 | protocol version u32
//!   | host u32 | run u64 | seq u64 | body length u32 | reserved u32
//! body: the record's repr(C) bytes [+ the f32 payload]
//! ```
//!
//! Records travel *without* a trusted MAC: each host's processes sign with their own host's run
//! secret, which never leaves that host. The sending bridge verified the record under its host's
//! key before it framed it; the receiving bridge checks the frame (this module), then re-signs the
//! record with its own host's key when it publishes it (`relay.rs`). What protects the link is the
//! transport (mutual TLS), not the records.

use navfleet_protocol::auth::Signed;
use navfleet_protocol::{
    Acks, Counters, Pace, RunInfo, TransitionBatchHeader, WeightsHeader, MAX_ACKS, MAX_BATCH,
};
use std::mem::size_of;
use thiserror::Error;

/// "NVFB" read as a native-endian u32: a host of the other byte order reads another number.
pub const MAGIC: u32 = u32::from_ne_bytes(*b"NVFB");
/// Version of this frame format (not of the records: those carry `PROTOCOL_VERSION`).
pub const WIRE_VERSION: u16 = 1;
/// Bytes of the frame head.
pub const HEAD_LEN: usize = 40;

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// A transition batch (header + obs + next_obs), actor host -> learner host.
    Transitions = 1,
    /// One process's counters record, actor host -> learner host.
    Counters = 2,
    /// The weights (header + parameters), learner host -> actor hosts.
    Weights = 3,
    /// The pacing level, learner host -> actor hosts.
    Pace = 4,
    /// The learner's receipts, learner host -> actor hosts.
    Acks = 5,
    /// The run announcement, learner host -> actor hosts.
    RunInfo = 6,
    /// The run is over (empty body), learner host -> actor hosts: their bridges exit.
    Stop = 7,
}

impl Kind {
    fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Kind::Transitions,
            2 => Kind::Counters,
            3 => Kind::Weights,
            4 => Kind::Pace,
            5 => Kind::Acks,
            6 => Kind::RunInfo,
            7 => Kind::Stop,
            _ => return None,
        })
    }

    /// Short name for messages and counters.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Transitions => "transitions",
            Kind::Counters => "counters",
            Kind::Weights => "weights",
            Kind::Pace => "pace",
            Kind::Acks => "acks",
            Kind::RunInfo => "run_info",
            Kind::Stop => "stop",
        }
    }
}

/// The decoded head of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Head {
    /// What the body is.
    pub kind: Kind,
    /// The sender's `PROTOCOL_VERSION`.
    pub protocol_version: u32,
    /// The sending host's id (0 = the learner host).
    pub host: u32,
    /// The run the frame belongs to ([`run_id`]).
    pub run: u64,
    /// Per (host, kind) sequence number: a gap is a frame lost on the way.
    pub seq: u64,
}

/// Why a frame was refused. Every variant names what was wrong and the values involved.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    /// Shorter than a head.
    #[error("frame of {0} bytes is shorter than the {HEAD_LEN}-byte head")]
    Short(usize),
    /// Not a navfleet frame, or a host of the other byte order.
    #[error("not a navfleet bridge frame (magic {0:#010x}; a host of another byte order?)")]
    Magic(u32),
    /// Another frame format.
    #[error("frame format version {got}, this bridge speaks {WIRE_VERSION}")]
    WireVersion {
        /// The frame's.
        got: u16,
    },
    /// Unknown kind byte.
    #[error("unknown frame kind {0}")]
    Kind(u8),
    /// A reserved head field is not zero: a sender of a later frame format, or damage.
    #[error("reserved head byte {at} is {value:#04x}, must be 0 (a later frame format?)")]
    Reserved {
        /// Offset of the first nonzero reserved byte in the head.
        at: usize,
        /// Its value.
        value: u8,
    },
    /// Another protocol version.
    #[error("protocol version mismatch: the frame has {got}, this host has {expected}")]
    Protocol {
        /// The frame's.
        got: u32,
        /// This host's.
        expected: u32,
    },
    /// Another run.
    #[error("frame of run {got:#018x}, this bridge serves run {expected:#018x}")]
    Run {
        /// The frame's.
        got: u64,
        /// This bridge's.
        expected: u64,
    },
    /// The head's body length is not the bytes that follow it.
    #[error("head says {said} body bytes, {got} follow")]
    BodyLen {
        /// The head's.
        said: u32,
        /// The frame's.
        got: usize,
    },
    /// The body does not have the size its kind (and its own header) implies.
    #[error("{kind} body of {got} bytes, expected {expected}")]
    Size {
        /// The frame's kind name.
        kind: &'static str,
        /// The body's length.
        got: usize,
        /// What the kind and header imply.
        expected: usize,
    },
    /// A field of the record is out of range for this run.
    #[error("{kind} record: {what}")]
    Field {
        /// The frame's kind name.
        kind: &'static str,
        /// Which field and values.
        what: String,
    },
}

/// The run identity both bridges derive from the learner's announcement: frames of any other
/// run (another learner, a stale incarnation of the config) are refused.
pub fn run_id(info: &RunInfo) -> u64 {
    // Config hash and layout hash together: the same config on a rebuilt network layout is not
    // the same run for the actors.
    info.config_hash ^ info.layout_hash.rotate_left(17)
}

/// The bytes of a protocol record.
pub fn record_bytes<T: Signed>(record: &T) -> &[u8] {
    record.as_bytes()
}

/// A record read back from exactly `size_of::<T>()` bytes.
fn read_record<T: Signed>(bytes: &[u8], kind: Kind) -> Result<T, FrameError> {
    if bytes.len() != size_of::<T>() {
        return Err(FrameError::Size {
            kind: kind.name(),
            got: bytes.len(),
            expected: size_of::<T>(),
        });
    }
    // `FromBytes` (derived on every record type) guarantees every bit pattern is a valid `T`,
    // and the copy does not care about the alignment of `bytes`.
    T::read_from_bytes(bytes).map_err(|_| FrameError::Size {
        kind: kind.name(),
        got: bytes.len(),
        expected: size_of::<T>(),
    })
}

/// `f32`s from native-endian bytes (a multiple of 4, checked by the caller).
fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Encodes one frame.
pub fn encode(head: &Head, parts: &[&[u8]]) -> Vec<u8> {
    let body: usize = parts.iter().map(|p| p.len()).sum();
    let mut out = Vec::with_capacity(HEAD_LEN + body);
    out.extend_from_slice(&MAGIC.to_ne_bytes());
    out.extend_from_slice(&WIRE_VERSION.to_ne_bytes());
    out.push(head.kind as u8);
    out.push(0);
    out.extend_from_slice(&head.protocol_version.to_ne_bytes());
    out.extend_from_slice(&head.host.to_ne_bytes());
    out.extend_from_slice(&head.run.to_ne_bytes());
    out.extend_from_slice(&head.seq.to_ne_bytes());
    out.extend_from_slice(&(body as u32).to_ne_bytes());
    out.extend_from_slice(&0u32.to_ne_bytes());
    debug_assert_eq!(out.len(), HEAD_LEN);
    for p in parts {
        out.extend_from_slice(p);
    }
    out
}

/// The frames one bridge sends: its host id, the run, and a sequence number per kind (so the
/// receiver counts the frames lost on the way per stream).
#[derive(Debug, Clone)]
pub struct Outgoing {
    host: u32,
    run: u64,
    seq: [u64; 8],
}

impl Outgoing {
    /// Frames of host `host` in run `run`, every stream from sequence number 0.
    pub fn new(host: u32, run: u64) -> Self {
        Self {
            host,
            run,
            seq: [0; 8],
        }
    }

    /// The next frame of `kind` carrying `parts`.
    pub fn frame(&mut self, kind: Kind, parts: &[&[u8]]) -> Vec<u8> {
        let seq = &mut self.seq[kind as usize];
        let head = Head {
            kind,
            protocol_version: navfleet_protocol::PROTOCOL_VERSION,
            host: self.host,
            run: self.run,
            seq: *seq,
        };
        *seq += 1;
        encode(&head, parts)
    }
}

/// `f32` slice as bytes.
pub fn float_bytes(v: &[f32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_ne_bytes([b[at], b[at + 1]])
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_ne_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_ne_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Checks a frame's head against this bridge's run and protocol version; returns the head and
/// the body.
pub fn decode(frame: &[u8], run: u64, protocol_version: u32) -> Result<(Head, &[u8]), FrameError> {
    if frame.len() < HEAD_LEN {
        return Err(FrameError::Short(frame.len()));
    }
    let magic = u32_at(frame, 0);
    if magic != MAGIC {
        return Err(FrameError::Magic(magic));
    }
    let wire = u16_at(frame, 4);
    if wire != WIRE_VERSION {
        return Err(FrameError::WireVersion { got: wire });
    }
    let kind = Kind::from_u8(frame[6]).ok_or(FrameError::Kind(frame[6]))?;
    // The reserved byte after the kind and the last four bytes of the head: zero, so that a
    // later format can give them a meaning and every accepted head re-encodes to its bytes.
    if let Some(at) = [7usize, 36, 37, 38, 39]
        .into_iter()
        .find(|&at| frame[at] != 0)
    {
        return Err(FrameError::Reserved {
            at,
            value: frame[at],
        });
    }
    let head = Head {
        kind,
        protocol_version: u32_at(frame, 8),
        host: u32_at(frame, 12),
        run: u64_at(frame, 16),
        seq: u64_at(frame, 24),
    };
    if head.protocol_version != protocol_version {
        return Err(FrameError::Protocol {
            got: head.protocol_version,
            expected: protocol_version,
        });
    }
    // The run announcement is how a joining bridge learns the run: it is checked by the caller.
    if kind != Kind::RunInfo && head.run != run {
        return Err(FrameError::Run {
            got: head.run,
            expected: run,
        });
    }
    let said = u32_at(frame, 32);
    let body = &frame[HEAD_LEN..];
    if said as usize != body.len() {
        return Err(FrameError::BodyLen {
            said,
            got: body.len(),
        });
    }
    Ok((head, body))
}

/// What this run's records must look like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shapes {
    /// Observation length.
    pub obs_dim: u32,
    /// Policy parameters.
    pub n_params: u64,
    /// Actor ids are below this (`run.max_actors`).
    pub max_actors: u32,
}

/// A transition batch from a frame body: the header and its obs and next_obs, checked against
/// the run's shapes (the learner checks every record's values again on ingest).
pub fn transitions(
    body: &[u8],
    shapes: &Shapes,
) -> Result<(TransitionBatchHeader, Vec<f32>), FrameError> {
    let k = Kind::Transitions;
    let h_len = size_of::<TransitionBatchHeader>();
    if body.len() < h_len {
        return Err(FrameError::Size {
            kind: k.name(),
            got: body.len(),
            expected: h_len,
        });
    }
    let header: TransitionBatchHeader = read_record(&body[..h_len], k)?;
    let field = |what: String| FrameError::Field {
        kind: k.name(),
        what,
    };
    if header.len == 0 || header.len as usize > MAX_BATCH {
        return Err(field(format!("len {} not in 1..={MAX_BATCH}", header.len)));
    }
    if header.obs_dim != shapes.obs_dim {
        return Err(field(format!(
            "obs_dim {} (the run's is {})",
            header.obs_dim, shapes.obs_dim
        )));
    }
    if header.actor_id >= shapes.max_actors {
        return Err(field(format!(
            "actor_id {} not below run.max_actors = {}",
            header.actor_id, shapes.max_actors
        )));
    }
    let values = 2 * header.len as usize * header.obs_dim as usize;
    let expected = h_len + 4 * values;
    if body.len() != expected {
        return Err(FrameError::Size {
            kind: k.name(),
            got: body.len(),
            expected,
        });
    }
    Ok((header, floats(&body[h_len..])))
}

/// Weights from a frame body: the header and the parameters, checked against the run's size.
pub fn weights(body: &[u8], shapes: &Shapes) -> Result<(WeightsHeader, Vec<f32>), FrameError> {
    let k = Kind::Weights;
    let h_len = size_of::<WeightsHeader>();
    let expected = h_len + 4 * shapes.n_params as usize;
    if body.len() != expected {
        return Err(FrameError::Size {
            kind: k.name(),
            got: body.len(),
            expected,
        });
    }
    let header: WeightsHeader = read_record(&body[..h_len], k)?;
    if header.n_params != shapes.n_params {
        return Err(FrameError::Field {
            kind: k.name(),
            what: format!(
                "n_params {} (the run's is {})",
                header.n_params, shapes.n_params
            ),
        });
    }
    Ok((header, floats(&body[h_len..])))
}

/// A fixed-size record (counters, pace, acks, run info) from a frame body.
pub fn fixed<T: Signed>(body: &[u8], kind: Kind) -> Result<T, FrameError> {
    read_record(body, kind)
}

/// Receipts from a frame body, with `len` in range.
pub fn acks(body: &[u8]) -> Result<Acks, FrameError> {
    let a: Acks = fixed(body, Kind::Acks)?;
    if a.len as usize > MAX_ACKS {
        return Err(FrameError::Field {
            kind: Kind::Acks.name(),
            what: format!("len {} above {MAX_ACKS}", a.len),
        });
    }
    Ok(a)
}

/// A counters record from a frame body; an actor's id must be below `max_actors`.
pub fn counters(body: &[u8], shapes: &Shapes) -> Result<Counters, FrameError> {
    let c: Counters = fixed(body, Kind::Counters)?;
    if c.role == navfleet_protocol::role::ACTOR && c.id >= shapes.max_actors {
        return Err(FrameError::Field {
            kind: Kind::Counters.name(),
            what: format!(
                "actor id {} not below run.max_actors = {}",
                c.id, shapes.max_actors
            ),
        });
    }
    Ok(c)
}

/// A stop frame's body: empty (a stop is its kind alone; anything else is not a stop).
pub fn stop(body: &[u8]) -> Result<(), FrameError> {
    if body.is_empty() {
        Ok(())
    } else {
        Err(FrameError::Size {
            kind: Kind::Stop.name(),
            got: body.len(),
            expected: 0,
        })
    }
}

/// The pacing level from a frame body.
pub fn pace(body: &[u8]) -> Result<Pace, FrameError> {
    fixed(body, Kind::Pace)
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfleet_protocol::{TransitionMeta, PROTOCOL_VERSION};

    const SHAPES: Shapes = Shapes {
        obs_dim: 3,
        n_params: 5,
        max_actors: 4,
    };

    fn head(kind: Kind) -> Head {
        Head {
            kind,
            protocol_version: PROTOCOL_VERSION,
            host: 2,
            run: 77,
            seq: 9,
        }
    }

    fn batch(len: u32) -> (TransitionBatchHeader, Vec<f32>) {
        let mut h = TransitionBatchHeader {
            actor_id: 3,
            obs_dim: 3,
            len,
            batch_seq: 41,
            ..Default::default()
        };
        h.meta[0] = TransitionMeta {
            seq: 5,
            action: 2,
            reward: 0.5,
            ..Default::default()
        };
        let payload = (0..2 * len * 3).map(|i| i as f32 * 0.25).collect();
        (h, payload)
    }

    #[test]
    fn a_transition_batch_round_trips_through_a_frame() {
        let (h, payload) = batch(2);
        let f = encode(
            &head(Kind::Transitions),
            &[record_bytes(&h), float_bytes(&payload)],
        );
        let (got, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        assert_eq!(got, head(Kind::Transitions));
        let (h2, p2) = transitions(body, &SHAPES).unwrap();
        assert_eq!(record_bytes(&h2), record_bytes(&h));
        assert_eq!(p2, payload);
    }

    #[test]
    fn weights_and_fixed_records_round_trip() {
        let w = WeightsHeader {
            version: 12,
            n_params: 5,
            ..Default::default()
        };
        let params = [1.0f32, -2.0, 3.5, 0.0, 9.0];
        let f = encode(
            &head(Kind::Weights),
            &[record_bytes(&w), float_bytes(&params)],
        );
        let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        let (w2, p2) = weights(body, &SHAPES).unwrap();
        assert_eq!((w2.version, p2.as_slice()), (12, &params[..]));
        let p = Pace {
            env_steps_allowed: 1234,
            ..Default::default()
        };
        let f = encode(&head(Kind::Pace), &[record_bytes(&p)]);
        let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        assert_eq!(pace(body).unwrap(), p);
    }

    #[test]
    fn outgoing_frames_number_each_stream_from_zero() {
        let mut out = Outgoing::new(2, 77);
        let seq = |f: Vec<u8>| decode(&f, 77, PROTOCOL_VERSION).unwrap().0.seq;
        assert_eq!(seq(out.frame(Kind::Pace, &[])), 0);
        assert_eq!(seq(out.frame(Kind::Pace, &[])), 1);
        assert_eq!(seq(out.frame(Kind::Acks, &[])), 0, "its own stream");
        let (h, _) = decode(&out.frame(Kind::Stop, &[]), 77, PROTOCOL_VERSION).unwrap();
        assert_eq!((h.host, h.run, h.kind), (2, 77, Kind::Stop));
    }

    /// The head's reserved bytes must be zero: a frame with any other value there was once
    /// accepted, and re-encoding it gave other bytes than had arrived (found by fuzzing the
    /// decoder). Refusing them keeps every accepted head exactly what was sent and leaves the
    /// bytes free for a later format.
    #[test]
    fn a_frame_with_nonzero_reserved_head_bytes_is_refused() {
        let good = encode(&head(Kind::Pace), &[record_bytes(&Pace::default())]);
        assert!(decode(&good, 77, PROTOCOL_VERSION).is_ok());
        for at in [7, 36, 37, 38, 39] {
            let mut bad = good.clone();
            bad[at] = 1;
            let e = decode(&bad, 77, PROTOCOL_VERSION).unwrap_err();
            assert_eq!(e, FrameError::Reserved { at, value: 1 });
            assert!(
                e.to_string().contains(&format!("reserved head byte {at}")),
                "{e}"
            );
        }
    }

    /// Every malformed frame is refused with an error naming what was wrong.
    #[test]
    fn malformed_frames_are_refused_by_name() {
        let (h, payload) = batch(2);
        let good = encode(
            &head(Kind::Transitions),
            &[record_bytes(&h), float_bytes(&payload)],
        );
        let check = |f: &[u8]| decode(f, 77, PROTOCOL_VERSION).map(|_| ());
        assert_eq!(check(&good[..10]), Err(FrameError::Short(10)));
        let mut bad = good.clone();
        bad[0] ^= 0xff;
        assert!(matches!(check(&bad), Err(FrameError::Magic(_))));
        let mut bad = good.clone();
        bad[4] = 9;
        assert!(matches!(check(&bad), Err(FrameError::WireVersion { .. })));
        let mut bad = good.clone();
        bad[6] = 200;
        assert_eq!(check(&bad), Err(FrameError::Kind(200)));
        assert!(matches!(
            decode(&good, 78, PROTOCOL_VERSION),
            Err(FrameError::Run {
                got: 77,
                expected: 78
            })
        ));
        assert!(matches!(
            decode(&good, 77, PROTOCOL_VERSION + 1),
            Err(FrameError::Protocol { .. })
        ));
        // A truncated body, and one with bytes appended.
        assert!(matches!(
            check(&good[..good.len() - 4]),
            Err(FrameError::BodyLen { .. })
        ));
        // A header whose len does not match the floats that follow.
        let (mut h3, _) = batch(2);
        h3.len = 3;
        let f = encode(
            &head(Kind::Transitions),
            &[record_bytes(&h3), float_bytes(&payload)],
        );
        let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        assert!(matches!(
            transitions(body, &SHAPES),
            Err(FrameError::Size { .. })
        ));
        // Out-of-range fields.
        for (mutate, word) in [
            (
                Box::new(|h: &mut TransitionBatchHeader| h.len = 0) as Box<dyn Fn(&mut _)>,
                "len",
            ),
            (
                Box::new(|h: &mut TransitionBatchHeader| h.obs_dim = 4),
                "obs_dim",
            ),
            (
                Box::new(|h: &mut TransitionBatchHeader| h.actor_id = 4),
                "actor_id",
            ),
        ] {
            let (mut h4, p4) = batch(2);
            mutate(&mut h4);
            let f = encode(
                &head(Kind::Transitions),
                &[record_bytes(&h4), float_bytes(&p4)],
            );
            let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
            let e = transitions(body, &SHAPES).unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
        // Weights of another size.
        let w = WeightsHeader {
            n_params: 4,
            ..Default::default()
        };
        let f = encode(
            &head(Kind::Weights),
            &[record_bytes(&w), float_bytes(&[0.0; 4])],
        );
        let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        assert!(matches!(
            weights(body, &SHAPES),
            Err(FrameError::Size { .. })
        ));
        // A fixed record of the wrong size.
        let f = encode(&head(Kind::Pace), &[&[0u8; 7]]);
        let (_, body) = decode(&f, 77, PROTOCOL_VERSION).unwrap();
        assert!(matches!(pace(body), Err(FrameError::Size { .. })));
    }
}

/// Property tests: every head field that decoding checks refuses any other value by name, and
/// every payload type comes out of a frame exactly as it went in.
#[cfg(test)]
mod props {
    use super::*;
    use navfleet_protocol::PROTOCOL_VERSION;
    use proptest::prelude::*;
    use zerocopy::FromBytes;

    const RUN: u64 = 0x0123_4567_89ab_cdef;
    const SHAPES: Shapes = Shapes {
        obs_dim: 3,
        n_params: 5,
        max_actors: 4,
    };
    const KINDS: [Kind; 7] = [
        Kind::Transitions,
        Kind::Counters,
        Kind::Weights,
        Kind::Pace,
        Kind::Acks,
        Kind::RunInfo,
        Kind::Stop,
    ];

    /// A record of `T` from `bytes` (cycled to its size): every bit pattern is one.
    fn record<T: FromBytes>(bytes: &[u8]) -> T {
        let b: Vec<u8> = bytes.iter().copied().cycle().take(size_of::<T>()).collect();
        T::read_from_bytes(&b).expect("exact size")
    }

    /// The body of a valid frame of `kind` whose record bytes come from `bytes`.
    fn body(kind: Kind, bytes: &[u8], len: u32) -> Vec<u8> {
        match kind {
            Kind::Transitions => {
                let mut h: TransitionBatchHeader = record(bytes);
                h.len = len;
                h.obs_dim = SHAPES.obs_dim;
                h.actor_id %= SHAPES.max_actors;
                let p: Vec<f32> = (0..2 * len * SHAPES.obs_dim)
                    .map(|i| f32::from_bits(i.wrapping_mul(0x9e37_79b9)))
                    .collect();
                [record_bytes(&h), float_bytes(&p)].concat()
            }
            Kind::Weights => {
                let mut h: WeightsHeader = record(bytes);
                h.n_params = SHAPES.n_params;
                [
                    record_bytes(&h),
                    float_bytes(&[1.5, -2.0, f32::NAN, 0.0, 7.0]),
                ]
                .concat()
            }
            Kind::Counters => {
                let mut c: Counters = record(bytes);
                c.id %= SHAPES.max_actors;
                record_bytes(&c).to_vec()
            }
            Kind::Acks => {
                let mut a: Acks = record(bytes);
                a.len %= MAX_ACKS as u32 + 1;
                record_bytes(&a).to_vec()
            }
            Kind::Pace => record_bytes(&record::<Pace>(bytes)).to_vec(),
            Kind::RunInfo => record_bytes(&record::<RunInfo>(bytes)).to_vec(),
            Kind::Stop => Vec::new(),
        }
    }

    /// The record bytes (and payload) a frame body parses to, as the receiving bridge parses it.
    fn parsed(kind: Kind, body: &[u8]) -> Result<Vec<u8>, FrameError> {
        Ok(match kind {
            Kind::Transitions => {
                let (h, p) = transitions(body, &SHAPES)?;
                [record_bytes(&h), float_bytes(&p)].concat()
            }
            Kind::Weights => {
                let (h, p) = weights(body, &SHAPES)?;
                [record_bytes(&h), float_bytes(&p)].concat()
            }
            Kind::Counters => record_bytes(&counters(body, &SHAPES)?).to_vec(),
            Kind::Acks => record_bytes(&acks(body)?).to_vec(),
            Kind::Pace => record_bytes(&pace(body)?).to_vec(),
            Kind::RunInfo => record_bytes(&fixed::<RunInfo>(body, Kind::RunInfo)?).to_vec(),
            Kind::Stop => {
                stop(body)?;
                Vec::new()
            }
        })
    }

    fn frame(kind: Kind, bytes: &[u8], len: u32, host: u32, seq: u64) -> Vec<u8> {
        let head = Head {
            kind,
            protocol_version: PROTOCOL_VERSION,
            host,
            run: RUN,
            seq,
        };
        encode(&head, &[&body(kind, bytes, len)])
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn every_payload_type_round_trips_through_a_frame(
            k in 0..KINDS.len(),
            bytes in proptest::collection::vec(any::<u8>(), 1..64),
            len in 1u32..=MAX_BATCH as u32,
            host: u32,
            seq: u64,
        ) {
            let kind = KINDS[k];
            let f = frame(kind, &bytes, len, host, seq);
            let (head, got) = decode(&f, RUN, PROTOCOL_VERSION).expect("a valid frame decodes");
            prop_assert_eq!((head.kind, head.host, head.seq, head.run), (kind, host, seq, RUN));
            prop_assert_eq!(parsed(kind, got).expect("a valid body parses"), body(kind, &bytes, len));
        }

        /// Flipping bits of any byte of a checked head field gives the error that names that
        /// field. (`host` and `seq` take any value here: the learner host's bridge checks the
        /// host against its allocation, and a sequence gap is a counted loss, not a refusal.)
        #[test]
        fn a_changed_head_field_is_refused_by_name(
            k in 0..KINDS.len(),
            field in 0usize..7,
            pick: usize,
            flip in 1u8..=255,
            bytes in proptest::collection::vec(any::<u8>(), 1..16),
        ) {
            let kind = KINDS[k];
            let mut f = frame(kind, &bytes, 2, 1, 9);
            // (byte range, the field's name in the refusal)
            let fields: [(std::ops::Range<usize>, &str); 7] = [
                (0..4, "magic"),
                (4..6, "format version"),
                (6..7, "kind"),
                (7..8, "reserved"),
                (8..12, "protocol version"),
                (16..24, "run"),
                (32..40, "body"),
            ];
            let (range, name) = fields[field].clone();
            let at = range.start + pick % range.len();
            if kind == Kind::RunInfo && name == "run" {
                // The run announcement is how a joining bridge learns the run (the caller checks it).
                return Ok(());
            }
            f[at] ^= flip;
            if name == "kind" && Kind::from_u8(f[6]).is_some() {
                // Another valid kind: that kind's body check refuses what this body is.
                let (head, got) = decode(&f, RUN, PROTOCOL_VERSION).expect("head still valid");
                prop_assert!(parsed(head.kind, got).is_err(), "{:?} body taken as {:?}", kind, head.kind);
                return Ok(());
            }
            let e = decode(&f, RUN, PROTOCOL_VERSION).expect_err("a changed head field is refused");
            let ok = matches!(
                (name, &e),
                ("magic", FrameError::Magic(_))
                    | ("format version", FrameError::WireVersion { .. })
                    | ("kind", FrameError::Kind(_))
                    | ("reserved", FrameError::Reserved { .. })
                    | ("protocol version", FrameError::Protocol { .. })
                    | ("run", FrameError::Run { .. })
                    | ("body", FrameError::BodyLen { .. } | FrameError::Reserved { .. })
            );
            prop_assert!(ok, "byte {} ({}) changed: refused as {:?}", at, name, e);
            prop_assert!(e.to_string().contains(name) || name == "body" || name == "magic", "{}", e);
        }
    }
}
