//! Mirror symmetry for data augmentation (rsl_rl's `symmetry_cfg.use_data_augmentation`).
//!
//! A left–right mirror of a robot's world maps every observation vector and every action
//! vector by a *signed permutation*: element `i` of the mirrored vector is `sign[i] · x[src[i]]`.
//! Mirroring twice is the identity, so a valid map is an involution (`src[src[i]] = i` and
//! `sign[i] · sign[src[i]] = 1`); [`SignedPermutation::new`] checks that.
//!
//! The env builds the maps (it knows its observation terms and joints); the learner only
//! applies them. With augmentation on, every mini-batch is followed by its mirror image: the
//! mirrored observations and actions, the old policy's mean mirrored and its standard
//! deviations permuted, and the same old log-probability, value, return and advantage. Those
//! are exact for a mirror-symmetric old policy (a signed permutation preserves the Gaussian
//! density) and the approximation rsl_rl makes otherwise.
use super::error::{RlError, RlResult};

/// `y[i] = sign[i] · x[src[i]]`, an involution.
#[derive(Debug, Clone, PartialEq)]
pub struct SignedPermutation {
    src: Vec<usize>,
    sign: Vec<f32>,
}

impl SignedPermutation {
    /// The map from source indices and signs (±1); an error names the first index where it is
    /// not a signed involution.
    pub fn new(src: Vec<usize>, sign: Vec<f32>) -> RlResult<Self> {
        if src.len() != sign.len() {
            return Err(RlError::Mirror(format!(
                "{} source indices but {} signs",
                src.len(),
                sign.len()
            )));
        }
        let n = src.len();
        for (i, (&s, &g)) in src.iter().zip(&sign).enumerate() {
            if s >= n {
                return Err(RlError::Mirror(format!(
                    "element {i} reads {s}, beyond the dimension {n}"
                )));
            }
            if g != 1.0 && g != -1.0 {
                return Err(RlError::Mirror(format!(
                    "element {i} has sign {g}, expected 1 or -1"
                )));
            }
            let back = src.get(s).copied().unwrap_or(usize::MAX);
            let back_sign = sign.get(s).copied().unwrap_or(0.0);
            if back != i || g * back_sign != 1.0 {
                return Err(RlError::Mirror(format!(
                    "element {i} reads {s} with sign {g}, but {s} reads {back} with sign {back_sign}: \
                     mirroring twice must give the identity"
                )));
            }
        }
        Ok(Self { src, sign })
    }

    /// The identity on `n` elements.
    pub fn identity(n: usize) -> Self {
        Self {
            src: (0..n).collect(),
            sign: vec![1.0; n],
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.src.len()
    }

    /// Source index and sign of element `i`.
    pub fn entry(&self, i: usize) -> Option<(usize, f32)> {
        Some((*self.src.get(i)?, *self.sign.get(i)?))
    }

    /// The block-diagonal map of `parts` placed one after another.
    pub fn concat(parts: &[SignedPermutation]) -> Self {
        let mut src = Vec::new();
        let mut sign = Vec::new();
        for p in parts {
            let off = src.len();
            src.extend(p.src.iter().map(|s| s + off));
            sign.extend_from_slice(&p.sign);
        }
        Self { src, sign }
    }

    /// Mirrors every `dim()`-row of `x` (row-major) into a new vector; trailing elements of a
    /// partial row are an error.
    pub fn apply_rows(&self, x: &[f32]) -> RlResult<Vec<f32>> {
        self.map_rows(x, |v, g| g * v)
    }

    /// Permutes every row of `x` without the signs (for standard deviations).
    pub fn permute_rows(&self, x: &[f32]) -> RlResult<Vec<f32>> {
        self.map_rows(x, |v, _| v)
    }

    fn map_rows(&self, x: &[f32], f: impl Fn(f32, f32) -> f32) -> RlResult<Vec<f32>> {
        let d = self.dim();
        if d == 0 {
            return if x.is_empty() {
                Ok(Vec::new())
            } else {
                Err(RlError::Shape {
                    what: "mirrored rows".into(),
                    expected: 0,
                    got: x.len(),
                })
            };
        }
        if x.len() % d != 0 {
            return Err(RlError::Shape {
                what: "mirrored rows (a multiple of the map's dimension)".into(),
                expected: d,
                got: x.len(),
            });
        }
        let mut out = Vec::with_capacity(x.len());
        for row in x.chunks_exact(d) {
            for (&s, &g) in self.src.iter().zip(&self.sign) {
                out.push(f(row[s], g));
            }
        }
        Ok(out)
    }
}

/// The mirror maps of one env: actor observations, critic observations and actions.
#[derive(Debug, Clone, PartialEq)]
pub struct Symmetry {
    /// On the actor group.
    pub actor_obs: SignedPermutation,
    /// On the critic group.
    pub critic_obs: SignedPermutation,
    /// On actions.
    pub actions: SignedPermutation,
}

impl Symmetry {
    /// Checks the maps' dimensions against the env's.
    pub fn check_dims(
        &self,
        actor_obs_dim: usize,
        critic_obs_dim: usize,
        action_dim: usize,
    ) -> RlResult<()> {
        for (what, got, expected) in [
            (
                "actor observation mirror",
                self.actor_obs.dim(),
                actor_obs_dim,
            ),
            (
                "critic observation mirror",
                self.critic_obs.dim(),
                critic_obs_dim,
            ),
            ("action mirror", self.actions.dim(), action_dim),
        ] {
            if got != expected {
                return Err(RlError::Shape {
                    what: what.into(),
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swap_with_signs_is_an_involution_and_applies_per_row() {
        // [a, b, c] → [c, -b, a]
        let m = SignedPermutation::new(vec![2, 1, 0], vec![1.0, -1.0, 1.0]).unwrap();
        let y = m.apply_rows(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(y, vec![3.0, -2.0, 1.0, 6.0, -5.0, 4.0]);
        assert_eq!(
            m.apply_rows(&y).unwrap(),
            vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        assert_eq!(
            m.permute_rows(&[1.0, 2.0, 3.0]).unwrap(),
            vec![3.0, 2.0, 1.0]
        );
        assert!(m.apply_rows(&[1.0, 2.0]).is_err());
    }

    #[test]
    fn non_involutions_are_refused_with_the_index() {
        // A 3-cycle is a permutation but not its own inverse.
        let e = SignedPermutation::new(vec![1, 2, 0], vec![1.0; 3])
            .unwrap_err()
            .to_string();
        assert!(e.contains("element 0"), "{e}");
        // A swap whose two signs differ flips the sign of both after two mirrors.
        let e = SignedPermutation::new(vec![1, 0], vec![1.0, -1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("identity"), "{e}");
        assert!(SignedPermutation::new(vec![0, 5], vec![1.0, 1.0]).is_err());
        assert!(SignedPermutation::new(vec![0], vec![0.5]).is_err());
    }

    #[test]
    fn concat_offsets_the_blocks() {
        let a = SignedPermutation::new(vec![1, 0], vec![1.0, 1.0]).unwrap();
        let b = SignedPermutation::new(vec![0], vec![-1.0]).unwrap();
        let c = SignedPermutation::concat(&[a, b]);
        assert_eq!(
            c.apply_rows(&[1.0, 2.0, 3.0]).unwrap(),
            vec![2.0, 1.0, -3.0]
        );
        assert!(SignedPermutation::new(c.src.clone(), c.sign.clone()).is_ok());
    }
}
