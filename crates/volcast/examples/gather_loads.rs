//! Gather instructions against scalar loads on an AVX2 CPU, as the AVX2 kernel fetches:
//! eight 32-bit words at byte offsets (`vpgatherdd ymm` or eight loads), four such rows
//! sharing their offsets (a cell's corners), and a table's entries `i` and `i + 1` for
//! opacity and colour (two `vpgatherdq ymm` pairs, or eight 16-byte loads and a
//! transpose). Throughput of independent fetches from a 64 KB table, nanoseconds each.
//!
//! `cargo run --release -p volcast --example gather_loads [span]` (span: bytes the offsets
//! spread over, default 16384). Session 13 measured on AMD Zen 1: 8.0–8.5 ns per
//! `vpgatherdd ymm`, 2.4 ns per row of eight loads (four rows sharing offsets), which is
//! why `RenderOptions::gathers` defaults to loads (docs/performance.md).

#[cfg(target_arch = "x86_64")]
mod bench {
    use std::arch::x86_64::*;
    use std::hint::black_box;
    use std::time::Instant;

    const REPS: usize = 400;

    fn offsets(span: usize) -> Vec<i32> {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        (0..4096)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x as usize % span) as i32
            })
            .collect()
    }

    fn ns(t: Instant, n: usize) -> f64 {
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    }

    #[target_feature(enable = "avx2")]
    unsafe fn words(p: *const u8, ix: &[u32; 8]) -> __m256i {
        let ld = |l: usize| (p.add(ix[l] as usize) as *const i32).read_unaligned();
        _mm256_setr_epi32(ld(0), ld(1), ld(2), ld(3), ld(4), ld(5), ld(6), ld(7))
    }

    #[target_feature(enable = "avx2")]
    unsafe fn lanes(x: __m256i) -> [u32; 8] {
        let mut a = [0u32; 8];
        _mm256_storeu_si256(a.as_mut_ptr() as *mut _, x);
        a
    }

    #[target_feature(enable = "avx2")]
    pub unsafe fn run(span: usize) {
        let table = vec![1u8; (span + 64).max(1 << 16)];
        let p = table.as_ptr();
        let idx = offsets(span);
        let n = idx.len() / 8;
        let at = |k: usize| _mm256_loadu_si256(idx.as_ptr().add(8 * k) as *const _);
        let rows = [0usize, 256, 256 * 64, 256 * 65];

        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                acc = _mm256_add_epi32(acc, _mm256_i32gather_epi32::<1>(p as *const i32, at(k)));
            }
        }
        let gather = ns(t, REPS * n);
        black_box(acc);

        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                acc = _mm256_add_epi32(acc, words(p, &lanes(at(k))));
            }
        }
        let loads = ns(t, REPS * n);
        black_box(acc);

        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                let o = at(k);
                for r in rows {
                    let w = _mm256_i32gather_epi32::<1>(p.add(r) as *const i32, o);
                    acc = _mm256_add_epi32(acc, w);
                }
            }
        }
        let gather4 = ns(t, REPS * n * 4);
        black_box(acc);

        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                let ix = lanes(at(k));
                for r in rows {
                    acc = _mm256_add_epi32(acc, words(p.add(r), &ix));
                }
            }
        }
        let loads4 = ns(t, REPS * n * 4);
        black_box(acc);

        // Entries i and i + 1 of two 32-bit tables: four 64-bit gathers of four lanes...
        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                let o = _mm256_srli_epi32::<3>(at(k));
                for half in [_mm256_castsi256_si128(o), _mm256_extracti128_si256::<1>(o)] {
                    for tab in [p, p.add(8)] {
                        let w = _mm256_i32gather_epi64::<4>(tab as *const i64, half);
                        acc = _mm256_add_epi64(acc, w);
                    }
                }
            }
        }
        let pairs_gather = ns(t, REPS * n);
        black_box(acc);

        // ... or eight 16-byte loads of interleaved entries and a 4 × 4 transpose per half.
        let t = Instant::now();
        let mut acc = _mm256_setzero_si256();
        for _ in 0..REPS {
            for k in 0..n {
                let ix = lanes(at(k));
                let ld = |l: usize| _mm_loadu_si128(p.add(ix[l] as usize) as *const _);
                let r0 = _mm256_set_m128i(ld(4), ld(0));
                let r1 = _mm256_set_m128i(ld(5), ld(1));
                let r2 = _mm256_set_m128i(ld(6), ld(2));
                let r3 = _mm256_set_m128i(ld(7), ld(3));
                let t0 = _mm256_unpacklo_epi32(r0, r1);
                let t1 = _mm256_unpackhi_epi32(r0, r1);
                let t2 = _mm256_unpacklo_epi32(r2, r3);
                let t3 = _mm256_unpackhi_epi32(r2, r3);
                let a =
                    _mm256_add_epi32(_mm256_unpacklo_epi64(t0, t2), _mm256_unpackhi_epi64(t0, t2));
                let b =
                    _mm256_add_epi32(_mm256_unpacklo_epi64(t1, t3), _mm256_unpackhi_epi64(t1, t3));
                acc = _mm256_add_epi32(acc, _mm256_add_epi32(a, b));
            }
        }
        let pairs_loads = ns(t, REPS * n);
        black_box(acc);

        println!("offsets over {span} bytes: ns per fetch of eight lanes (throughput)");
        println!("  vpgatherdd ymm                        {gather:6.2}");
        println!(
            "  eight loads                           {loads:6.2}  ({:.2}×)",
            loads / gather
        );
        println!("  vpgatherdd ymm, four rows, same lanes {gather4:6.2}");
        println!(
            "  eight loads, four rows, same offsets  {loads4:6.2}  ({:.2}×)",
            loads4 / gather4
        );
        println!("  table pairs: four vpgatherdq ymm      {pairs_gather:6.2}");
        println!(
            "  table pairs: 8 × 16-byte loads        {pairs_loads:6.2}  ({:.2}×)",
            pairs_loads / pairs_gather
        );
    }
}

fn main() {
    let span = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(16384usize)
        .clamp(64, 1 << 24);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU reported AVX2.
        unsafe { bench::run(span) };
        return;
    }
    eprintln!("gather_loads needs an x86-64 CPU with AVX2");
}
