//! What navfleet's fuzz targets share: the input convention (a mode byte, then either raw bytes
//! for the parser or an `arbitrary` description of a valid-looking input), byte mutations, and
//! the run every target checks against.
//!
//! Why two modes: raw bytes are what a peer or a file really sends, and the committed seeds of
//! that mode are valid inputs libFuzzer mutates; but a MAC, a checksum or a length field stops
//! almost every random mutation at the first check. The structured mode builds an input that
//! passes those checks (signing it, checksumming it, getting its lengths right) and then breaks
//! one or more fields on purpose, so the checks behind them are reached too.

use arbitrary::{Result, Unstructured};

/// How a target reads its input: the first byte picks the mode, the rest is its data.
#[derive(Debug)]
pub enum Mode<'a> {
    /// The parser gets these bytes as they are.
    Raw(&'a [u8]),
    /// A valid-looking input is built from these bytes with `arbitrary`.
    Built(Unstructured<'a>),
}

/// Splits `data` into its mode and data (an even first byte is raw; empty input is raw).
pub fn mode(data: &[u8]) -> Mode<'_> {
    match data.split_first() {
        Some((m, rest)) if m % 2 == 1 => Mode::Built(Unstructured::new(rest)),
        Some((_, rest)) => Mode::Raw(rest),
        None => Mode::Raw(data),
    }
}

/// Applies up to 8 byte edits to `bytes`: an xor at a position, a truncation, or bytes
/// appended. With no edits the built input stays valid, so both sides of every check are
/// reached.
pub fn mutate(u: &mut Unstructured<'_>, bytes: &mut Vec<u8>) -> Result<()> {
    let n = u.int_in_range(0..=8u8)?;
    for _ in 0..n {
        if bytes.is_empty() {
            break;
        }
        match u.int_in_range(0..=5u8)? {
            0..=3 => {
                let at = u.choose_index(bytes.len())?;
                bytes[at] ^= u.int_in_range(1..=255u8)?;
            }
            4 => {
                let keep = u.choose_index(bytes.len())?;
                bytes.truncate(keep);
            }
            _ => {
                let extra: Vec<u8> = u.arbitrary()?;
                bytes.extend_from_slice(&extra[..extra.len().min(64)]);
            }
        }
    }
    Ok(())
}

/// A value that is usually `valid` and sometimes anything.
pub fn mostly<T>(u: &mut Unstructured<'_>, valid: T) -> Result<T>
where
    T: for<'a> arbitrary::Arbitrary<'a>,
{
    Ok(if u.ratio(7, 8)? {
        valid
    } else {
        u.arbitrary()?
    })
}

/// A value that is usually in `range` and sometimes anything.
pub fn mostly_in<T>(u: &mut Unstructured<'_>, range: std::ops::RangeInclusive<T>) -> Result<T>
where
    T: arbitrary::unstructured::Int + for<'a> arbitrary::Arbitrary<'a>,
{
    Ok(if u.ratio(7, 8)? {
        u.int_in_range(range)?
    } else {
        u.arbitrary()?
    })
}

/// The run secret every target signs and checks with.
pub fn key() -> navfleet_protocol::RunKey {
    navfleet_protocol::RunKey::from_bytes([7; navfleet_protocol::auth::SECRET_LEN])
}

/// `n` arbitrary floats (any bit pattern: NaN, infinities, subnormals).
pub fn floats(u: &mut Unstructured<'_>, n: usize) -> Result<Vec<f32>> {
    (0..n)
        .map(|_| {
            Ok(if u.ratio(1, 4)? {
                f32::from_bits(u.arbitrary()?)
            } else {
                u.int_in_range(-1000i32..=1000)? as f32 / 100.0
            })
        })
        .collect()
}

/// The run id the bridge-frame target serves.
pub const RUN: u64 = 0x5eed_0000_0000_0077;
/// The record shapes the bridge-frame target checks against.
pub const SHAPES: navfleet_bridge::frame::Shapes = navfleet_bridge::frame::Shapes {
    obs_dim: 3,
    n_params: 5,
    max_actors: 4,
};
/// The learner's config hash in the transition-batch target.
pub const CONFIG_HASH: u64 = 0xc0ff_ee00_1234_5678;
/// The learner's bounds in the transition-batch target.
pub const BOUNDS: navfleet_core::ingest::IngestBounds = navfleet_core::ingest::IngestBounds {
    obs_dim: 4,
    n_actions: 5,
    max_actors: 3,
    num_envs: 2,
    max_abs_value: 1e6,
    continuous: false,
};

/// A record of type `T` from the input's next bytes, zero-filled where the input runs out (every
/// bit pattern is a valid record: `FromBytes`), so a short input still builds one.
pub fn record<T: zerocopy::FromBytes>(u: &mut Unstructured<'_>) -> Result<T> {
    let mut buf = vec![0u8; size_of::<T>()];
    u.fill_buffer(&mut buf)?;
    Ok(T::read_from_bytes(&buf).expect("exact size"))
}

/// The run the checkpoint target loads files for: the embedded default with a small network,
/// so a checkpoint is a few kilobytes and libFuzzer mutates its structure, not a megabyte of
/// weights.
pub fn checkpoint_config() -> navfleet_core::config::RunConfig {
    let mut c = navfleet_core::config::RunConfig::embedded_default().expect("the default parses");
    c.apply_overrides(&["learner.network.hidden=[16, 16]".to_string()])
        .expect("a valid override");
    c
}
