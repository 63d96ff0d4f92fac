//! Fuzz-style robustness: hundreds of mutated recordings (truncated, flipped bytes, zeroed runs,
//! random garbage) are read and decoded; each gives an error or a correct prefix, never a panic
//! and never a wrong message.

mod common;

use common::TempDir;
use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};
use mpcrl_recordings::{Reader, RecordedMessage, Tolerances, compare, inspect};

/// splitmix64, for reproducible mutations.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

enum Outcome {
    Error,
    Prefix(usize),
}

fn read_and_decode(path: &std::path::Path, original: &[RecordedMessage]) -> Outcome {
    let Ok(mut reader) = Reader::open(path) else {
        return Outcome::Error;
    };
    let mut n = 0;
    loop {
        match reader.next_message() {
            Ok(Some(m)) => {
                // Any message handed out must be the original one, byte for byte.
                assert_eq!(
                    Some(&m),
                    original.get(n),
                    "{}: message #{n} differs from the original",
                    path.display()
                );
                n += 1;
            }
            Ok(None) => {
                // A changed file never passes as a finished, intact one: the CRCs of the data and
                // summary sections see to that (a cut in the summary reads as truncation).
                assert!(
                    !reader.survival().complete,
                    "{}: mutated file read as complete",
                    path.display()
                );
                return Outcome::Prefix(n);
            }
            Err(_) => return Outcome::Error,
        }
    }
}

#[test]
fn mutated_files_give_errors_or_correct_prefixes_never_panics() {
    let dir = TempDir::new("fuzz");
    let path = dir.path("orig.mcap");
    let spec = SyntheticSpec {
        steps: 60,
        steps_per_iteration: 12,
        ..SyntheticSpec::default()
    };
    write_synthetic(&path, &spec).expect("write");
    let bytes = std::fs::read(&path).expect("read");
    let (original, _, _) = Reader::open(&path).expect("open").read_all().expect("read");
    let mutated = dir.path("mutated.mcap");
    let mut rng = Rng(2026);
    let (mut errors, mut prefixes, mut full, mut unchanged) = (0, 0, 0, 0);
    for case in 0..400 {
        let mut data = bytes.clone();
        match case % 5 {
            0 => data.truncate(rng.below(bytes.len())),
            1 => {
                for _ in 0..1 + rng.below(3) {
                    let i = rng.below(data.len());
                    data[i] ^= 1 << rng.below(8);
                }
            }
            2 => {
                let i = rng.below(data.len());
                data[i] = rng.next() as u8;
                data.truncate(i + 1 + rng.below(bytes.len() - i));
            }
            3 => {
                let start = rng.below(data.len());
                let end = (start + 1 + rng.below(64)).min(data.len());
                data[start..end].fill(0);
            }
            _ => {
                // Random bytes, half of them behind a valid magic + header prefix.
                let keep = if case % 10 == 4 { 0 } else { 40 };
                data.truncate(keep);
                data.extend((0..rng.below(5000)).map(|_| rng.next() as u8));
            }
        }
        if data == bytes {
            unchanged += 1; // e.g. zeroing bytes that were zero already
            continue;
        }
        std::fs::write(&mutated, &data).expect("write mutated");
        match read_and_decode(&mutated, &original) {
            Outcome::Error => errors += 1,
            Outcome::Prefix(n) if n == original.len() => full += 1,
            Outcome::Prefix(_) => prefixes += 1,
        }
        // inspect and compare take the same paths and must not panic either.
        let _ = inspect(&mutated);
        let _ = compare(&path, &mutated, &Tolerances::exact());
    }
    println!(
        "400 cases: {unchanged} unchanged, {errors} errors, {prefixes} correct prefixes, {full} read in full"
    );
    assert!(
        errors > 100,
        "most mutations are detected as errors ({errors})"
    );
    assert!(prefixes > 30, "truncations read as prefixes ({prefixes})");
}
