//! The parts of the checkpoint format that both the learner (which writes and resumes
//! checkpoints with libtorch) and the tools without libtorch (`launcher eval`, export, the
//! Python `Policy.load`) must agree on: the format version, the metadata keys, and the checksum
//! that a loaded file must match.

use crate::seed::fnv1a64;

/// Checkpoint format version (metadata key [`KEY_FORMAT`]). Format 2 added [`KEY_CHECKSUM`]
/// (format-1 checkpoints of earlier revisions are refused by name: without a checksum a flipped
/// bit in a weight would go unnoticed).
pub const CHECKPOINT_FORMAT: u32 = 2;
/// Metadata key of the format version.
pub const KEY_FORMAT: &str = "navfleet.format";
/// Metadata key of the JSON metadata (layout, counters, learner config).
pub const KEY_META: &str = "navfleet.meta";
/// Metadata key of [`model_checksum`], in hexadecimal.
pub const KEY_CHECKSUM: &str = "navfleet.checksum";

/// FNV-1a over the metadata JSON and every tensor (by name, in name order): what
/// [`KEY_CHECKSUM`] holds.
pub fn model_checksum<'a>(
    meta_json: &str,
    tensors: impl Iterator<Item = (&'a str, &'a [u8])>,
) -> u64 {
    let mut t: Vec<(&str, &[u8])> = tensors.collect();
    t.sort_by(|a, b| a.0.cmp(b.0));
    let mut buf = Vec::with_capacity(
        meta_json.len() + t.iter().map(|x| x.0.len() + x.1.len() + 1).sum::<usize>(),
    );
    buf.extend_from_slice(meta_json.as_bytes());
    for (name, bytes) in t {
        buf.extend_from_slice(name.as_bytes());
        buf.push(0);
        buf.extend_from_slice(bytes);
    }
    fnv1a64(&buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checksum_covers_names_order_free_and_every_byte() {
        let a = model_checksum("{}", [("w", &[1u8, 2][..]), ("b", &[3u8][..])].into_iter());
        let b = model_checksum("{}", [("b", &[3u8][..]), ("w", &[1u8, 2][..])].into_iter());
        assert_eq!(a, b, "tensor order does not matter");
        let c = model_checksum("{}", [("w", &[1u8, 3][..]), ("b", &[3u8][..])].into_iter());
        assert_ne!(a, c, "a changed byte changes it");
        let d = model_checksum("{ }", [("w", &[1u8, 2][..]), ("b", &[3u8][..])].into_iter());
        assert_ne!(a, d, "so does the metadata");
    }
}
