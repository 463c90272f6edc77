//! tch networks built from a [`NetworkLayout`]: all parameters live in one flat `f32` tensor in
//! the layout's export order, and the forward pass interprets the layout exactly as the actors'
//! nalgebra forward does.
//!
//! Why one flat tensor: export is a single memcpy (weights go out every 10 updates and must
//! cost under 5 % of the update loop, see docs/benchmarks.md), the target-network sync is one `copy_`, and the hand-written Adam (needed
//! because tch's built-in optimizer cannot save its state) runs a handful of element-wise ops
//! over one tensor instead of a loop over 8+ parameter tensors. The per-layer weights are views
//! produced by one `split_with_sizes` per forward, whose backward is a single concatenation, so
//! gradients also arrive as one flat tensor.

use navfleet_core::config::Precision;
use navfleet_core::policy::{
    permutation, Activation, NetworkKind, NetworkLayout, ShuffleMode, Stage,
};
use navfleet_core::seed::SplitMix64;
use tch::{Kind, Tensor};
use thiserror::Error;

/// Errors building a network.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum NetError {
    /// Invalid layout.
    #[error(transparent)]
    Layout(#[from] navfleet_core::policy::LayoutError),
    /// Flat vector length mismatch.
    #[error("flat weights have {found} values, layout needs {expected}")]
    ParamCount {
        /// Required.
        expected: usize,
        /// Given.
        found: usize,
    },
    /// libtorch failed.
    #[error("libtorch call failed")]
    Torch(#[from] tch::TchError),
}

/// Network outputs: `primary` is Q-values, logits or Gaussian means `[B, n_actions]`; `value` is
/// `[B]` for actor-critics; `log_std` is a Gaussian head's `[n_actions]`.
#[derive(Debug)]
pub struct NetOut {
    /// Q-values (Q-networks), logits (categorical actor-critics) or means in unit command
    /// coordinates (Gaussian actor-critics), `[B, n_actions]`.
    pub primary: Tensor,
    /// State values `[B]` (actor-critics only).
    pub value: Option<Tensor>,
    /// The Gaussian head's state-independent log standard deviations `[n_actions]` (fp32, a
    /// view of the parameters, so gradients reach them).
    pub log_std: Option<Tensor>,
}

/// A network whose parameters are one flat tensor.
#[derive(Debug)]
pub struct TchNet {
    layout: NetworkLayout,
    params: Tensor,
    sizes: Vec<i64>,
    shapes: Vec<Vec<i64>>,
    fixed_perm: Option<Tensor>,
    /// Whether the forward pass computes in bf16 (mixed precision); the parameters stay fp32.
    bf16: bool,
}

fn act(x: Tensor, a: Activation) -> Tensor {
    match a {
        Activation::Identity => x,
        Activation::Relu => x.relu(),
        Activation::Tanh => x.tanh(),
    }
}

impl TchNet {
    /// A freshly initialised network: every weight and bias uniform in
    /// `[-1/sqrt(fan_in), 1/sqrt(fan_in)]` (PyTorch's `nn.Linear` default, which SB3 and the
    /// point-pairs paper's code used), drawn from `SplitMix64(seed)` so init does not depend on torch's global RNG.
    /// A Gaussian head's log-std starts at 0 (standard deviation 1 in unit command coordinates,
    /// SB3's default); `set_log_std` changes it.
    pub fn new(layout: &NetworkLayout, seed: u64) -> Result<Self, NetError> {
        layout.validate()?;
        let mut rng = SplitMix64::new(seed);
        let mut flat = Vec::with_capacity(layout.n_params());
        for l in &layout.layers {
            let bound = 1.0 / (l.in_dim() as f64).sqrt();
            let n_w: usize = l.shape.iter().product();
            let n_b: usize = l.bias_shape().iter().product();
            for _ in 0..n_w + n_b {
                flat.push(((2.0 * rng.next_f64() - 1.0) * bound) as f32);
            }
        }
        if layout.is_gaussian() {
            flat.resize(flat.len() + layout.n_actions, 0.0);
        }
        Self::from_flat(layout, &flat)
    }

    /// Sets every log standard deviation of a Gaussian head to `v` (a no-op for other heads).
    pub fn set_log_std(&mut self, v: f64) {
        if let Some(t) = self.log_std_of(&self.params) {
            tch::no_grad(|| {
                let _ = t.shallow_clone().fill_(v);
            });
        }
    }

    /// The Gaussian head's log-std as a view of `flat` (the last `n_actions` values).
    fn log_std_of(&self, flat: &Tensor) -> Option<Tensor> {
        let l = &self.layout;
        l.is_gaussian().then(|| {
            let n = l.n_actions as i64;
            flat.narrow(0, self.n_params() as i64 - n, n)
        })
    }

    /// A network with the given flat weights (layout order).
    pub fn from_flat(layout: &NetworkLayout, flat: &[f32]) -> Result<Self, NetError> {
        layout.validate()?;
        let tensors = layout.tensors();
        let n: usize = tensors.iter().map(|t| t.len).sum();
        if flat.len() != n {
            return Err(NetError::ParamCount {
                expected: n,
                found: flat.len(),
            });
        }
        let params = Tensor::f_from_slice(flat)?.set_requires_grad(true);
        let fixed_perm = match layout.local_notion {
            Some(ln) if ln.shuffle == ShuffleMode::Fixed => {
                let mut p = vec![0usize; ln.n_pairs];
                permutation(ln.shuffle_seed, 0, &mut p);
                let p: Vec<i64> = p.into_iter().map(|v| v as i64).collect();
                Some(Tensor::f_from_slice(&p)?)
            }
            _ => None,
        };
        Ok(Self {
            layout: layout.clone(),
            params,
            sizes: tensors.iter().map(|t| t.len as i64).collect(),
            shapes: tensors
                .iter()
                .map(|t| t.shape.iter().map(|&d| d as i64).collect())
                .collect(),
            fixed_perm,
            bf16: false,
        })
    }

    /// Sets the forward pass's precision: `Bf16Mixed` casts the fp32 parameters (one cast of the
    /// flat tensor, which autograd differentiates back to fp32 gradients) and the input to
    /// bfloat16, so every matmul of the forward and backward pass runs in bf16, and returns fp32
    /// outputs; anything else computes in fp32. The parameters, their gradients, Adam's state
    /// and the checkpoints are fp32 either way.
    pub fn set_precision(&mut self, p: Precision) {
        self.bf16 = p == Precision::Bf16Mixed;
    }

    /// The precision the forward pass computes in (`Fp32` or `Bf16Mixed`).
    pub fn precision(&self) -> Precision {
        if self.bf16 {
            Precision::Bf16Mixed
        } else {
            Precision::Fp32
        }
    }

    /// The layout.
    pub fn layout(&self) -> &NetworkLayout {
        &self.layout
    }

    /// The flat parameter tensor (a leaf that requires grad).
    pub fn params(&self) -> &Tensor {
        &self.params
    }

    /// Mutable access for the optimizer.
    pub fn params_mut(&mut self) -> &mut Tensor {
        &mut self.params
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.sizes.iter().sum::<i64>() as usize
    }

    /// Per-tensor views of the parameters, `(weight, bias)` per layer.
    fn views(&self) -> Vec<(Tensor, Tensor)> {
        self.views_of(&self.params)
    }

    /// Per-layer views of `flat` (the parameters, or their bf16 cast); a Gaussian head's
    /// trailing log-std is not a layer ([`Self::log_std_of`]).
    fn views_of(&self, flat: &Tensor) -> Vec<(Tensor, Tensor)> {
        let layers = 2 * self.layout.layers.len();
        let parts = flat.split_with_sizes(self.sizes.as_slice(), 0);
        let parts: Vec<Tensor> = parts.into_iter().take(layers).collect();
        let mut out = Vec::with_capacity(parts.len() / 2);
        let mut it = parts.into_iter().zip(self.shapes.iter());
        while let (Some((w, ws)), Some((b, bs))) = (it.next(), it.next()) {
            out.push((w.view(ws.as_slice()), b.view(bs.as_slice())));
        }
        out
    }

    /// Named per-tensor copies (for checkpoints), in layout order.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let v = tch::no_grad(|| self.views());
        let names = self.layout.tensors();
        let mut out = Vec::with_capacity(names.len());
        for (i, (w, b)) in v.into_iter().enumerate() {
            out.push((names[2 * i].name.clone(), w.detach().contiguous()));
            out.push((names[2 * i + 1].name.clone(), b.detach().contiguous()));
        }
        if let (Some(t), Some(spec)) = (self.log_std_of(&self.params), names.last()) {
            out.push((spec.name.clone(), t.detach().contiguous()));
        }
        out
    }

    /// Copies the flat weights into `out` (resized to `n_params`).
    pub fn export_into(&self, out: &mut Vec<f32>) {
        out.resize(self.n_params(), 0.0);
        self.params
            .detach()
            .copy_data(out.as_mut_slice(), self.n_params());
    }

    /// The flat weights as a new vector.
    pub fn export(&self) -> Vec<f32> {
        let mut v = Vec::new();
        self.export_into(&mut v);
        v
    }

    /// Overwrites this network's weights with `other`'s (same layout; the target-network sync).
    pub fn copy_weights_from(&mut self, other: &TchNet) {
        tch::no_grad(|| {
            self.params.copy_(&other.params);
        });
    }

    /// Moves this network's weights toward `other`'s: `self = tau * other + (1 - tau) * self`
    /// (same layout; the Polyak target update).
    pub fn polyak_from(&mut self, other: &TchNet, tau: f64) {
        tch::no_grad(|| {
            let _ = self.params.lerp_(&other.params, tau);
        });
    }

    /// Overwrites the weights from a flat slice.
    pub fn load_flat(&mut self, flat: &[f32]) -> Result<(), NetError> {
        if flat.len() != self.n_params() {
            return Err(NetError::ParamCount {
                expected: self.n_params(),
                found: flat.len(),
            });
        }
        let src = Tensor::f_from_slice(flat)?;
        tch::no_grad(|| self.params.copy_(&src));
        Ok(())
    }

    /// Forward over `obs` `[B, obs_dim]`. `keys` are per-sample shuffle keys, needed (length B)
    /// only in `per_sample` shuffle mode.
    pub fn forward(&self, obs: &Tensor, keys: &[u64]) -> NetOut {
        if !self.bf16 {
            return self.forward_in(&self.params, obs, keys);
        }
        let bf = Kind::BFloat16;
        let out = self.forward_in(&self.params.to_kind(bf), &obs.to_kind(bf), keys);
        NetOut {
            primary: out.primary.to_kind(Kind::Float),
            value: out.value.map(|v| v.to_kind(Kind::Float)),
            // The log-std is no matmul input: it stays the fp32 parameters themselves.
            log_std: self.log_std_of(&self.params),
        }
    }

    /// The forward pass with `params` as the flat parameters and `obs` in the same kind.
    fn forward_in(&self, params: &Tensor, obs: &Tensor, keys: &[u64]) -> NetOut {
        let views = self.views_of(params);
        let l = &self.layout;
        let run = |stage: Stage, mut x: Tensor| -> Tensor {
            for (i, spec) in l.layers.iter().enumerate() {
                if spec.stage != stage {
                    continue;
                }
                let (w, b) = &views[i];
                x = if stage == Stage::Pair {
                    // x [B, m, in], w [m, out, in] -> [B, m, out]: its own weights per pair.
                    let y = Tensor::einsum("bmi,moi->bmo", &[&x, w], None::<i64>) + b;
                    act(y, spec.activation)
                } else {
                    act(x.linear(w, Some(b)), spec.activation)
                };
            }
            x
        };
        let x = match &l.local_notion {
            None => obs.shallow_clone(),
            Some(ln) => {
                let bsz = obs.size()[0];
                let m = ln.n_pairs as i64;
                let off = ln.lidar_offset as i64;
                let mut pairs = obs.narrow(1, off, 2 * m).reshape([bsz, m, 2]);
                match ln.shuffle {
                    ShuffleMode::Off => {}
                    ShuffleMode::Fixed => {
                        if let Some(p) = &self.fixed_perm {
                            pairs = pairs.index_select(1, p);
                        }
                    }
                    ShuffleMode::PerSample => {
                        let mut idx = Vec::with_capacity((bsz * m * 2) as usize);
                        let mut p = vec![0usize; ln.n_pairs];
                        for b in 0..bsz as usize {
                            permutation(ln.shuffle_seed, keys.get(b).copied().unwrap_or(0), &mut p);
                            for &src in &p {
                                idx.push(src as i64);
                                idx.push(src as i64);
                            }
                        }
                        let idx = Tensor::from_slice(&idx).view([bsz, m, 2]);
                        pairs = pairs.gather(1, &idx, false);
                    }
                }
                let h = run(Stage::Pair, pairs).reshape([bsz, -1]);
                let h = run(Stage::Lidar, h);
                let mut parts = vec![h];
                if off > 0 {
                    parts.push(obs.narrow(1, 0, off));
                }
                let rest = l.obs_dim as i64 - off - 2 * m;
                if rest > 0 {
                    parts.push(obs.narrow(1, off + 2 * m, rest));
                }
                Tensor::cat(&parts, 1)
            }
        };
        let t = run(Stage::Trunk, x);
        match l.kind {
            NetworkKind::MlpQ => NetOut {
                primary: run(Stage::Q, t),
                value: None,
                log_std: None,
            },
            NetworkKind::DuelingQ => {
                let v = run(Stage::Value, t.shallow_clone());
                let a = run(Stage::Advantage, t);
                let q = &a - a.mean_dim(1, true, a.kind()) + v;
                NetOut {
                    primary: q,
                    value: None,
                    log_std: None,
                }
            }
            NetworkKind::MlpActorCritic | NetworkKind::LocalNotionActorCritic => NetOut {
                primary: run(Stage::Policy, t.shallow_clone()),
                value: Some(run(Stage::Value, t).squeeze_dim(1)),
                log_std: self.log_std_of(params),
            },
        }
    }
}

/// Copies a contiguous CPU f32 tensor's contents out (helper for metrics and tests).
pub fn to_vec_f32(t: &Tensor) -> Vec<f32> {
    let t = t.detach().to_kind(Kind::Float).contiguous().view([-1]);
    let n = t.numel();
    let mut v = vec![0.0f32; n];
    t.copy_data(&mut v, n);
    v
}
