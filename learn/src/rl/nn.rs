//! Networks: a multi-layer perceptron with a hand-written backward pass on
//! `matrixmultiply::sgemm`, the [`Network`] trait a future GPU backend would implement, Adam
//! and gradient-norm clipping.
//!
//! Layout: all parameters of an [`Mlp`] live in one flat `Vec<f32>`. Layer `l` stores its weight
//! `W_l` as `[in × out]` row-major (so `y = x·W_l + b_l` for a row-major batch `x`), followed by
//! its bias `b_l` `[out]`. Hidden layers apply the activation, the output layer is linear.
//! Initialisation follows PyTorch's `nn.Linear` default: `U(-1/√in, 1/√in)` for weights and
//! biases.

use crate::rl::error::{RlResult, shape_err};
use crate::rl::rng::Rng;
use rayon::prelude::*;

/// Element-wise work is parallelised from this many elements on.
const PAR_MIN_LEN: usize = 1 << 16;
/// Chunk length of parallel element-wise work.
const PAR_CHUNK: usize = 1 << 14;

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `x` for `x > 0`, `exp(x) − 1` otherwise (α = 1). rsl_rl's default.
    Elu,
    /// `max(x, 0)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
    /// No non-linearity.
    Identity,
}

/// `exp(x)` for `x ≤ 0` (inputs below −87 give ≈ 1.6e-38): Cody–Waite reduction
/// `x = n·ln2 + r`, `|r| ≤ ln2/2`, degree-7 Taylor polynomial (truncation error < 1e-8
/// relative) and `2^n` by exponent bits. Branch-free, so the ELU loops vectorise; `libm`'s
/// `expm1f` was 25 % of a PPO update's time.
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // 1.5·2^23: adding and subtracting it rounds to the nearest integer (ties to even).
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 0.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    // The low mantissa bits of `t` hold n as an integer: no (scalarised) float→int cast.
    let n_int = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let scale = f32::from_bits((n_int.wrapping_add(127) as u32) << 23);
    p * scale
}

impl Activation {
    /// Element-wise in place; large buffers are split into fixed chunks run on rayon (the
    /// result does not depend on the split).
    fn apply(self, x: &mut [f32]) {
        if x.len() >= PAR_MIN_LEN {
            x.par_chunks_mut(PAR_CHUNK).for_each(|c| self.apply_seq(c));
        } else {
            self.apply_seq(x);
        }
    }

    fn backprop(self, y: &[f32], grad: &mut [f32]) {
        if grad.len() >= PAR_MIN_LEN {
            grad.par_chunks_mut(PAR_CHUNK)
                .zip(y.par_chunks(PAR_CHUNK))
                .for_each(|(g, y)| self.backprop_seq(y, g));
        } else {
            self.backprop_seq(y, grad);
        }
    }

    fn apply_seq(self, x: &mut [f32]) {
        match self {
            Activation::Elu => x.iter_mut().for_each(|v| {
                let e = exp_nonpositive(*v) - 1.0;
                *v = if *v > 0.0 { *v } else { e };
            }),
            Activation::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
            Activation::Tanh => x.iter_mut().for_each(|v| *v = v.tanh()),
            Activation::Identity => {}
        }
    }

    /// Multiplies `grad` by the derivative, expressed through the activation's output `y`.
    fn backprop_seq(self, y: &[f32], grad: &mut [f32]) {
        match self {
            // y > 0 ⇔ x > 0 (derivative 1); otherwise dy/dx = exp(x) = y + 1.
            Activation::Elu => grad.iter_mut().zip(y).for_each(|(g, &y)| {
                *g *= if y > 0.0 { 1.0 } else { y + 1.0 };
            }),
            Activation::Relu => grad.iter_mut().zip(y).for_each(|(g, &y)| {
                *g = if y > 0.0 { *g } else { 0.0 };
            }),
            Activation::Tanh => grad.iter_mut().zip(y).for_each(|(g, &y)| *g *= 1.0 - y * y),
            Activation::Identity => {}
        }
    }
}

/// `C ← alpha·op(A)·op(B) + beta·C` with checked bounds; `op(A)` is `[m × k]`, `op(B)` `[k × n]`,
/// `C` `[m × n]` row-major. `a_t`/`b_t` say that `A`/`B` are stored transposed (`[k × m]`,
/// `[n × k]` row-major).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    beta: f32,
    c: &mut [f32],
) -> RlResult<()> {
    if a.len() < m * k {
        return Err(shape_err("gemm A", m * k, a.len()));
    }
    if b.len() < k * n {
        return Err(shape_err("gemm B", k * n, b.len()));
    }
    if c.len() < m * n {
        return Err(shape_err("gemm C", m * n, c.len()));
    }
    if m == 0 || n == 0 {
        return Ok(());
    }
    if k == 0 {
        c.iter_mut().take(m * n).for_each(|v| *v *= beta);
        return Ok(());
    }
    let (rsa, csa) = if a_t {
        (1, m as isize)
    } else {
        (k as isize, 1)
    };
    let (rsb, csb) = if b_t {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    // SAFETY: the largest offsets touched are (m−1)·rsa + (k−1)·csa < m·k ≤ a.len(),
    // (k−1)·rsb + (n−1)·csb < k·n ≤ b.len() and (m−1)·n + (n−1) < m·n ≤ c.len(), all checked
    // above; `c` is a unique borrow, so it does not alias `a` or `b`.
    #[allow(unsafe_code)]
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
    Ok(())
}

/// A differentiable function of a `[batch × input_dim]` row-major input with flat parameters.
///
/// The training path is stateful: [`Network::forward_train`] keeps what the backward pass needs,
/// and [`Network::backward`] accumulates parameter gradients for that last forward.
pub trait Network: Send {
    /// Input features per sample.
    fn input_dim(&self) -> usize;
    /// Output features per sample.
    fn output_dim(&self) -> usize;
    /// All parameters, flat.
    fn params(&self) -> &[f32];
    /// All parameters, flat and mutable (optimiser steps, loading).
    fn params_mut(&mut self) -> &mut [f32];
    /// Inference: writes `[batch × output_dim]` into `output` (resized).
    fn forward(&self, input: &[f32], batch: usize, output: &mut Vec<f32>) -> RlResult<()>;
    /// Training forward: returns the `[batch × output_dim]` output and keeps activations.
    fn forward_train(&mut self, input: &[f32], batch: usize) -> RlResult<&[f32]>;
    /// Adds `∂L/∂params` to `grads` (`params().len()`), given `∂L/∂output` of the last
    /// [`Network::forward_train`].
    fn backward(&mut self, grad_output: &[f32], grads: &mut [f32]) -> RlResult<()>;
}

/// Shape of an MLP.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpShape {
    /// Input features.
    pub input_dim: usize,
    /// Hidden layer widths, first to last.
    pub hidden_dims: Vec<usize>,
    /// Output features (linear output layer).
    pub output_dim: usize,
    /// Hidden activation.
    pub activation: Activation,
}

/// Where one linear layer's parameters live in the flat vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerLayout {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Offset of `W` (`[in × out]` row-major).
    pub w_offset: usize,
    /// Offset of `b` (`[out]`).
    pub b_offset: usize,
}

/// A multi-layer perceptron (see the module docs for the parameter layout).
#[derive(Debug, Clone)]
pub struct Mlp {
    shape: MlpShape,
    layers: Vec<LayerLayout>,
    params: Vec<f32>,
    /// `acts[0]` = input of the last training forward, `acts[l + 1]` = output of layer `l`.
    acts: Vec<Vec<f32>>,
    batch: usize,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
    ones: Vec<f32>,
}

impl Mlp {
    /// A new MLP with PyTorch-default initialisation drawn from `rng`.
    pub fn new(shape: MlpShape, rng: &mut Rng) -> Self {
        let mut dims = vec![shape.input_dim];
        dims.extend(shape.hidden_dims.iter().copied());
        dims.push(shape.output_dim);
        let mut layers = Vec::with_capacity(dims.len().saturating_sub(1));
        let mut offset = 0;
        for w in dims.windows(2) {
            let &[in_dim, out_dim] = w else {
                continue;
            };
            layers.push(LayerLayout {
                in_dim,
                out_dim,
                w_offset: offset,
                b_offset: offset + in_dim * out_dim,
            });
            offset += in_dim * out_dim + out_dim;
        }
        let mut params = vec![0.0f32; offset];
        for l in &layers {
            let bound = 1.0 / (l.in_dim.max(1) as f32).sqrt();
            for p in params
                .iter_mut()
                .skip(l.w_offset)
                .take(l.in_dim * l.out_dim + l.out_dim)
            {
                *p = rng.uniform_range_f32(-bound, bound);
            }
        }
        Self {
            shape,
            layers,
            params,
            acts: Vec::new(),
            batch: 0,
            grad_a: Vec::new(),
            grad_b: Vec::new(),
            ones: Vec::new(),
        }
    }

    /// The shape this MLP was built with.
    pub fn shape(&self) -> &MlpShape {
        &self.shape
    }

    /// Parameter layout of each linear layer.
    pub fn layers(&self) -> &[LayerLayout] {
        &self.layers
    }

    /// Weight `[in × out]` and bias `[out]` of layer `l`.
    pub fn layer_params(&self, l: usize) -> Option<(&[f32], &[f32])> {
        let lay = self.layers.get(l)?;
        let w = self
            .params
            .get(lay.w_offset..lay.w_offset + lay.in_dim * lay.out_dim)?;
        let b = self.params.get(lay.b_offset..lay.b_offset + lay.out_dim)?;
        Some((w, b))
    }

    fn layer_forward(
        &self,
        l: usize,
        input: &[f32],
        batch: usize,
        out: &mut Vec<f32>,
    ) -> RlResult<()> {
        let (w, b) = self
            .layer_params(l)
            .ok_or_else(|| shape_err("mlp layer", self.layers.len(), l))?;
        let out_dim = b.len();
        out.clear();
        out.reserve(batch * out_dim);
        for _ in 0..batch {
            out.extend_from_slice(b);
        }
        gemm(
            batch,
            w.len() / out_dim.max(1),
            out_dim,
            1.0,
            input,
            false,
            w,
            false,
            1.0,
            out,
        )?;
        if l + 1 < self.layers.len() {
            self.shape.activation.apply(out);
        }
        Ok(())
    }

    fn check_input(&self, input: &[f32], batch: usize) -> RlResult<()> {
        let expected = batch * self.shape.input_dim;
        if input.len() != expected {
            return Err(shape_err("mlp input", expected, input.len()));
        }
        Ok(())
    }
}

impl Network for Mlp {
    fn input_dim(&self) -> usize {
        self.shape.input_dim
    }

    fn output_dim(&self) -> usize {
        self.shape.output_dim
    }

    fn params(&self) -> &[f32] {
        &self.params
    }

    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    fn forward(&self, input: &[f32], batch: usize, output: &mut Vec<f32>) -> RlResult<()> {
        self.check_input(input, batch)?;
        let mut cur = input.to_vec();
        for l in 0..self.layers.len() {
            self.layer_forward(l, &cur, batch, output)?;
            if l + 1 < self.layers.len() {
                std::mem::swap(&mut cur, output);
            }
        }
        if self.layers.is_empty() {
            *output = cur;
        }
        Ok(())
    }

    fn forward_train(&mut self, input: &[f32], batch: usize) -> RlResult<&[f32]> {
        self.check_input(input, batch)?;
        let n = self.layers.len();
        let mut acts = std::mem::take(&mut self.acts);
        acts.resize_with(n + 1, Vec::new);
        let first = acts
            .first_mut()
            .ok_or_else(|| shape_err("mlp acts", 1, 0))?;
        first.clear();
        first.extend_from_slice(input);
        for l in 0..n {
            let (done, rest) = acts.split_at_mut(l + 1);
            let (Some(inp), Some(out)) = (done.last(), rest.first_mut()) else {
                return Err(shape_err("mlp acts", n + 1, l));
            };
            self.layer_forward(l, inp, batch, out)?;
        }
        self.acts = acts;
        self.batch = batch;
        self.acts
            .last()
            .map(|v| v.as_slice())
            .ok_or_else(|| shape_err("mlp acts", n + 1, 0))
    }

    fn backward(&mut self, grad_output: &[f32], grads: &mut [f32]) -> RlResult<()> {
        let batch = self.batch;
        let expected = batch * self.shape.output_dim;
        if grad_output.len() != expected {
            return Err(shape_err("mlp grad_output", expected, grad_output.len()));
        }
        if grads.len() != self.params.len() {
            return Err(shape_err("mlp grads", self.params.len(), grads.len()));
        }
        if self.acts.len() != self.layers.len() + 1 {
            return Err(shape_err(
                "mlp activations (forward_train first)",
                self.layers.len() + 1,
                self.acts.len(),
            ));
        }
        let mut g = std::mem::take(&mut self.grad_a);
        let mut g_prev = std::mem::take(&mut self.grad_b);
        g.clear();
        g.extend_from_slice(grad_output);
        for l in (0..self.layers.len()).rev() {
            let Some(&lay) = self.layers.get(l) else {
                break;
            };
            let (Some(x), Some(y)) = (self.acts.get(l), self.acts.get(l + 1)) else {
                break;
            };
            if l + 1 < self.layers.len() {
                self.shape.activation.backprop(y, &mut g);
            }
            // dW += xᵀ·g : [in × B]·[B × out]
            let w_len = lay.in_dim * lay.out_dim;
            let dw = grads
                .get_mut(lay.w_offset..lay.w_offset + w_len)
                .ok_or_else(|| shape_err("mlp dW", w_len, 0))?;
            gemm(
                lay.in_dim,
                batch,
                lay.out_dim,
                1.0,
                x,
                true,
                &g,
                false,
                1.0,
                dw,
            )?;
            let db = grads
                .get_mut(lay.b_offset..lay.b_offset + lay.out_dim)
                .ok_or_else(|| shape_err("mlp db", lay.out_dim, 0))?;
            // db += 1ᵀ·g as a GEMM (fixed blocking order, so deterministic).
            if self.ones.len() < batch {
                self.ones.resize(batch, 1.0);
            }
            gemm(
                1,
                batch,
                lay.out_dim,
                1.0,
                &self.ones,
                false,
                &g,
                false,
                1.0,
                db,
            )?;
            if l > 0 {
                // dx = g·Wᵀ : [B × out]·[out × in]
                let w = self
                    .params
                    .get(lay.w_offset..lay.w_offset + w_len)
                    .ok_or_else(|| shape_err("mlp W", w_len, 0))?;
                g_prev.clear();
                g_prev.resize(batch * lay.in_dim, 0.0);
                gemm(
                    batch,
                    lay.out_dim,
                    lay.in_dim,
                    1.0,
                    &g,
                    false,
                    w,
                    true,
                    0.0,
                    &mut g_prev,
                )?;
                std::mem::swap(&mut g, &mut g_prev);
            }
        }
        self.grad_a = g;
        self.grad_b = g_prev;
        Ok(())
    }
}

/// Adam, with PyTorch's update order and defaults (β = (0.9, 0.999), ε = 1e-8, no weight decay).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Learning rate of the next step.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator epsilon.
    pub eps: f32,
    /// Steps taken so far.
    pub step: u64,
    /// First moments, one per parameter.
    pub m: Vec<f32>,
    /// Second moments, one per parameter.
    pub v: Vec<f32>,
}

impl Adam {
    /// Zeroed moments for `num_params` parameters.
    pub fn new(num_params: usize, lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
        }
    }

    /// One step over parameter segments laid end to end (`(params, grads)` pairs in a fixed
    /// order whose total length equals the moment vectors').
    pub fn step(&mut self, segments: &mut [(&mut [f32], &[f32])]) -> RlResult<()> {
        let total: usize = segments.iter().map(|(p, _)| p.len()).sum();
        if total != self.m.len() {
            return Err(shape_err("adam parameters", self.m.len(), total));
        }
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2_sqrt = (1.0 - self.beta2.powi(t)).sqrt();
        let step_size = self.lr / bc1;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let mut offset = 0;
        for (p, g) in segments.iter_mut() {
            if p.len() != g.len() {
                return Err(shape_err("adam gradient segment", p.len(), g.len()));
            }
            let n = p.len();
            let (Some(m), Some(v)) = (
                self.m.get_mut(offset..offset + n),
                self.v.get_mut(offset..offset + n),
            ) else {
                return Err(shape_err("adam moments", offset + n, total));
            };
            for (((p, &g), m), v) in p.iter_mut().zip(g.iter()).zip(m).zip(v) {
                *m += (g - *m) * (1.0 - b1);
                *v = *v * b2 + (1.0 - b2) * g * g;
                let denom = v.sqrt() / bc2_sqrt + eps;
                *p -= step_size * (*m / denom);
            }
            offset += n;
        }
        Ok(())
    }
}

/// Scales all gradients so that their joint L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`: factor `max_norm / (norm + 1e-6)` clamped to ≤ 1). Returns the norm before
/// clipping (accumulated in f64, fixed order).
pub fn clip_grad_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let sq: f64 = grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&v| (v as f64) * (v as f64))
        .sum();
    let norm = sq.sqrt() as f32;
    let coef = (max_norm / (norm + 1e-6)).min(1.0);
    if coef < 1.0 {
        grads
            .iter_mut()
            .for_each(|g| g.iter_mut().for_each(|v| *v *= coef));
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_matches_f64_exp() {
        // Relative error against f64 exp over [−87, 0] on a fine grid, and absolute error of
        // exp(x) − 1 (what ELU uses) against f64 expm1.
        let mut worst_rel = 0.0f64;
        let mut worst_abs = 0.0f64;
        for i in 0..=870_000 {
            let x = -(i as f32) * 1e-4;
            let got = exp_nonpositive(x) as f64;
            let want = (x as f64).exp();
            worst_rel = worst_rel.max(((got - want) / want).abs());
            worst_abs = worst_abs.max(((got - 1.0) - (x as f64).exp_m1()).abs());
        }
        assert!(worst_rel < 3e-7, "relative error {worst_rel}");
        assert!(worst_abs < 1.2e-7, "absolute error of expm1 {worst_abs}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1000.0) < 2e-38);
    }
}
