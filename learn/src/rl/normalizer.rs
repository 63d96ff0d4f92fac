//! Empirical observation normalisation (rsl_rl `EmpiricalNormalization`): running mean and
//! population variance merged batch by batch; `normalize(x) = (x − mean) / (std + 1e-2)`.

/// Running per-feature mean/variance.
#[derive(Debug, Clone, PartialEq)]
pub struct EmpiricalNormalizer {
    /// Per-feature running mean.
    pub mean: Vec<f32>,
    /// Per-feature running (population) variance.
    pub var: Vec<f32>,
    /// Samples seen.
    pub count: u64,
    /// Added to the standard deviation in the denominator (rsl_rl: 1e-2).
    pub eps: f32,
}

impl EmpiricalNormalizer {
    /// Mean 0, variance 1, count 0 for `dim` features.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 0,
            eps: 1e-2,
        }
    }

    /// Feature count.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a `[batch × dim]` batch into the running statistics (batch moments in f64).
    pub fn update(&mut self, x: &[f32]) {
        let dim = self.dim();
        if dim == 0 || x.is_empty() || x.len() % dim != 0 {
            return;
        }
        let batch = x.len() / dim;
        self.count += batch as u64;
        let rate = batch as f64 / self.count as f64;
        let mut mean_x = vec![0.0f64; dim];
        for row in x.chunks_exact(dim) {
            mean_x
                .iter_mut()
                .zip(row)
                .for_each(|(m, &v)| *m += v as f64);
        }
        mean_x.iter_mut().for_each(|m| *m /= batch as f64);
        let mut var_x = vec![0.0f64; dim];
        for row in x.chunks_exact(dim) {
            var_x
                .iter_mut()
                .zip(row)
                .zip(&mean_x)
                .for_each(|((s, &v), &m)| *s += (v as f64 - m) * (v as f64 - m));
        }
        var_x.iter_mut().for_each(|s| *s /= batch as f64);
        for i in 0..dim {
            let (Some(mean), Some(var), Some(&mx), Some(&vx)) = (
                self.mean.get_mut(i),
                self.var.get_mut(i),
                mean_x.get(i),
                var_x.get(i),
            ) else {
                continue;
            };
            let old_mean = *mean as f64;
            let delta = mx - old_mean;
            let new_mean = old_mean + rate * delta;
            let old_var = *var as f64;
            let new_var = old_var + rate * (vx - old_var + delta * (mx - new_mean));
            *mean = new_mean as f32;
            *var = new_var as f32;
        }
    }

    /// The denominators `std + eps`, per feature (as the ONNX export uses them).
    pub fn denominators(&self) -> Vec<f32> {
        self.var
            .iter()
            .map(|v| v.max(0.0).sqrt() + self.eps)
            .collect()
    }

    /// Normalises a `[batch × dim]` buffer in place.
    pub fn normalize_in_place(&self, x: &mut [f32]) {
        let dim = self.dim();
        if dim == 0 {
            return;
        }
        let den = self.denominators();
        for row in x.chunks_exact_mut(dim) {
            row.iter_mut()
                .zip(&self.mean)
                .zip(&den)
                .for_each(|((v, &m), &d)| *v = (*v - m) / d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_moments_equal_whole_sample_moments() {
        // Two batches of one feature: {1, 2, 3} and {10, 20}; whole sample mean 7.2,
        // population variance (6.2² + 5.2² + 4.2² + 2.8² + 12.8²)/5
        // = (38.44 + 27.04 + 17.64 + 7.84 + 163.84)/5 = 254.8/5 = 50.96.
        let mut n = EmpiricalNormalizer::new(1);
        n.update(&[1.0, 2.0, 3.0]);
        n.update(&[10.0, 20.0]);
        assert_eq!(n.count, 5);
        assert!((n.mean[0] - 7.2).abs() < 1e-5);
        assert!((n.var[0] - 50.96).abs() < 1e-4);
    }
}
