//! Adam (Kingma & Ba 2015) written on tch tensors over one flat parameter tensor, so its state
//! (m, v, step) can be checkpointed and resumed exactly.
//!
//! Why not `tch::nn::Adam`: tch wraps libtorch's C++ optimizer and exposes no accessor for its
//! moment buffers, so a resumed run would restart Adam from zero moments (a visible loss spike
//! and a different trajectory). The update below is PyTorch's `torch.optim.Adam` (non-fused,
//! `amsgrad = false`, no weight decay) step for step:
//! `m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2;`
//! `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
//! The bench compares its cost to the built-in optimizer (`docs/benchmarks.md`).

use tch::{Kind, Tensor};

/// Adam hyperparameters and state for one flat tensor.
#[derive(Debug)]
pub struct FlatAdam {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.999).
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
    m: Tensor,
    v: Tensor,
    step: u64,
}

impl FlatAdam {
    /// Zero state for `n` parameters, PyTorch's default betas.
    pub fn new(n: usize, lr: f64, eps: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            m: Tensor::zeros([n as i64], (Kind::Float, tch::Device::Cpu)),
            v: Tensor::zeros([n as i64], (Kind::Float, tch::Device::Cpu)),
            step: 0,
        }
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.m.numel()
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// First and second moments (for checkpoints).
    pub fn moments(&self) -> (&Tensor, &Tensor) {
        (&self.m, &self.v)
    }

    /// Restores state from a checkpoint; `m` and `v` must have the parameter count.
    pub fn restore(&mut self, m: &Tensor, v: &Tensor, step: u64) -> Result<(), String> {
        if m.size() != self.m.size() || v.size() != self.v.size() {
            return Err(format!(
                "Adam moments have shapes {:?}/{:?}, parameters need {:?}",
                m.size(),
                v.size(),
                self.m.size()
            ));
        }
        tch::no_grad(|| {
            self.m.copy_(m);
            self.v.copy_(v);
        });
        self.step = step;
        Ok(())
    }

    /// One update of `params` with gradient `grad` (same shape).
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        tch::no_grad(|| {
            let _ = self.m.lerp_(grad, 1.0 - self.beta1);
            let _ = self.v.g_mul_scalar_(self.beta2);
            let _ = self.v.addcmul_(grad, &(grad * (1.0 - self.beta2)));
            let mut denom = self.v.sqrt();
            let _ = denom.g_div_scalar_(bc2.sqrt());
            let _ = denom.g_add_scalar_(self.eps);
            let mut upd = &self.m / &denom;
            let _ = upd.g_mul_scalar_(-self.lr / bc1);
            let _ = params.g_add_(&upd);
        });
    }
}

/// Clips `grad` in place to global L2 norm `max_norm` as `torch.nn.utils.clip_grad_norm_` does
/// (`coef = max / (norm + 1e-6)`, applied only if < 1); returns the norm before clipping.
pub fn clip_grad_norm(grad: &mut Tensor, max_norm: f64) -> f64 {
    tch::no_grad(|| {
        let norm = grad.norm().double_value(&[]);
        let coef = max_norm / (norm + 1e-6);
        if coef < 1.0 {
            let _ = grad.g_mul_scalar_(coef);
        }
        norm
    })
}
