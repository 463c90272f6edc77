//! The CPU this process runs on: model, logical cores and the vector and matrix features that
//! the simulation's, the policy's and libtorch's speed depend on. `run.json` records it, the
//! benchmarks print it, and the learner picks its matmul precision from it.

use serde::{Deserialize, Serialize};

use crate::config::Precision;

/// A machine's CPU.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Cpu {
    /// The first `model name` of /proc/cpuinfo, or "unknown".
    pub model: String,
    /// Logical cores: `processor` entries of /proc/cpuinfo (else what the OS lets this process
    /// use).
    pub logical_cores: usize,
    /// The vector and matrix features the simulation's, the policy's and libtorch's speed depend
    /// on, as /proc/cpuinfo's `flags` name them, those present in [`COMPUTE_FEATURES`]'s order.
    /// The machines differ between sessions (AVX2 only, or AVX-512 with AVX512_BF16), so a
    /// figure is only comparable with one measured on the same features. Absent from the run.json
    /// of older runs.
    #[serde(default)]
    pub features: Vec<String>,
}

/// The CPU features [`Cpu::features`] records, when present.
pub const COMPUTE_FEATURES: &[&str] = &[
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "avx512f",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
];

impl Cpu {
    /// This machine's CPU, from /proc/cpuinfo (model "unknown" and no features where it cannot
    /// be read).
    pub fn detect() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        Self::from_cpuinfo(&info)
    }

    /// Parses the text of /proc/cpuinfo.
    pub fn from_cpuinfo(info: &str) -> Self {
        fn field(l: &str) -> Option<(&str, &str)> {
            l.split_once(':').map(|(k, v)| (k.trim(), v.trim()))
        }
        let model = info
            .lines()
            .filter_map(field)
            .find(|(k, _)| *k == "model name")
            .map(|(_, v)| v.to_string())
            .unwrap_or_else(|| "unknown".into());
        let listed = info
            .lines()
            .filter_map(field)
            .filter(|(k, _)| *k == "processor")
            .count();
        let logical_cores = if listed > 0 {
            listed
        } else {
            std::thread::available_parallelism().map_or(0, |n| n.get())
        };
        let flags: Vec<&str> = info
            .lines()
            .filter_map(field)
            .find(|(k, _)| *k == "flags")
            .map(|(_, v)| v.split_whitespace().collect())
            .unwrap_or_default();
        let features = COMPUTE_FEATURES
            .iter()
            .filter(|f| flags.contains(f))
            .map(|f| f.to_string())
            .collect();
        Self {
            model,
            logical_cores,
            features,
        }
    }

    /// True if /proc/cpuinfo listed `flag` (one of [`COMPUTE_FEATURES`]).
    pub fn has(&self, flag: &str) -> bool {
        self.features.iter().any(|f| f == flag)
    }
}

impl Cpu {
    /// True if the CPU computes bf16 dot products natively (AVX512_BF16 or AMX-BF16); elsewhere
    /// libtorch converts bf16 in software, measured at about a tenth of fp32's speed.
    pub fn native_bf16(&self) -> bool {
        self.has("avx512_bf16") || self.has("amx_bf16")
    }
}

/// The learner's matmul precision for a run and why: written once per run by the first learner
/// (`precision.json` in the run directory), kept by every restart and resume, copied into
/// `run.json` by the launcher.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrecisionChoice {
    /// `learner.precision` as configured.
    pub requested: Precision,
    /// What the learner runs: `fp32` or `bf16_mixed`.
    pub chosen: Precision,
    /// Why, in words (the CPU lacks native bf16; measured N times faster; configured).
    pub reason: String,
    /// Updates/s of the run's network and batch in fp32, where `auto` measured them.
    #[serde(default)]
    pub fp32_updates_per_s: Option<f64>,
    /// The same in bf16 mixed precision.
    #[serde(default)]
    pub bf16_updates_per_s: Option<f64>,
    /// The CPU features the choice was made on ([`Cpu::features`]).
    pub cpu_features: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpuinfo_gives_the_model_the_logical_cores_and_the_compute_features() {
        let info = "processor\t: 0\nmodel name\t: Example CPU @ 2.0GHz\n\
                    flags\t: fpu avx512_bf16 sse4_2 avx2 avx512f amx_tilex\n\n\
                    processor\t: 1\nmodel name\t: Example CPU @ 2.0GHz\n";
        let c = Cpu::from_cpuinfo(info);
        assert_eq!(c.model, "Example CPU @ 2.0GHz");
        assert_eq!(c.logical_cores, 2);
        // The compute features present, in the recorded order; a flag that merely starts like
        // one (`amx_tilex`) is not it.
        assert_eq!(c.features, ["sse4_2", "avx2", "avx512f", "avx512_bf16"]);
        let none = Cpu::from_cpuinfo("");
        assert_eq!(none.model, "unknown");
        assert!(none.logical_cores >= 1);
    }
}
