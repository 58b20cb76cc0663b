//! What a gather costs on this CPU: throughput of independent 32-bit gathers from a table
//! in L1, as the kernel issues them — 16 lanes (`vpgatherdd zmm`), 16 lanes with only 4
//! enabled, two 8-lane halves (`vpgatherdd ymm`), and 8 × 64 bits (`vpgatherdq zmm`, the
//! table lookups' pairs) — and the latency of a dependent 16-lane gather.
//!
//! `cargo run --release -p volcast --example gather_cost [stride]` (stride in 32-bit
//! entries between lanes; 64 puts every lane on its own line). Nanoseconds per gather;
//! AVX-512 CPUs only. Session 12 found a masked gather costing nearly a full one, which is
//! why a part-empty batch costs as much as a full one (docs/performance.md).

#[cfg(target_arch = "x86_64")]
mod bench {
    use std::arch::x86_64::*;
    use std::hint::black_box;
    use std::time::Instant;

    const ROUNDS: usize = 4_000_000;
    const CHAINS: usize = 8;

    fn per_gather(t: Instant, gathers: usize) -> f64 {
        t.elapsed().as_secs_f64() * 1e9 / gathers as f64
    }

    #[target_feature(enable = "avx512f,avx2")]
    pub unsafe fn run(stride: i32) {
        let table: Vec<i32> = (0..1 << 16).collect();
        let t = table.as_ptr();
        let lanes = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let base = _mm512_mullo_epi32(lanes, _mm512_set1_epi32(stride.clamp(1, 4000)));
        let start: [__m512i; CHAINS] =
            std::array::from_fn(|k| _mm512_add_epi32(base, _mm512_set1_epi32(3 * k as i32)));
        let flip = _mm512_set1_epi32(1);
        let mut acc = _mm512_setzero_si512();

        let mut idx = start;
        let t0 = Instant::now();
        for _ in 0..ROUNDS {
            for i in idx.iter_mut() {
                acc = _mm512_add_epi32(acc, _mm512_i32gather_epi32::<4>(*i, t));
                *i = _mm512_xor_si512(*i, flip);
            }
        }
        let full = per_gather(t0, ROUNDS * CHAINS);

        let mut idx = start;
        let t0 = Instant::now();
        for _ in 0..ROUNDS {
            for i in idx.iter_mut() {
                let z = _mm512_setzero_si512();
                let g = _mm512_mask_i32gather_epi32::<4>(z, 0x000F, *i, t);
                acc = _mm512_add_epi32(acc, g);
                *i = _mm512_xor_si512(*i, flip);
            }
        }
        let four = per_gather(t0, ROUNDS * CHAINS);

        let mut idx = start;
        let t0 = Instant::now();
        for _ in 0..ROUNDS {
            for i in idx.iter_mut() {
                let lo = _mm256_i32gather_epi32::<4>(t, _mm512_castsi512_si256(*i));
                let hi = _mm256_i32gather_epi32::<4>(t, _mm512_extracti64x4_epi64::<1>(*i));
                let g = _mm512_inserti64x4::<1>(_mm512_castsi256_si512(lo), hi);
                acc = _mm512_add_epi32(acc, g);
                *i = _mm512_xor_si512(*i, flip);
            }
        }
        let halves = per_gather(t0, ROUNDS * CHAINS);

        let mut idx = start;
        let t0 = Instant::now();
        for _ in 0..ROUNDS {
            for i in idx.iter_mut() {
                let g = _mm512_i32gather_epi64::<4>(_mm512_castsi512_si256(*i), t as *const i64);
                acc = _mm512_add_epi32(acc, g);
                *i = _mm512_xor_si512(*i, flip);
            }
        }
        let pairs = per_gather(t0, ROUNDS * CHAINS);

        let mut d = _mm512_setzero_si512();
        let mask = _mm512_set1_epi32((1 << 16) - 1);
        let t0 = Instant::now();
        for _ in 0..ROUNDS {
            d = _mm512_i32gather_epi32::<4>(_mm512_and_si512(d, mask), t);
        }
        let latency = per_gather(t0, ROUNDS);
        black_box((acc, d));

        println!("stride {stride}: ns per gather (throughput unless noted)");
        println!("  vpgatherdd zmm, 16 lanes        {full:6.2}");
        println!(
            "  vpgatherdd zmm, 4 of 16 lanes   {four:6.2}  ({:.2}× a full one)",
            four / full
        );
        println!(
            "  2 × vpgatherdd ymm, 8 lanes     {halves:6.2}  ({:.2}×)",
            halves / full
        );
        println!(
            "  vpgatherdq zmm, 8 × 64 bits     {pairs:6.2}  ({:.2}×)",
            pairs / full
        );
        println!("  vpgatherdd zmm, dependent       {latency:6.2}  (latency)");
    }
}

fn main() {
    let stride = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU reported AVX-512F (and so AVX2).
        unsafe { bench::run(stride) };
        return;
    }
    eprintln!("gather_cost needs an x86-64 CPU with AVX-512F");
}
