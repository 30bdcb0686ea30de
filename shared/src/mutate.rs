//! Bent inputs for robustness tests: a valid encoding with bytes flipped, dropped, inserted,
//! repeated or cut, a digit turned into a number no field holds, or plain noise. Every crate's
//! decoder tests draw from this one mutator (deterministic from its seed, no dependencies), so
//! "a value or an error, never a panic" is checked the same way everywhere.

/// A deterministic mutator (SplitMix64).
#[derive(Debug, Clone)]
pub struct Mutator {
    state: u64,
}

impl Mutator {
    /// A mutator whose sequence is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            // The modulo bias over 2^64 is far below what a test can notice.
            (self.next_u64() % n as u64) as usize
        }
    }

    /// A random byte.
    pub fn byte(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }

    /// `seed` bent by one to four random edits, or (one time in twenty) up to 63 bytes of noise.
    pub fn mutate(&mut self, seed: &[u8]) -> Vec<u8> {
        if self.below(20) == 0 {
            let n = self.below(64);
            return (0..n).map(|_| self.byte()).collect();
        }
        let mut b = seed.to_vec();
        for _ in 0..1 + self.below(4) {
            let len = b.len();
            match self.below(6) {
                0 if len > 0 => {
                    let i = self.below(len);
                    b[i] = self.byte();
                }
                1 if len > 0 => {
                    let i = self.below(len);
                    let j = (i + 1 + self.below(8)).min(len);
                    b.drain(i..j);
                }
                2 => {
                    let i = self.below(len + 1);
                    let extra: Vec<u8> = (0..1 + self.below(7)).map(|_| self.byte()).collect();
                    b.splice(i..i, extra);
                }
                3 if len > 0 => {
                    let i = self.below(len);
                    let j = (i + 1 + self.below(16)).min(len);
                    let copy = b[i..j].to_vec();
                    b.splice(j..j, copy);
                }
                4 => b.truncate(self.below(len + 1)),
                _ => {
                    let digits: Vec<usize> = (0..len).filter(|&i| b[i].is_ascii_digit()).collect();
                    if !digits.is_empty() {
                        let i = digits[self.below(digits.len())];
                        let big: &[u8] =
                            [b"1e999".as_slice(), b"-1", b"18446744073709551616"][self.below(3)];
                        b.splice(i..i + 1, big.iter().copied());
                    }
                }
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_bends_the_same_way_and_edits_stay_bounded() {
        let seed = br#"{"schema":1,"seq":42}"#;
        let (mut a, mut b) = (Mutator::new(7), Mutator::new(7));
        let mut changed = 0;
        for _ in 0..1000 {
            let (x, y) = (a.mutate(seed), b.mutate(seed));
            assert_eq!(x, y);
            // Four edits of at most 20 bytes each, or 63 bytes of noise.
            assert!(
                x.len() <= seed.len() + 4 * 20 || x.len() < 64,
                "{}",
                x.len()
            );
            changed += usize::from(x != seed);
        }
        assert!(changed > 900, "{changed} of 1000 changed");
        assert_eq!(Mutator::new(1).below(0), 0);
    }
}
