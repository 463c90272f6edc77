//! Pure-Rust forward pass over a [`NetworkLayout`] and its flat weight vector; must match the
//! learner's tch forward to 1e-5 (tested in `navfleet-learner`).
//!
//! Activations are kept column-major as `(features, batch)` nalgebra matrices so that a row-major
//! `[batch][obs_dim]` observation slice is already the right memory layout. A batch's dense layer
//! is one call of the packed kernel of `dense.rs` (weights packed when the policy is built, bias
//! and activation fused); a single sample's is `dense_single`.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use super::dense::{Isa, PackedDense, Tiles};
use super::layout::{Activation, LayoutError, NetworkKind, NetworkLayout, ShuffleMode, Stage};
use super::shuffle::permutation;

/// Errors of building or running a [`Policy`].
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum PolicyError {
    /// The layout itself is invalid or does not match the weights.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// A weight is NaN or infinite.
    #[error("weight {index} of tensor '{tensor}' is not finite ({value})")]
    NonFinite {
        /// Tensor name.
        tensor: String,
        /// Index inside the tensor.
        index: usize,
        /// The value.
        value: f32,
    },
    /// The observation slice does not hold `batch` observations.
    #[error("observation slice has {found} values, expected batch {batch} x obs_dim {obs_dim}")]
    ObsLen {
        /// Values given.
        found: usize,
        /// Batch size asked for.
        batch: usize,
        /// Observation width of the layout.
        obs_dim: usize,
    },
    /// `per_sample` shuffling needs one key per sample.
    #[error("shuffle mode per_sample needs {batch} sample keys, got {found}")]
    MissingKeys {
        /// Batch size.
        batch: usize,
        /// Keys given.
        found: usize,
    },
    /// Asked for Q-values of an actor-critic or logits of a Q-network.
    #[error("network kind {kind:?} has no {what} output")]
    WrongKind {
        /// Network kind.
        kind: NetworkKind,
        /// Output asked for.
        what: &'static str,
    },
}

#[derive(Debug, Clone)]
enum Op {
    Dense {
        /// For one sample (`dense_single`).
        w: DMatrix<f32>,
        b: DVector<f32>,
        act: Activation,
        /// For a batch, where this CPU has a packed kernel (else nalgebra's product).
        packed: Option<PackedDense>,
    },
    Pair {
        /// `[pairs, out, in]` row-major, as exported.
        w: Vec<f32>,
        /// `[pairs, out]`.
        b: Vec<f32>,
        pairs: usize,
        out: usize,
        input: usize,
        act: Activation,
    },
}

/// Outputs of a batched forward: `primary` is `[batch][n_actions]` Q-values (Q-networks) or
/// logits (actor-critics); `value` is `[batch]` state values (actor-critics, empty otherwise).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outputs {
    /// Q-values or logits, row-major `[batch][n_actions]`.
    pub primary: Vec<f32>,
    /// State values `[batch]` (actor-critics only).
    pub value: Vec<f32>,
}

/// A network ready for inference in an actor.
#[derive(Debug, Clone)]
pub struct Policy {
    layout: NetworkLayout,
    ops: Vec<(Stage, Op)>,
    fixed_perm: Option<Vec<usize>>,
    /// A Gaussian head's state-independent log standard deviations.
    log_std: Option<Vec<f32>>,
}

/// A batch's activations between layers: a `(features, batch)` matrix, or the packed kernel's
/// interleaved tiles.
#[derive(Debug, Clone)]
enum Acts {
    Mat(DMatrix<f32>),
    Tiled(Tiles),
}

impl Acts {
    fn batch(&self) -> usize {
        match self {
            Acts::Mat(m) => m.ncols(),
            Acts::Tiled(t) => t.batch(),
        }
    }

    fn into_mat(self) -> DMatrix<f32> {
        match self {
            Acts::Mat(m) => m,
            Acts::Tiled(t) => DMatrix::from_vec(t.n(), t.batch(), t.to_rows()),
        }
    }

    /// Row-major `[batch][features]` (a `(features, batch)` column-major matrix's own memory).
    fn into_rows(self) -> Vec<f32> {
        match self {
            Acts::Mat(m) => m.as_slice().to_vec(),
            Acts::Tiled(t) => t.to_rows(),
        }
    }
}

impl Policy {
    /// Builds the network from `layout` and the flat weights exported by the learner, with the
    /// batched kernel for this CPU's widest vectors.
    pub fn from_flat(layout: &NetworkLayout, flat: &[f32]) -> Result<Self, PolicyError> {
        Self::from_flat_with(layout, flat, Isa::detect())
    }

    /// As [`Policy::from_flat`], with the batched kernel compiled for `isa` (the benchmark and
    /// the tests compare them; an `isa` this CPU lacks falls back to the detected one).
    pub fn from_flat_with(
        layout: &NetworkLayout,
        flat: &[f32],
        isa: Isa,
    ) -> Result<Self, PolicyError> {
        layout.validate()?;
        let tensors = layout.tensors();
        let n: usize = tensors.iter().map(|t| t.len).sum();
        if flat.len() != n {
            return Err(LayoutError::ParamCount {
                expected: n,
                found: flat.len(),
            }
            .into());
        }
        for t in &tensors {
            let s = &flat[t.offset..t.offset + t.len];
            if let Some((i, v)) = s.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(PolicyError::NonFinite {
                    tensor: t.name.clone(),
                    index: i,
                    value: *v,
                });
            }
        }
        let mut ops = Vec::with_capacity(layout.layers.len());
        for (i, l) in layout.layers.iter().enumerate() {
            let (wt, bt) = (&tensors[2 * i], &tensors[2 * i + 1]);
            let w = &flat[wt.offset..wt.offset + wt.len];
            let b = &flat[bt.offset..bt.offset + bt.len];
            let op = if l.stage == Stage::Pair {
                Op::Pair {
                    w: w.to_vec(),
                    b: b.to_vec(),
                    pairs: l.shape[0],
                    out: l.shape[1],
                    input: l.shape[2],
                    act: l.activation,
                }
            } else {
                Op::Dense {
                    w: DMatrix::from_row_slice(l.shape[0], l.shape[1], w),
                    b: DVector::from_column_slice(b),
                    act: l.activation,
                    packed: PackedDense::new(w, b, l.shape[0], l.shape[1], l.activation, isa),
                }
            };
            ops.push((l.stage, op));
        }
        let fixed_perm = match layout.local_notion {
            Some(ln) if ln.shuffle == ShuffleMode::Fixed => {
                let mut p = vec![0; ln.n_pairs];
                permutation(ln.shuffle_seed, 0, &mut p);
                Some(p)
            }
            _ => None,
        };
        let log_std = layout.is_gaussian().then(|| {
            let t = &tensors[tensors.len() - 1];
            flat[t.offset..t.offset + t.len].to_vec()
        });
        Ok(Self {
            layout: layout.clone(),
            ops,
            fixed_perm,
            log_std,
        })
    }

    /// A Gaussian policy's log standard deviations (`None` for every other head).
    pub fn log_std(&self) -> Option<&[f32]> {
        self.log_std.as_deref()
    }

    /// The layout this policy was built from.
    pub fn layout(&self) -> &NetworkLayout {
        &self.layout
    }

    /// Runs `stage`'s layers. Consecutive packed layers pass their activations on in the
    /// kernel's interleaved layout, across stages too (the trunk's output goes to the heads
    /// as it is); they become a matrix only before another kind of op and at the very end.
    fn run_stage(&self, stage: Stage, x: Acts) -> Acts {
        let mut x = x;
        for (s, op) in &self.ops {
            if *s != stage {
                continue;
            }
            if let Op::Dense {
                packed: Some(p), ..
            } = op
            {
                let batch = x.batch();
                if batch > 1 {
                    let t = match x {
                        Acts::Tiled(t) => t,
                        Acts::Mat(m) => Tiles::from_rows(m.as_slice(), batch, m.nrows(), p.lanes()),
                    };
                    x = Acts::Tiled(p.forward(&t));
                    continue;
                }
            }
            let x_mat = x.into_mat();
            x = Acts::Mat(self.run_op(op, x_mat));
        }
        x
    }

    /// One op on a matrix of activations.
    fn run_op(&self, op: &Op, x: DMatrix<f32>) -> DMatrix<f32> {
        let batch = x.ncols();
        match op {
            Op::Dense { w, b, act, .. } if batch == 1 => dense_single(w, b, *act, &x),
            Op::Dense { w, b, act, .. } => {
                let mut y = w * &x;
                for mut col in y.column_iter_mut() {
                    col += b;
                }
                if *act != Activation::Identity {
                    y.apply(|v| *v = act.apply(*v));
                }
                y
            }
            Op::Pair {
                w,
                b,
                pairs,
                out,
                input,
                act,
            } => {
                let mut y = DMatrix::<f32>::zeros(pairs * out, batch);
                for c in 0..batch {
                    let xc = x.column(c);
                    let mut yc = y.column_mut(c);
                    for g in 0..*pairs {
                        for o in 0..*out {
                            let row = (g * out + o) * input;
                            let mut acc = b[g * out + o];
                            for i in 0..*input {
                                acc += w[row + i] * xc[g * input + i];
                            }
                            yc[g * out + o] = act.apply(acc);
                        }
                    }
                }
                y
            }
        }
    }

    /// Forward for `batch` observations laid out row-major in `obs`. `keys` are the per-sample
    /// shuffle keys ([`crate::policy::sample_key`]); they are only read in `per_sample` mode.
    pub fn forward_batch_keyed(
        &self,
        obs: &[f32],
        batch: usize,
        keys: &[u64],
    ) -> Result<Outputs, PolicyError> {
        let l = &self.layout;
        if obs.len() != batch * l.obs_dim {
            return Err(PolicyError::ObsLen {
                found: obs.len(),
                batch,
                obs_dim: l.obs_dim,
            });
        }
        let x = match &l.local_notion {
            None => DMatrix::from_column_slice(l.obs_dim, batch, obs),
            Some(ln) => {
                if ln.shuffle == ShuffleMode::PerSample && keys.len() != batch {
                    return Err(PolicyError::MissingKeys {
                        batch,
                        found: keys.len(),
                    });
                }
                let m = ln.n_pairs;
                let goal = ln.goal_dim(l.obs_dim);
                let mut pairs = DMatrix::<f32>::zeros(2 * m, batch);
                let mut goals = DMatrix::<f32>::zeros(goal, batch);
                let mut perm: Vec<usize> = (0..m).collect();
                for c in 0..batch {
                    let o = &obs[c * l.obs_dim..(c + 1) * l.obs_dim];
                    match ln.shuffle {
                        ShuffleMode::Off => {}
                        ShuffleMode::Fixed => {
                            if let Some(p) = &self.fixed_perm {
                                perm.copy_from_slice(p);
                            }
                        }
                        ShuffleMode::PerSample => permutation(ln.shuffle_seed, keys[c], &mut perm),
                    }
                    let lidar = &o[ln.lidar_offset..ln.lidar_offset + 2 * m];
                    for (j, &src) in perm.iter().enumerate() {
                        pairs[(2 * j, c)] = lidar[2 * src];
                        pairs[(2 * j + 1, c)] = lidar[2 * src + 1];
                    }
                    let rest = o[..ln.lidar_offset]
                        .iter()
                        .chain(&o[ln.lidar_offset + 2 * m..]);
                    for (r, v) in rest.enumerate() {
                        goals[(r, c)] = *v;
                    }
                }
                let h = self
                    .run_stage(Stage::Lidar, self.run_stage(Stage::Pair, Acts::Mat(pairs)))
                    .into_mat();
                let hr = h.nrows();
                let mut x = DMatrix::<f32>::zeros(hr + goal, batch);
                x.view_mut((0, 0), (hr, batch)).copy_from(&h);
                x.view_mut((hr, 0), (goal, batch)).copy_from(&goals);
                x
            }
        };
        let t = self.run_stage(Stage::Trunk, Acts::Mat(x));
        let to_rows = |a: Acts| -> Vec<f32> { a.into_rows() };
        Ok(match l.kind {
            NetworkKind::MlpQ => Outputs {
                primary: to_rows(self.run_stage(Stage::Q, t)),
                value: Vec::new(),
            },
            NetworkKind::DuelingQ => {
                let v = self.run_stage(Stage::Value, t.clone()).into_mat();
                let mut a = self.run_stage(Stage::Advantage, t).into_mat();
                for (c, mut col) in a.column_iter_mut().enumerate() {
                    let mean = col.mean();
                    col.add_scalar_mut(v[(0, c)] - mean);
                }
                Outputs {
                    primary: a.as_slice().to_vec(),
                    value: Vec::new(),
                }
            }
            NetworkKind::MlpActorCritic | NetworkKind::LocalNotionActorCritic => Outputs {
                primary: to_rows(self.run_stage(Stage::Policy, t.clone())),
                value: to_rows(self.run_stage(Stage::Value, t)),
            },
        })
    }

    /// Forward without shuffle keys (every mode except `per_sample`).
    pub fn forward_batch(&self, obs: &[f32], batch: usize) -> Result<Outputs, PolicyError> {
        self.forward_batch_keyed(obs, batch, &[])
    }

    /// Q-values of one observation (Q-networks).
    pub fn q_values(&self, obs: &[f32]) -> Result<Vec<f32>, PolicyError> {
        if !self.layout.kind.is_q() {
            return Err(PolicyError::WrongKind {
                kind: self.layout.kind,
                what: "Q-value",
            });
        }
        Ok(self.forward_batch(obs, 1)?.primary)
    }

    /// Greedy action of one observation (Q-networks): the first index of the maximum.
    pub fn greedy(&self, obs: &[f32]) -> Result<u32, PolicyError> {
        Ok(argmax(&self.q_values(obs)?) as u32)
    }

    /// The greedy action for any discrete network: argmax of the Q-values (Q-networks) or of
    /// the logits (actor-critics; `key` is the shuffle key, only read in per-sample shuffle
    /// mode). Evaluation uses this, so DQN and A2C policies are evaluated the same way. A
    /// Gaussian policy has no discrete action: use [`Policy::mean_action`].
    pub fn greedy_action(&self, obs: &[f32], key: u64) -> Result<u32, PolicyError> {
        if self.layout.is_gaussian() {
            return Err(PolicyError::WrongKind {
                kind: self.layout.kind,
                what: "discrete action (a Gaussian policy acts with commands)",
            });
        }
        let v = if self.layout.kind.is_q() {
            self.q_values(obs)?
        } else {
            self.logits(obs, key)?
        };
        Ok(argmax(&v) as u32)
    }

    /// Logits and value of one observation (actor-critics); `key` is its shuffle key.
    pub fn logits_value(&self, obs: &[f32], key: u64) -> Result<(Vec<f32>, f32), PolicyError> {
        if self.layout.kind.is_q() {
            return Err(PolicyError::WrongKind {
                kind: self.layout.kind,
                what: "logits",
            });
        }
        let o = self.forward_batch_keyed(obs, 1, &[key])?;
        Ok((o.primary, o.value[0]))
    }

    /// A Gaussian policy's mean action of one observation, in unit command coordinates (not yet
    /// clipped to [-1, 1]): its greedy command.
    pub fn mean_action(&self, obs: &[f32], key: u64) -> Result<Vec<f32>, PolicyError> {
        if !self.layout.is_gaussian() {
            return Err(PolicyError::WrongKind {
                kind: self.layout.kind,
                what: "mean command (only a Gaussian policy has one)",
            });
        }
        Ok(self.logits_value(obs, key)?.0)
    }

    /// Logits of one observation (actor-critics).
    pub fn logits(&self, obs: &[f32], key: u64) -> Result<Vec<f32>, PolicyError> {
        Ok(self.logits_value(obs, key)?.0)
    }

    /// State value of one observation (actor-critics).
    pub fn value(&self, obs: &[f32], key: u64) -> Result<f32, PolicyError> {
        Ok(self.logits_value(obs, key)?.1)
    }
}

/// One dense layer on one sample (the evaluation's and `act`'s case): `y = W x + b` as a sum of
/// `W`'s contiguous columns scaled by the inputs, skipping inputs that are exactly zero (after a
/// ReLU about half are, and adding `0 * w` would not change `y`: the weights are checked finite).
/// 10.1 us against nalgebra's general product's 16.7 us per greedy forward of the 3 x 256
/// network at batch 1 (`docs/benchmarks.md`, "Policy forward pass: current figures"); the batched
/// path keeps the gemm.
fn dense_single(
    w: &DMatrix<f32>,
    b: &DVector<f32>,
    act: Activation,
    x: &DMatrix<f32>,
) -> DMatrix<f32> {
    let rows = w.nrows();
    let mut y = b.as_slice().to_vec();
    for (col, &xj) in w.as_slice().chunks_exact(rows).zip(x.as_slice()) {
        if xj != 0.0 {
            for (yi, wi) in y.iter_mut().zip(col) {
                *yi += xj * wi;
            }
        }
    }
    if act != Activation::Identity {
        for v in &mut y {
            *v = act.apply(*v);
        }
    }
    DMatrix::from_vec(rows, 1, y)
}

/// Index of the first maximum (ties go to the lower index, as `torch.argmax` on CPU; NaN never
/// wins).
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}
