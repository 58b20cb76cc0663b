//! Transparent huge pages for the voxel arrays the kernel gathers from.
//!
//! Why: a frame's gathers read lines spread over many 4 KB pages, and each new page
//! costs a page walk; on 2 MB pages the walks go. Measured on the 2-core Intel Xeon guest
//! (session 12, both arms side by side in one process, docs/kernel.md): the bricked
//! copy on huge pages gives 1.02–1.04× faster frames than the same copy on 4 KB pages.
//! The volume's own (linear) array is left as it is: moving it onto huge pages in place
//! (`MADV_COLLAPSE`) measured 0.97–1.03, noise, for 16–30 ms of copying per volume.
//!
//! Linux only (`madvise`); elsewhere, and where THP is off (`never`), this does nothing
//! and frames are the same. The advice changes where the bytes live, never what they are.

/// Bytes of a huge page on x86-64 and aarch64 Linux.
const HUGE: usize = 2 << 20;

/// The 2 MB-aligned pages wholly inside `[ptr, ptr + len)`, as (start, length).
fn inner(ptr: *const u8, len: usize) -> Option<(usize, usize)> {
    let start = ptr as usize;
    let lo = start.checked_add(HUGE - 1)? & !(HUGE - 1);
    let hi = start.checked_add(len)? & !(HUGE - 1);
    (hi > lo).then(|| (lo, hi - lo))
}

#[cfg(target_os = "linux")]
fn madvise(ptr: *const u8, len: usize, advice: libc::c_int) -> bool {
    let Some((lo, n)) = inner(ptr, len) else {
        return false;
    };
    // SAFETY: the range lies inside a live allocation the caller owns or borrows;
    // these advices never change its contents, only the pages behind it.
    unsafe { libc::madvise(lo as *mut libc::c_void, n, advice) == 0 }
}

/// Asks for huge pages behind a fresh allocation before it is first written, so its
/// first touch maps them at once (THP `madvise` mode grants them only to advised
/// ranges). Returns whether the kernel took the advice.
pub(crate) fn advise_before_fill(ptr: *const u8, len: usize) -> bool {
    #[cfg(target_os = "linux")]
    {
        madvise(ptr, len, libc::MADV_HUGEPAGE)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (ptr, len);
        false
    }
}

/// Bytes of `[ptr, ptr + len)`'s mappings that sit on huge pages, from
/// `/proc/self/smaps` (`AnonHugePages` and `FilePmdMapped` of every mapping the range
/// overlaps, at most `len`); `None` where the file cannot be read.
pub fn huge_bytes(ptr: *const u8, len: usize) -> Option<usize> {
    let smaps = std::fs::read_to_string("/proc/self/smaps").ok()?;
    let (start, end) = (ptr as usize, ptr as usize + len);
    let mut overlaps = false;
    let mut total = 0usize;
    for line in smaps.lines() {
        let mut words = line.split_whitespace();
        let Some(first) = words.next() else { continue };
        if let Some((a, b)) = first.split_once('-') {
            if let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16)) {
                overlaps = a < end && start < b;
                continue;
            }
        }
        if overlaps && (first == "AnonHugePages:" || first == "FilePmdMapped:") {
            let kb: usize = words.next().and_then(|w| w.parse().ok()).unwrap_or(0);
            total += kb * 1024;
        }
    }
    Some(total.min(len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inner_pages_are_aligned_and_inside() {
        let base = 7 * HUGE + 100;
        let (lo, n) = inner(base as *const u8, 3 * HUGE).unwrap();
        assert_eq!((lo, n), (8 * HUGE, 2 * HUGE));
        assert!(inner(base as *const u8, HUGE).is_none());
        assert_eq!(inner((4 * HUGE) as *const u8, HUGE), Some((4 * HUGE, HUGE)));
        assert!(inner(usize::MAX as *const u8, 10).is_none());
    }
}
