//! Per-env deterministic random streams (SplitMix64-seeded xoshiro128++), so an env's draws
//! depend only on (seed, env index) and never on thread scheduling.

/// A small fast generator.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvRng {
    s: [u32; 4],
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl EnvRng {
    /// The stream of env `env` under `seed` (`stream` separates uses, e.g. noise vs events).
    pub fn new(seed: u64, env: u64, stream: u64) -> Self {
        let mut x = seed
            ^ env.wrapping_mul(0xD1B5_4A32_D192_ED03)
            ^ stream.wrapping_mul(0x8CB9_2BA7_2F3D_8DD7);
        let a = splitmix64(&mut x);
        let b = splitmix64(&mut x);
        let mut s = [a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32];
        if s == [0; 4] {
            s[0] = 1;
        }
        Self { s }
    }

    /// Next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(7).wrapping_add(s[0]);
        let t = s[1] << 9;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(11);
        result
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in [−h, h).
    pub fn symmetric(&mut self, h: f32) -> f32 {
        self.uniform(-h, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = EnvRng::new(1, 0, 0);
        let mut b = EnvRng::new(1, 0, 0);
        let mut c = EnvRng::new(1, 1, 0);
        let xa: Vec<u32> = (0..8).map(|_| a.next_u32()).collect();
        let xb: Vec<u32> = (0..8).map(|_| b.next_u32()).collect();
        let xc: Vec<u32> = (0..8).map(|_| c.next_u32()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
        // Mean of many unit draws is near 1/2 (standard error 0.0029 for 10^4 draws).
        let mut r = EnvRng::new(3, 2, 1);
        let m: f32 = (0..10_000).map(|_| r.unit()).sum::<f32>() / 10_000.0;
        assert!((m - 0.5).abs() < 0.015, "{m}");
    }
}
