//! Per-ray cost probe (cargo feature `ray-cycles`, off by default): the TSC cycles of
//! every kernel call with the ray's evaluated and block-skipped samples and its ranges,
//! so that a least-squares fit splits the kernel's time into a cost per ray, per range
//! and per sample (`bench/ray-cycles.py`). Whole-frame timings cannot separate those.
//! Without the feature every function here is empty and the engine is unchanged.

#[cfg(all(feature = "ray-cycles", target_arch = "x86_64"))]
mod on {
    use std::cell::RefCell;
    use std::sync::Mutex;

    /// One kernel call: evaluated samples, block-skipped samples, ranges, TSC cycles.
    pub type Row = [u64; 4];

    static DONE: Mutex<Vec<Row>> = Mutex::new(Vec::new());

    thread_local! {
        static ROWS: RefCell<Vec<Row>> = const { RefCell::new(Vec::new()) };
    }

    #[inline]
    pub fn start() -> u64 {
        // SAFETY: RDTSC exists on every x86_64 CPU.
        unsafe { core::arch::x86_64::_rdtsc() }
    }

    #[inline]
    pub fn record(t0: u64, evaluated: u32, block_skipped: u32, ranges: u32) {
        let dt = start().wrapping_sub(t0);
        ROWS.with(|r| {
            let mut r = r.borrow_mut();
            r.push([evaluated as u64, block_skipped as u64, ranges as u64, dt]);
            if r.len() >= 4096 {
                DONE.lock().expect("no panic while held").append(&mut r);
            }
        });
    }

    /// Everything recorded so far (this thread's rest included), emptied.
    pub fn take() -> Vec<Row> {
        let mut done = DONE.lock().expect("no panic while held");
        ROWS.with(|r| done.append(&mut r.borrow_mut()));
        std::mem::take(&mut *done)
    }
}

#[cfg(all(feature = "ray-cycles", target_arch = "x86_64"))]
pub use on::{record, start, take};

#[cfg(not(all(feature = "ray-cycles", target_arch = "x86_64")))]
mod off {
    #[inline(always)]
    pub fn start() -> u64 {
        0
    }

    #[inline(always)]
    pub fn record(_t0: u64, _evaluated: u32, _block_skipped: u32, _ranges: u32) {}

    /// Nothing is recorded without the feature.
    pub fn take() -> Vec<[u64; 4]> {
        Vec::new()
    }
}

#[cfg(not(all(feature = "ray-cycles", target_arch = "x86_64")))]
pub use off::{record, start, take};
