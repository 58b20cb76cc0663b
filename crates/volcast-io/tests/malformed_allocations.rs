//! No file in `tests/malformed/` may make a reader ask for a huge allocation: a lying
//! header must be caught before anything is sized by it. A counting allocator records the
//! largest single request while each file loads (this test binary only).

mod malformed_support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use volcast_io::{load, LoadOptions};

struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

/// The largest request any reader may make for these files, all a few KB: far above what
/// parsing them needs, far below what their lying headers claim.
const LIMIT: usize = 64 << 20;

#[test]
fn no_malformed_file_asks_for_a_huge_allocation() {
    for f in malformed_support::files() {
        LARGEST.store(0, Ordering::Relaxed);
        let result = load(f.to_str().unwrap(), &LoadOptions::default());
        let largest = LARGEST.load(Ordering::Relaxed);
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(result.is_err(), "{name} loaded");
        println!("{name}: largest allocation {largest} bytes");
        assert!(
            largest <= LIMIT,
            "{name}: a reader asked for {largest} bytes at once"
        );
    }
}
