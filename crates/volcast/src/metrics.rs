//! Image comparison: PSNR, SSIM and the largest channel error between two 8-bit RGBA
//! images of the same size (used by `volcast compare` and by tests).

/// How two images differ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Peak signal-to-noise ratio over R, G, B in dB (infinite when identical).
    pub psnr_db: f64,
    /// Mean structural similarity of the luma, 8×8 windows with stride 4.
    pub ssim: f64,
    /// Largest absolute difference of any R, G, B or A value (0–255).
    pub max_channel_error: u8,
}

/// Compares two RGBA8 images of `width × height`.
pub fn compare_rgba8(a: &[u8], b: &[u8], width: u32, height: u32) -> Comparison {
    assert_eq!(a.len(), b.len(), "images differ in size");
    assert_eq!(a.len(), width as usize * height as usize * 4);
    let mut se = 0.0f64;
    let mut max_err = 0u8;
    for (pa, pb) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for c in 0..4 {
            let d = pa[c].abs_diff(pb[c]);
            max_err = max_err.max(d);
            if c < 3 {
                se += (d as f64).powi(2);
            }
        }
    }
    let n = (a.len() / 4 * 3) as f64;
    let mse = se / n.max(1.0);
    let psnr_db = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    Comparison {
        psnr_db,
        ssim: ssim_luma(a, b, width as usize, height as usize),
        max_channel_error: max_err,
    }
}

fn luma(px: &[u8]) -> Vec<f64> {
    px.chunks_exact(4)
        .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
        .collect()
}

fn ssim_luma(a: &[u8], b: &[u8], w: usize, h: usize) -> f64 {
    let (la, lb) = (luma(a), luma(b));
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let win = 8.min(w).min(h);
    let step = (win / 2).max(1);
    let (mut total, mut count) = (0.0, 0usize);
    let mut y = 0;
    while y + win <= h {
        let mut x = 0;
        while x + win <= w {
            let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for yy in y..y + win {
                for xx in x..x + win {
                    let (p, q) = (la[yy * w + xx], lb[yy * w + xx]);
                    sa += p;
                    sb += q;
                    saa += p * p;
                    sbb += q * q;
                    sab += p * q;
                }
            }
            let n = (win * win) as f64;
            let (ma, mb) = (sa / n, sb / n);
            let va = saa / n - ma * ma;
            let vb = sbb / n - mb * mb;
            let cov = sab / n - ma * mb;
            total += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            count += 1;
            x += step;
        }
        y += step;
    }
    if count == 0 {
        1.0
    } else {
        total / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_and_a_known_error() {
        let a = vec![100u8; 16 * 16 * 4];
        let c = compare_rgba8(&a, &a, 16, 16);
        assert!(
            c.psnr_db.is_infinite() && (c.ssim - 1.0).abs() < 1e-12 && c.max_channel_error == 0
        );
        // Every R, G, B off by 5: MSE 25 → PSNR = 10 log10(65025 / 25) ≈ 34.15 dB.
        let b: Vec<u8> = a
            .iter()
            .enumerate()
            .map(|(i, &v)| if i % 4 == 3 { v } else { v + 5 })
            .collect();
        let c = compare_rgba8(&a, &b, 16, 16);
        assert!((c.psnr_db - 10.0 * (65025.0f64 / 25.0).log10()).abs() < 1e-9);
        assert_eq!(c.max_channel_error, 5);
    }
}
