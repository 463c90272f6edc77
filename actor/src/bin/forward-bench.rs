//! forward-bench: the actors' batched policy forward pass per sample, against the CPU's measured
//! fp32 peak (figures in docs/benchmarks.md, "Actor forward pass").
//!
//! Times, per network and batch size, the packed kernel for each instruction set the CPU has and
//! the general nalgebra product it replaced (the product, then a bias pass and an activation
//! pass), repeats interleaved, medians reported. The peak is a register-only loop of independent
//! fused multiply-adds at the widest vector width, so "% of peak" is what the kernel gets out of
//! the arithmetic units.
//!
//! Examples:
//!   forward-bench                              # 12 -> 3 x 256 -> 5 (the default Q-network)
//!   forward-bench --obs 724 --hidden 512,512,512 --actions 5
//!   forward-bench --batches 1,32,64 --repeats 9

use std::hint::black_box;
use std::time::Instant;

use clap::Parser;
use nalgebra::{DMatrix, DVector};
use navfleet_core::policy::{Activation, Isa, NetworkLayout, Policy};
use navfleet_core::seed::SplitMix64;

#[derive(Debug, Parser)]
#[command(
    about = "The actors' batched forward pass: us per sample and GFLOP/s against the fp32 peak"
)]
struct Args {
    /// Observation width.
    #[arg(long, default_value_t = 12)]
    obs: usize,
    /// Hidden layer widths.
    #[arg(long, value_delimiter = ',', default_value = "256,256,256")]
    hidden: Vec<usize>,
    /// Output width (actions).
    #[arg(long, default_value_t = 5)]
    actions: usize,
    /// Batch sizes (worlds per actor call).
    #[arg(long, value_delimiter = ',', default_value = "1,8,32,64,128")]
    batches: Vec<usize>,
    /// Timed repeats per case (the median is reported).
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Approximate samples per repeat.
    #[arg(long, default_value_t = 100_000)]
    samples: usize,
}

fn main() {
    let a = Args::parse();
    if let Err(e) = run(&a) {
        navfleet_core::elog!("forward-bench: {e:#}");
        std::process::exit(1);
    }
}

/// The forward pass this kernel replaced: nalgebra's general product per layer (it packs both
/// operands on every call), then a pass adding the bias and a pass applying the activation.
struct Nalgebra {
    layers: Vec<(DMatrix<f32>, DVector<f32>, Activation)>,
}

impl Nalgebra {
    fn new(layout: &NetworkLayout, flat: &[f32]) -> Self {
        let t = layout.tensors();
        let layers = layout
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let (wt, bt) = (&t[2 * i], &t[2 * i + 1]);
                (
                    DMatrix::from_row_slice(
                        l.shape[0],
                        l.shape[1],
                        &flat[wt.offset..wt.offset + wt.len],
                    ),
                    DVector::from_column_slice(&flat[bt.offset..bt.offset + bt.len]),
                    l.activation,
                )
            })
            .collect();
        Self { layers }
    }

    fn forward(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        let mut x = DMatrix::from_column_slice(obs.len() / batch, batch, obs);
        for (w, b, act) in &self.layers {
            let mut y = w * &x;
            for mut col in y.column_iter_mut() {
                col += b;
            }
            if *act != Activation::Identity {
                y.apply(|v| *v = act.apply(*v));
            }
            x = y;
        }
        x.as_slice().to_vec()
    }
}

fn run(a: &Args) -> anyhow::Result<()> {
    let layout = NetworkLayout::mlp_q(a.obs, a.actions, &a.hidden, &[], Activation::Relu, false)?;
    let mut rng = SplitMix64::new(1);
    // Weights of PyTorch's default init scale, so activations stay in a realistic range (and
    // about half the ReLU outputs are zero, as in a trained network).
    let t = layout.tensors();
    let mut flat = vec![0.0f32; t.iter().map(|t| t.len).sum()];
    for (i, l) in layout.layers.iter().enumerate() {
        let bound = 1.0 / (l.shape[1] as f32).sqrt();
        for tt in [&t[2 * i], &t[2 * i + 1]] {
            for v in &mut flat[tt.offset..tt.offset + tt.len] {
                *v = (rng.next_f32() * 2.0 - 1.0) * bound;
            }
        }
    }
    let macs: usize = layout.layers.iter().map(|l| l.shape[0] * l.shape[1]).sum();
    let cpu = navfleet_core::cpu::Cpu::detect();
    println!("cpu: {} ({})", cpu.model, cpu.features.join(" "));
    println!(
        "network: {} -> {:?} -> {} ({} multiply-adds per sample)",
        a.obs, a.hidden, a.actions, macs
    );
    let peak = fp32_peak_gflops(a.repeats);
    println!(
        "fp32 peak (register-only fused multiply-adds, {}): {:.1} GFLOP/s",
        Isa::detect().name(),
        peak
    );
    let isas: Vec<Isa> = [Isa::Avx512, Isa::Avx2, Isa::Baseline]
        .into_iter()
        .filter(|i| i.available())
        .collect();
    let old = Nalgebra::new(&layout, &flat);
    let kernels: Vec<(Isa, Policy)> = isas
        .iter()
        .map(|&isa| Ok((isa, Policy::from_flat_with(&layout, &flat, isa)?)))
        .collect::<anyhow::Result<_>>()?;
    println!(
        "{:>6} {:>22} {:>12} {:>10} {:>8} {:>10}",
        "batch", "implementation", "us/sample", "GFLOP/s", "% peak", "vs old"
    );
    for &batch in &a.batches {
        let obs: Vec<f32> = (0..batch * a.obs)
            .map(|_| rng.next_f32() * 2.0 - 1.0)
            .collect();
        let calls = (a.samples / batch).max(10);
        // Interleave the implementations within each repeat so they share the machine's state.
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); kernels.len() + 1];
        for _ in 0..a.repeats {
            times[0].push(time_per_sample(calls, batch, || {
                black_box(old.forward(black_box(&obs), batch));
            }));
            for (k, (_, p)) in kernels.iter().enumerate() {
                times[k + 1].push(time_per_sample(calls, batch, || {
                    black_box(p.forward_batch(black_box(&obs), batch).expect("forward"));
                }));
            }
        }
        let meds: Vec<f64> = times.iter_mut().map(|t| median(t)).collect();
        let names = std::iter::once("nalgebra gemm (old)".to_string()).chain(kernels.iter().map(
            |(isa, _)| {
                if batch == 1 {
                    "dense_single".to_string()
                } else {
                    format!("packed {}", isa.name())
                }
            },
        ));
        for (name, &us) in names.zip(&meds) {
            let gflops = 2.0 * macs as f64 / (us * 1e3);
            println!(
                "{:>6} {:>22} {:>12.3} {:>10.1} {:>7.0}% {:>9.2}x",
                batch,
                name,
                us,
                gflops,
                100.0 * gflops / peak,
                meds[0] / us
            );
        }
    }
    Ok(())
}

/// Microseconds per sample of `calls` calls of `f` (each a batch of `batch`).
fn time_per_sample(calls: usize, batch: usize, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    for _ in 0..calls {
        f();
    }
    t.elapsed().as_secs_f64() * 1e6 / (calls * batch) as f64
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The best of `repeats` timings of a loop of independent fused multiply-adds kept in registers,
/// compiled for the widest vectors this CPU has, in GFLOP/s (2 per multiply-add).
fn fp32_peak_gflops(repeats: usize) -> f64 {
    const ITERS: usize = 20_000_000;
    let mut best = 0.0f64;
    for _ in 0..repeats.max(3) {
        let t = Instant::now();
        let (sum, lanes) = fma_loop(ITERS);
        let s = t.elapsed().as_secs_f64();
        black_box(sum);
        best = best.max(2.0 * (ITERS * lanes) as f64 / s / 1e9);
    }
    best
}

/// Runs the FMA loop at the widest width; returns a checksum and the multiply-adds per iteration.
fn fma_loop(iters: usize) -> (f32, usize) {
    #[cfg(target_arch = "x86_64")]
    match Isa::detect() {
        // SAFETY: each branch calls a function compiled for exactly the features detected.
        Isa::Avx512 => return (unsafe { x86::fma_avx512(iters) }, ACC * 16),
        // SAFETY: as above.
        Isa::Avx2 => return (unsafe { x86::fma_avx2(iters) }, ACC * 8),
        Isa::Baseline => {}
    }
    let mut acc = [1.0f32; ACC];
    let (m, c) = (black_box(0.999_999f32), black_box(1e-7f32));
    for _ in 0..iters {
        for a in &mut acc {
            *a = *a * m + c;
        }
    }
    (acc.iter().sum(), ACC)
}

/// Independent accumulators: enough to cover the FMA latency on both pipes.
const ACC: usize = 12;

/// The peak loops, with the intrinsics (the compiler would vectorise a plain loop with gathers).
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::ACC;
    use std::arch::x86_64::*;
    use std::hint::black_box;

    #[target_feature(enable = "avx512f,fma")]
    pub(super) fn fma_avx512(iters: usize) -> f32 {
        let (m, c) = (
            _mm512_set1_ps(black_box(0.999_999)),
            _mm512_set1_ps(black_box(1e-7)),
        );
        let mut acc = [_mm512_set1_ps(1.0); ACC];
        for _ in 0..iters {
            for a in &mut acc {
                *a = _mm512_fmadd_ps(*a, m, c);
            }
        }
        acc.iter().map(|&a| _mm512_reduce_add_ps(a)).sum()
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn fma_avx2(iters: usize) -> f32 {
        let (m, c) = (
            _mm256_set1_ps(black_box(0.999_999)),
            _mm256_set1_ps(black_box(1e-7)),
        );
        let mut acc = [_mm256_set1_ps(1.0); ACC];
        for _ in 0..iters {
            for a in &mut acc {
                *a = _mm256_fmadd_ps(*a, m, c);
            }
        }
        let mut sum = 0.0;
        for a in acc {
            let v: [f32; 8] = bytemuck::cast(a);
            sum += v.iter().sum::<f32>();
        }
        sum
    }
}
