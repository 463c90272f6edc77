//! Choosing the learner's matmul precision for a run: `learner.precision = "auto"` picks bf16
//! mixed precision only on a CPU that computes bf16 natively and only where a short measurement
//! of this run's network and batch finds it faster; the choice is written once per run
//! (`precision.json`) and every later learner of the run (restarts, resumes) keeps it.
//!
//! Why measure rather than decide from the CPU's features alone: bf16 pays where the matmuls
//! dominate an update (wide layers, large batches) and not where the update is a few small
//! kernels' launch overheads; on the machines navfleet was measured on, bf16 mixed ran the
//! 3 x 256 DQN loop 1.65x faster at batch 128 with AVX512_BF16, and at 9% of fp32 without it
//! (docs/benchmarks.md, "Learner precision"). Why keep it per run: a restarted learner that
//! re-measured could flip precision mid-run on a noisy machine, and a run's figures should come
//! from one precision.

use std::path::Path;
use std::time::Instant;

use navfleet_core::config::{Algo, LearnerConfig, Precision};
use navfleet_core::cpu::{Cpu, PrecisionChoice};
use navfleet_core::policy::NetworkLayout;
use tch::{Kind, Tensor};
use thiserror::Error;

use crate::adam::{clip_grad_norm, FlatAdam};
use crate::net::{NetError, TchNet};

/// The file in the run directory that holds the run's [`PrecisionChoice`].
pub const FILE: &str = "precision.json";

/// How much faster bf16 mixed must measure for `auto` to choose it: below this, the gain is
/// within the measurement's noise and not worth bf16's rounding.
pub const MIN_SPEEDUP: f64 = 1.10;

/// Measurement rounds (fp32 and bf16 alternate, each round's order swapped, medians compared).
const ROUNDS: usize = 4;

/// Timed updates per precision and round, after one untimed warm-up update.
const UPDATES: usize = 6;

/// Errors choosing or storing the precision.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PrecisionError {
    /// Building the measurement's network failed.
    #[error("building the network to measure precision on: {0}")]
    Net(#[from] NetError),
    /// `precision.json` could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// The batch one update trains on: DQN's minibatch, A2C's `[T, B]` segments, PPO's minibatch.
fn update_batch(cfg: &LearnerConfig) -> usize {
    match cfg.algo {
        Algo::Dqn => cfg.dqn.batch_size,
        Algo::A2c => cfg.a2c.n_steps * cfg.a2c.batch_segments,
        // One minibatch: what each forward and backward pass of PPO sees.
        Algo::Ppo => cfg.ppo.rollout_len() / cfg.ppo.minibatches,
    }
}

/// The run's choice: the one in `run_dir/precision.json` if an earlier learner of this run made
/// it for the same `learner.precision`, else a new one ([`choose`]), written there atomically.
/// Returns the choice and whether it was kept from the file.
pub fn load_or_choose(
    run_dir: &Path,
    cfg: &LearnerConfig,
    layout: &NetworkLayout,
    cpu: &Cpu,
) -> Result<(PrecisionChoice, bool), PrecisionError> {
    let path = run_dir.join(FILE);
    if let Some(kept) = std::fs::read(&path)
        .ok()
        .and_then(|b| serde_json::from_slice::<PrecisionChoice>(&b).ok())
        .filter(|c| c.requested == cfg.precision && c.chosen != Precision::Auto)
    {
        return Ok((kept, true));
    }
    let c = choose(cfg, layout, cpu)?;
    let mut bytes = serde_json::to_vec_pretty(&c).expect("a precision choice serialises");
    bytes.push(b'\n');
    navfleet_core::fsutil::write_atomic(&path, &bytes).map_err(|source| PrecisionError::Write {
        path: path.display().to_string(),
        source,
    })?;
    Ok((c, false))
}

/// Decides the precision for `cfg` on `cpu`, measuring only where `auto` meets a CPU with
/// native bf16.
pub fn choose(
    cfg: &LearnerConfig,
    layout: &NetworkLayout,
    cpu: &Cpu,
) -> Result<PrecisionChoice, PrecisionError> {
    let made = |chosen, reason: String, speeds: Option<(f64, f64)>| PrecisionChoice {
        requested: cfg.precision,
        chosen,
        reason,
        fp32_updates_per_s: speeds.map(|s| s.0),
        bf16_updates_per_s: speeds.map(|s| s.1),
        cpu_features: cpu.features.clone(),
    };
    Ok(match cfg.precision {
        Precision::Fp32 => made(Precision::Fp32, "configured".into(), None),
        Precision::Bf16Mixed if cpu.native_bf16() => {
            made(Precision::Bf16Mixed, "configured".into(), None)
        }
        Precision::Bf16Mixed => made(
            Precision::Bf16Mixed,
            "configured, on a CPU without native bf16 (no AVX512_BF16 or AMX-BF16): its bf16 \
             matmuls are converted in software, measured at about a tenth of fp32's speed"
                .into(),
            None,
        ),
        Precision::Auto if !cpu.native_bf16() => made(
            Precision::Fp32,
            "auto: this CPU has no native bf16 (AVX512_BF16 or AMX-BF16)".into(),
            None,
        ),
        Precision::Auto => {
            let batch = update_batch(cfg);
            let (f, b) = measure(layout, batch, ROUNDS, UPDATES)?;
            let ratio = b / f;
            if ratio >= MIN_SPEEDUP {
                made(
                    Precision::Bf16Mixed,
                    format!(
                        "auto: native bf16, and bf16 mixed measured {ratio:.2}x fp32 on this \
                         network at batch {batch}"
                    ),
                    Some((f, b)),
                )
            } else {
                made(
                    Precision::Fp32,
                    format!(
                        "auto: native bf16, but bf16 mixed measured only {ratio:.2}x fp32 on this \
                         network at batch {batch} (below {MIN_SPEEDUP}x)"
                    ),
                    Some((f, b)),
                )
            }
        }
    })
}

/// Updates/s of `layout` at `batch` in fp32 and in bf16 mixed precision: each update is an
/// online forward and backward pass, a no-grad forward pass of a second network (DQN's target,
/// A2C's bootstrap) and an Adam step, like the algorithms' own. Medians over `rounds`, the two
/// precisions alternating.
pub fn measure(
    layout: &NetworkLayout,
    batch: usize,
    rounds: usize,
    updates: usize,
) -> Result<(f64, f64), PrecisionError> {
    let mut rates = [Vec::new(), Vec::new()];
    let mut nets = Vec::new();
    for p in [Precision::Fp32, Precision::Bf16Mixed] {
        let mut online = TchNet::new(layout, 1)?;
        let mut other = TchNet::new(layout, 2)?;
        online.set_precision(p);
        other.set_precision(p);
        nets.push((online, other, FlatAdam::new(layout.n_params(), 1e-4, 1e-8)));
    }
    let b = batch as i64;
    let obs = Tensor::rand([b, layout.obs_dim as i64], (Kind::Float, tch::Device::Cpu));
    let next = Tensor::rand([b, layout.obs_dim as i64], (Kind::Float, tch::Device::Cpu));
    for r in 0..rounds.max(1) {
        let order: [usize; 2] = if r % 2 == 0 { [0, 1] } else { [1, 0] };
        for k in order {
            let (online, other, adam) = &mut nets[k];
            let mut one = || {
                let y = tch::no_grad(|| other.forward(&next, &[]).primary);
                let loss = (online.forward(&obs, &[]).primary - y)
                    .square()
                    .mean(Kind::Float);
                online.params_mut().zero_grad();
                loss.backward();
                let mut grad = online.params().grad();
                clip_grad_norm(&mut grad, 10.0);
                adam.step(online.params_mut(), &grad);
                let _ = loss.double_value(&[]);
            };
            one();
            let t = Instant::now();
            for _ in 0..updates.max(1) {
                one();
            }
            rates[k].push(updates.max(1) as f64 / t.elapsed().as_secs_f64());
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok((median(&mut rates[0]), median(&mut rates[1])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfleet_core::policy::Activation;

    fn cpu(features: &[&str]) -> Cpu {
        Cpu {
            model: "test".into(),
            logical_cores: 2,
            features: features.iter().map(|f| f.to_string()).collect(),
        }
    }

    fn layout() -> NetworkLayout {
        NetworkLayout::mlp_q(12, 5, &[32, 32], &[], Activation::Relu, false).unwrap()
    }

    #[test]
    fn auto_without_native_bf16_is_fp32_without_measuring() {
        let cfg = LearnerConfig::default();
        let c = choose(&cfg, &layout(), &cpu(&["avx2", "avx512f"])).unwrap();
        assert_eq!(c.chosen, Precision::Fp32);
        assert_eq!(c.fp32_updates_per_s, None, "{c:?}");
        assert!(c.reason.contains("no native bf16"), "{}", c.reason);
    }

    #[test]
    fn auto_with_native_bf16_measures_both_and_names_the_ratio() {
        let cfg = LearnerConfig::default();
        let c = choose(&cfg, &layout(), &cpu(&["avx512f", "avx512_bf16"])).unwrap();
        let (f, b) = (c.fp32_updates_per_s.unwrap(), c.bf16_updates_per_s.unwrap());
        assert!(f > 0.0 && b > 0.0, "{c:?}");
        // Whichever it picked, it follows the measured ratio and the threshold.
        let want = if b / f >= MIN_SPEEDUP {
            Precision::Bf16Mixed
        } else {
            Precision::Fp32
        };
        assert_eq!(c.chosen, want, "{c:?}");
        assert!(c.reason.contains("measured"), "{}", c.reason);
    }

    #[test]
    fn configured_precisions_are_kept_and_the_slow_case_is_said() {
        let mut cfg = LearnerConfig {
            precision: Precision::Bf16Mixed,
            ..Default::default()
        };
        let c = choose(&cfg, &layout(), &cpu(&["avx2"])).unwrap();
        assert_eq!(c.chosen, Precision::Bf16Mixed);
        assert!(c.reason.contains("without native bf16"), "{}", c.reason);
        cfg.precision = Precision::Fp32;
        let c = choose(&cfg, &layout(), &cpu(&["avx512_bf16"])).unwrap();
        assert_eq!(
            (c.chosen, c.reason.as_str()),
            (Precision::Fp32, "configured")
        );
    }

    #[test]
    fn a_run_keeps_its_first_choice_until_the_setting_changes() {
        let dir = navfleet_tests_dir("keep");
        let mut cfg = LearnerConfig::default();
        let plain = cpu(&["avx2"]);
        let (first, kept) = load_or_choose(&dir, &cfg, &layout(), &plain).unwrap();
        assert!(!kept);
        assert_eq!(first.chosen, Precision::Fp32);
        // A later learner of the run, even on a CPU that would choose otherwise, keeps it.
        let bf = cpu(&["avx512_bf16"]);
        let (again, kept) = load_or_choose(&dir, &cfg, &layout(), &bf).unwrap();
        assert!(kept);
        assert_eq!(again, first);
        // A different setting is a new choice.
        cfg.precision = Precision::Bf16Mixed;
        let (changed, kept) = load_or_choose(&dir, &cfg, &layout(), &bf).unwrap();
        assert!(!kept);
        assert_eq!(changed.chosen, Precision::Bf16Mixed);
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn navfleet_tests_dir(tag: &str) -> std::path::PathBuf {
        let d =
            std::env::temp_dir().join(format!("navfleet-precision-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}
