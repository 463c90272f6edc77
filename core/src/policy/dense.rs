//! The batched dense layer of the pure-Rust forward pass: weights packed once (when a policy is
//! built from new weights) into the panel layout the kernel streams, activations kept in the
//! sample-interleaved layout the kernel reads and writes, bias and activation fused into the
//! kernel, and the kernel compiled for the CPU's widest vectors, chosen at run time.
//!
//! Why not a general GEMM: the actors' products are small and the same weights are used for
//! thousands of calls, so the general routine's per-call packing of the weight matrix and a
//! separate pass each for the bias and the activation cost about as much as the arithmetic
//! (measured with `forward-bench`, docs/benchmarks.md "Actor forward pass"). Here the packing
//! happens once per weight update, and every output is written once, finished.
//!
//! Layout: a batch is cut into tiles of `LANES` samples (16 with AVX-512, 8 with AVX2), and a
//! tile stores feature by feature, each feature as one vector of its `LANES` samples
//! ([`Tiles`]). The weights `W [out][in]` are stored transposed in panels of `NR` outputs: panel
//! `p` holds, for each input `i`, the weights of outputs `p*NR .. p*NR+NR` (zero-padded past
//! `out`). The kernel keeps `NR` output vectors (one per output, across the tile's samples) in
//! registers and, for every input, adds that input's sample vector times each output's
//! broadcast weight. Its result is already the next layer's input layout, so a batch is
//! interleaved once on its way in and once on its way out (`forward.rs` keeps the tiles from
//! the trunk to the heads), not at every layer.
//!
//! Numerics: each output is `bias + sum_i x_i w_i` accumulated in input order with fused
//! multiply-adds, so results differ from nalgebra's product and from libtorch only in rounding
//! (the parity tests' 1e-5). CPUs without AVX2 (and other architectures) keep nalgebra's
//! product, which has kernels for them (`forward.rs`).

use super::layout::Activation;

/// The instruction set the kernel was compiled for, detected once per policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F with FMA: tiles of 16 samples.
    Avx512,
    /// AVX2 with FMA: tiles of 8 samples.
    Avx2,
    /// Neither (or not x86-64): nalgebra's general product.
    Baseline,
}

impl Isa {
    /// The widest kernel this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Lower-case name for benchmarks and logs.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Baseline => "baseline",
        }
    }

    /// True if this CPU can run kernels compiled for `self`.
    pub fn available(self) -> bool {
        match (self, Isa::detect()) {
            (Isa::Baseline, _) | (Isa::Avx2, Isa::Avx2 | Isa::Avx512) => true,
            (Isa::Avx512, d) => d == Isa::Avx512,
            (Isa::Avx2, Isa::Baseline) => false,
        }
    }

    /// Samples per tile: one vector of f32.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Avx512 => 16,
            Isa::Avx2 => 8,
            Isa::Baseline => 1,
        }
    }
}

/// Outputs per panel (accumulator vectors in registers, beside the input vector and the
/// broadcast weight): 16 of AVX-512's 32 registers, 8 of AVX2's 16.
fn panel_width(isa: Isa, n_out: usize) -> usize {
    let wide = match isa {
        Isa::Avx512 => 16,
        _ => 8,
    };
    // A narrow last layer (a Q head of 5 actions) gets a narrower panel, not 11 idle vectors.
    if n_out <= 4 {
        4
    } else if n_out <= 8 {
        8
    } else {
        wide
    }
}

/// A batch in the kernel's layout: `ceil(batch / lanes)` tiles of `n` features, each feature
/// `lanes` consecutive samples; lanes past the batch's end are zero.
#[derive(Debug, Clone)]
pub struct Tiles {
    lanes: usize,
    n: usize,
    batch: usize,
    data: Vec<f32>,
}

impl Tiles {
    /// Interleaves `batch` row-major samples of `n` features.
    pub fn from_rows(x: &[f32], batch: usize, n: usize, lanes: usize) -> Self {
        debug_assert_eq!(x.len(), batch * n);
        let tiles = batch.div_ceil(lanes);
        let mut data = vec![0.0f32; tiles * n * lanes];
        for (b, row) in x.chunks_exact(n).enumerate() {
            let (t, s) = (b / lanes, b % lanes);
            let tile = &mut data[t * n * lanes..(t + 1) * n * lanes];
            for (f, &v) in row.iter().enumerate() {
                tile[f * lanes + s] = v;
            }
        }
        Self {
            lanes,
            n,
            batch,
            data,
        }
    }

    /// The samples back as row-major `[batch][n]`.
    pub fn to_rows(&self) -> Vec<f32> {
        let mut out = vec![0.0f32; self.batch * self.n];
        for (b, row) in out.chunks_exact_mut(self.n).enumerate() {
            let (t, s) = (b / self.lanes, b % self.lanes);
            let tile = &self.data[t * self.n * self.lanes..(t + 1) * self.n * self.lanes];
            for (f, v) in row.iter_mut().enumerate() {
                *v = tile[f * self.lanes + s];
            }
        }
        out
    }

    /// Features per sample.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Samples.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

/// One dense layer packed for the batched kernel.
#[derive(Debug, Clone)]
pub struct PackedDense {
    n_in: usize,
    n_out: usize,
    /// Outputs per panel.
    nr: usize,
    /// `ceil(n_out / nr)` panels of `n_in * nr` weights.
    panels: Vec<f32>,
    /// The bias, zero-padded to `panels * nr`.
    bias: Vec<f32>,
    act: Activation,
    isa: Isa,
}

impl PackedDense {
    /// Packs `w` (row-major `[n_out][n_in]`, as exported) and `b` (`[n_out]`) for the kernel of
    /// `isa`, which must be [`Isa::available`] and not [`Isa::Baseline`] (else `None`).
    pub fn new(
        w: &[f32],
        b: &[f32],
        n_out: usize,
        n_in: usize,
        act: Activation,
        isa: Isa,
    ) -> Option<Self> {
        if isa == Isa::Baseline || !isa.available() {
            return None;
        }
        debug_assert_eq!(w.len(), n_out * n_in);
        debug_assert_eq!(b.len(), n_out);
        let nr = panel_width(isa, n_out);
        let n_panels = n_out.div_ceil(nr);
        let mut panels = vec![0.0f32; n_panels * n_in * nr];
        for o in 0..n_out {
            let (p, j) = (o / nr, o % nr);
            let panel = &mut panels[p * n_in * nr..(p + 1) * n_in * nr];
            for (i, &v) in w[o * n_in..(o + 1) * n_in].iter().enumerate() {
                panel[i * nr + j] = v;
            }
        }
        let mut bias = vec![0.0f32; n_panels * nr];
        bias[..n_out].copy_from_slice(b);
        Some(Self {
            n_in,
            n_out,
            nr,
            panels,
            bias,
            act,
            isa,
        })
    }

    /// Output width.
    pub fn n_out(&self) -> usize {
        self.n_out
    }

    /// The tile width this layer's kernel works on.
    pub fn lanes(&self) -> usize {
        self.isa.lanes()
    }

    /// `y = act(W x + b)` for every sample of `x` (which has this layer's lanes and inputs).
    pub fn forward(&self, x: &Tiles) -> Tiles {
        debug_assert_eq!((x.lanes, x.n), (self.lanes(), self.n_in));
        let lanes = self.lanes();
        let (per_in, per_out) = (self.n_in * lanes, self.n_out * lanes);
        let mut y = vec![0.0f32; x.batch.div_ceil(lanes) * per_out];
        let per_panel = self.n_in * self.nr;
        for (xt, yt) in x.data.chunks_exact(per_in).zip(y.chunks_exact_mut(per_out)) {
            for (p, panel) in self.panels.chunks_exact(per_panel).enumerate() {
                let o0 = p * self.nr;
                let width = self.nr.min(self.n_out - o0);
                let bias = &self.bias[o0..o0 + self.nr];
                let out = &mut yt[o0 * lanes..(o0 + width) * lanes];
                self.tile(panel, bias, xt, out);
            }
        }
        Tiles {
            lanes,
            n: self.n_out,
            batch: x.batch,
            data: y,
        }
    }

    /// One tile times one panel: `out[j][s] = act(bias[j] + sum_i xt[i][s] * panel[i][j])` for
    /// the panel's first `out.len() / lanes` outputs.
    fn tile(&self, panel: &[f32], bias: &[f32], xt: &[f32], out: &mut [f32]) {
        let relu = match self.act {
            Activation::Identity => false,
            Activation::Relu => true,
            Activation::Tanh => {
                // tanh has no vector instruction: the kernel stores the affine map, then this.
                self.tile_affine(panel, bias, xt, out, false);
                for v in out.iter_mut() {
                    *v = v.tanh();
                }
                return;
            }
        };
        self.tile_affine(panel, bias, xt, out, relu);
    }

    fn tile_affine(&self, panel: &[f32], bias: &[f32], xt: &[f32], out: &mut [f32], relu: bool) {
        match (self.isa, self.nr) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY (every x86 arm): `PackedDense::new` keeps an `isa` only where
            // `Isa::available` detected its features (AVX-512F or AVX2, and FMA) on this CPU,
            // which are all its kernel is compiled to use.
            (Isa::Avx512, 16) => unsafe { x86::tile_avx512::<16>(panel, bias, xt, out, relu) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, 8) => unsafe { x86::tile_avx512::<8>(panel, bias, xt, out, relu) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, _) => unsafe { x86::tile_avx512::<4>(panel, bias, xt, out, relu) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, 8) => unsafe { x86::tile_avx2::<8>(panel, bias, xt, out, relu) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, _) => unsafe { x86::tile_avx2::<4>(panel, bias, xt, out, relu) },
            // `new` never packs for the baseline, and non-x86 builds only have the baseline.
            _ => unreachable!("no packed kernel for {:?}", self.isa),
        }
    }
}

/// The x86 kernels, written with the vector intrinsics: left to itself the compiler vectorises
/// such loops with gathers and scatters (measured at a tenth of the nalgebra product). Vectors
/// move in and out of slices through `bytemuck` casts of `[f32; LANES]` arrays, so no raw
/// pointer is read here.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::{
        __m256, __m512, _mm256_fmadd_ps, _mm256_max_ps, _mm256_set1_ps, _mm256_setzero_ps,
        _mm512_fmadd_ps, _mm512_max_ps, _mm512_set1_ps, _mm512_setzero_ps,
    };

    #[target_feature(enable = "avx512f,fma")]
    pub(super) fn tile_avx512<const NR: usize>(
        panel: &[f32],
        bias: &[f32],
        xt: &[f32],
        out: &mut [f32],
        relu: bool,
    ) {
        let mut acc: [__m512; NR] = std::array::from_fn(|j| _mm512_set1_ps(bias[j]));
        let (ws, _) = panel.as_chunks::<NR>();
        let (xs, _) = xt.as_chunks::<16>();
        for (w, x) in ws.iter().zip(xs) {
            let x: __m512 = bytemuck::cast(*x);
            for (a, &wj) in acc.iter_mut().zip(w) {
                *a = _mm512_fmadd_ps(x, _mm512_set1_ps(wj), *a);
            }
        }
        let (out, _) = out.as_chunks_mut::<16>();
        for (o, &a) in out.iter_mut().zip(&acc) {
            *o = bytemuck::cast(if relu {
                _mm512_max_ps(a, _mm512_setzero_ps())
            } else {
                a
            });
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn tile_avx2<const NR: usize>(
        panel: &[f32],
        bias: &[f32],
        xt: &[f32],
        out: &mut [f32],
        relu: bool,
    ) {
        let mut acc: [__m256; NR] = std::array::from_fn(|j| _mm256_set1_ps(bias[j]));
        let (ws, _) = panel.as_chunks::<NR>();
        let (xs, _) = xt.as_chunks::<8>();
        for (w, x) in ws.iter().zip(xs) {
            let x: __m256 = bytemuck::cast(*x);
            for (a, &wj) in acc.iter_mut().zip(w) {
                *a = _mm256_fmadd_ps(x, _mm256_set1_ps(wj), *a);
            }
        }
        let (out, _) = out.as_chunks_mut::<8>();
        for (o, &a) in out.iter_mut().zip(&acc) {
            *o = bytemuck::cast(if relu {
                _mm256_max_ps(a, _mm256_setzero_ps())
            } else {
                a
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed::SplitMix64;

    /// The textbook product in f64, the reference every kernel must match.
    fn reference(
        w: &[f32],
        b: &[f32],
        x: &[f32],
        n_out: usize,
        n_in: usize,
        act: Activation,
    ) -> Vec<f64> {
        let batch = x.len() / n_in;
        let mut y = Vec::with_capacity(batch * n_out);
        for s in 0..batch {
            for o in 0..n_out {
                let mut acc = b[o] as f64;
                for i in 0..n_in {
                    acc += w[o * n_in + i] as f64 * x[s * n_in + i] as f64;
                }
                y.push(match act {
                    Activation::Identity => acc,
                    Activation::Relu => acc.max(0.0),
                    Activation::Tanh => acc.tanh(),
                });
            }
        }
        y
    }

    #[test]
    fn tiles_round_trip_ragged_batches() {
        let x: Vec<f32> = (0..7 * 3).map(|v| v as f32).collect();
        for lanes in [1, 4, 8, 16] {
            assert_eq!(
                Tiles::from_rows(&x, 7, 3, lanes).to_rows(),
                x,
                "lanes {lanes}"
            );
        }
    }

    #[test]
    fn every_kernel_this_cpu_has_matches_the_f64_product_on_ragged_shapes() {
        let mut rng = SplitMix64::new(7);
        let mut u = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.next_f32() * 2.0 - 1.0).collect() };
        let isas: Vec<Isa> = [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .filter(|i| i.available())
            .collect();
        // Shapes around the panel widths (4, 8, 16 outputs) and a ragged last panel; batches of
        // one, ragged tiles and whole tiles.
        for &(n_out, n_in) in &[
            (3, 12),
            (5, 12),
            (8, 3),
            (9, 17),
            (16, 32),
            (33, 256),
            (70, 1),
        ] {
            let (w, b) = (u(n_out * n_in), u(n_out));
            for &batch in &[1, 7, 8, 9, 16, 17, 33] {
                let x = u(batch * n_in);
                for act in [Activation::Identity, Activation::Relu, Activation::Tanh] {
                    let want = reference(&w, &b, &x, n_out, n_in, act);
                    for &isa in &isas {
                        let d = PackedDense::new(&w, &b, n_out, n_in, act, isa).unwrap();
                        let t = Tiles::from_rows(&x, batch, n_in, d.lanes());
                        let got = d.forward(&t).to_rows();
                        assert_eq!(got.len(), want.len());
                        for (k, (&g, &r)) in got.iter().zip(&want).enumerate() {
                            let tol = 1e-5 * (1.0 + r.abs()) * (n_in as f64).sqrt();
                            assert!(
                                (g as f64 - r).abs() <= tol,
                                "{} {n_out}x{n_in} batch {batch} {act:?}: output {k} is {g}, \
                                 want {r}",
                                isa.name()
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_baseline_and_unavailable_kernels_are_not_packed() {
        assert!(PackedDense::new(&[1.0], &[0.0], 1, 1, Activation::Relu, Isa::Baseline).is_none());
        for isa in [Isa::Avx512, Isa::Avx2] {
            let packed = PackedDense::new(&[1.0], &[0.0], 1, 1, Activation::Relu, isa);
            assert_eq!(packed.is_some(), isa.available(), "{isa:?}");
        }
    }
}
