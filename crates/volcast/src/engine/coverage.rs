//! Which of a subtile's candidate leaves each of its pixels sees.
//!
//! A subtile of the frustum scheme hands its rays the leaves whose footprint
//! ([`super::bins::Footprint`]) holds their pixel, not the union over the subtile: the
//! kernel then filters far fewer samples. Testing every candidate per ray costs a compare
//! per pair (and a mispredicted branch where it is unpredictable); instead each
//! candidate's footprint becomes a 64-bit mask of the subtile's pixels (at most 8 × 8), and
//! one 64 × 64 bit-matrix transpose turns the candidates' masks into each pixel's set of
//! candidates.

/// Side of the largest subtile a [`Coverage`] describes.
pub const SIDE: u32 = 8;

/// Per pixel (row-major, `SIDE` wide) of a subtile: the set of up to 64 candidates whose
/// rectangle holds it (bit `c` for candidate `c`).
pub struct Coverage {
    by_pixel: [u64; 64],
}

impl Coverage {
    /// From the candidates' inclusive pixel rectangles `[x0, x1] × [y0, y1]`, relative to
    /// the subtile and clipped to it (at most 64 candidates, each non-empty).
    pub fn new(rects: impl Iterator<Item = ([u32; 2], [u32; 2])>) -> Coverage {
        let mut m = [0u64; 64];
        for (c, (x, y)) in rects.enumerate() {
            debug_assert!(c < 64 && x[0] <= x[1] && y[0] <= y[1] && x[1] < SIDE && y[1] < SIDE);
            let cols = (1u64 << (x[1] + 1)) - (1u64 << x[0]);
            // One bit per covered row, at the row's first pixel; the product copies the
            // column bits into each (they fit in a row's 8 bits).
            const FIRST: u64 = 0x0101_0101_0101_0101;
            let rows = (FIRST >> (SIDE * (SIDE - 1 - y[1]))) & (FIRST << (SIDE * y[0]));
            m[c] = cols * rows;
        }
        transpose(&mut m);
        Coverage { by_pixel: m }
    }

    /// The candidates holding pixel `(x, y)` of the subtile.
    #[inline]
    pub fn at(&self, x: u32, y: u32) -> u64 {
        self.by_pixel[(x + SIDE * y) as usize]
    }
}

/// Transposes a 64 × 64 bit matrix in place: bit `j` of `a[i]` becomes bit `i` of `a[j]`
/// (blocks of half the size swapped across the diagonal, six rounds).
fn transpose(a: &mut [u64; 64]) {
    let mut j = 32;
    let mut mask: u64 = 0x0000_0000_FFFF_FFFF;
    while j != 0 {
        let mut k = 0;
        while k < 64 {
            // Swap the high j bits of a[k] with the low j bits of a[k + j].
            let t = ((a[k] >> j) ^ a[k + j]) & mask;
            a[k] ^= t << j;
            a[k + j] ^= t;
            k = (k + j + 1) & !j;
        }
        j >>= 1;
        mask ^= mask << j;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_moves_every_bit_across_the_diagonal() {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut a = [0u64; 64];
        for w in a.iter_mut() {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            *w = s;
        }
        let orig = a;
        transpose(&mut a);
        for (i, row) in orig.iter().enumerate() {
            for (j, col) in a.iter().enumerate() {
                assert_eq!(col >> i & 1, row >> j & 1, "bit {j} of row {i}");
            }
        }
    }

    #[test]
    fn each_pixel_sees_the_rectangles_that_hold_it() {
        let rects = [
            ([0, 7], [0, 7]),
            ([2, 2], [5, 5]),
            ([3, 6], [0, 1]),
            ([0, 0], [7, 7]),
            ([7, 7], [0, 7]),
        ];
        let cov = Coverage::new(rects.iter().copied());
        for y in 0..SIDE {
            for x in 0..SIDE {
                let want = rects
                    .iter()
                    .enumerate()
                    .filter(|(_, (rx, ry))| rx[0] <= x && x <= rx[1] && ry[0] <= y && y <= ry[1])
                    .fold(0u64, |m, (c, _)| m | 1 << c);
                assert_eq!(cov.at(x, y), want, "pixel ({x}, {y})");
            }
        }
    }
}
