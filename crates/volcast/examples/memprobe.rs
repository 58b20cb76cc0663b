//! How this machine's memory treats the kernel's access pattern: the cost of a 16-lane
//! 32-bit gather (AVX-512, else two 8-lane AVX2 gathers) as the pages and cache lines it
//! draws from grow, and the latency of a dependent load as the working set grows.
//!
//! The voxel fetches are a third of a dense frame (docs/performance.md); this separates
//! what the cache holds (lines) from what the TLB holds (pages). Random addresses, a loop
//! of independent gathers, TSC cycles per gather (the TSC may tick slower than the core).
//!
//! usage: cargo run --release -p volcast --example memprobe

#[cfg(target_arch = "x86_64")]
mod probe {
    use std::arch::x86_64::*;

    /// xorshift64: reproducible addresses without a dependency.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> usize {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0 as usize
        }
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn gathers_avx512(buf: &[u8], idx: &[i32]) -> (u64, i32) {
        let mut acc = _mm512_setzero_si512();
        let t0 = _rdtsc();
        for ch in idx.chunks_exact(16) {
            let o = _mm512_loadu_si512(ch.as_ptr() as *const _);
            acc = _mm512_add_epi32(
                acc,
                _mm512_i32gather_epi32::<1>(o, buf.as_ptr() as *const _),
            );
        }
        (_rdtsc() - t0, _mm512_reduce_add_epi32(acc))
    }

    #[target_feature(enable = "avx2")]
    unsafe fn gathers_avx2(buf: &[u8], idx: &[i32]) -> (u64, i32) {
        let mut acc = _mm256_setzero_si256();
        let t0 = _rdtsc();
        for ch in idx.chunks_exact(8) {
            let o = _mm256_loadu_si256(ch.as_ptr() as *const _);
            acc = _mm256_add_epi32(
                acc,
                _mm256_i32gather_epi32::<1>(buf.as_ptr() as *const _, o),
            );
        }
        let mut lanes = [0i32; 8];
        _mm256_storeu_si256(lanes.as_mut_ptr() as *mut _, acc);
        (_rdtsc() - t0, lanes.iter().sum())
    }

    /// TSC cycles per 16 gathered words, or `None` without AVX2.
    fn per_gather(buf: &[u8], idx: &[i32]) -> Option<f64> {
        let run = |idx: &[i32]| -> Option<u64> {
            // SAFETY: the features were detected; every index is inside `buf` less 4 bytes.
            let (c, s) = if is_x86_feature_detected!("avx512f") {
                unsafe { gathers_avx512(buf, idx) }
            } else if is_x86_feature_detected!("avx2") {
                unsafe { gathers_avx2(buf, idx) }
            } else {
                return None;
            };
            std::hint::black_box(s);
            Some(c)
        };
        run(idx)?;
        let best = (0..5).filter_map(|_| run(idx)).min()?;
        Some(best as f64 / (idx.len() / 16) as f64)
    }

    /// Nanoseconds per load of a random pointer chase over `bytes`.
    fn chase_ns(bytes: usize, rng: &mut Rng) -> f64 {
        let lines = bytes / 64;
        let mut order: Vec<usize> = (0..lines).collect();
        for i in (1..lines).rev() {
            order.swap(i, rng.next() % (i + 1));
        }
        let mut next = vec![0usize; lines * 8];
        for i in 0..lines {
            next[order[i] * 8] = order[(i + 1) % lines] * 8;
        }
        let steps = 1 << 21;
        let mut p = 0;
        for _ in 0..steps / 4 {
            p = next[p];
        }
        let t = std::time::Instant::now();
        for _ in 0..steps {
            p = next[p];
        }
        std::hint::black_box(p);
        t.elapsed().as_nanos() as f64 / steps as f64
    }

    pub fn main() {
        const PAGE: usize = 4096;
        let pages_max = 16384;
        let buf: Vec<u8> = (0..pages_max * PAGE).map(|i| i as u8).collect();
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        println!("16-lane gather of random 32-bit words, TSC cycles per gather");
        println!(
            "{:>8} {:>14} {:>12} {:>10}",
            "pages", "lines/page", "footprint", "cycles"
        );
        for (pages, lines) in [
            (64, 64),
            (256, 16),
            (256, 1),
            (1024, 1),
            (2048, 1),
            (3072, 1),
            (4096, 1),
            (4096, 16),
            (16384, 1),
        ] {
            let idx: Vec<i32> = (0..1 << 16)
                .map(|_| {
                    let page = rng.next() % pages;
                    // One line per page: any of its 64 (so no cache set fills up).
                    let line = rng.next() % if lines == 1 { 64 } else { lines };
                    (page * PAGE + line * 64 + rng.next() % 60) as i32
                })
                .collect();
            match per_gather(&buf, &idx) {
                Some(c) => println!(
                    "{pages:>8} {lines:>14} {:>9} KB {c:>10.1}",
                    pages * lines.max(1) * 64 / 1024
                ),
                None => {
                    println!("no AVX2 on this CPU: gathers not measured");
                    break;
                }
            }
        }
        println!("\ndependent loads (pointer chase over random lines)");
        for mb in [1, 4, 8, 16, 64] {
            println!(
                "{mb:>4} MB {:>8.1} ns per load",
                chase_ns(mb << 20, &mut rng)
            );
        }
    }
}

fn main() {
    #[cfg(target_arch = "x86_64")]
    probe::main();
    #[cfg(not(target_arch = "x86_64"))]
    println!("memprobe measures x86-64 gathers only");
}
