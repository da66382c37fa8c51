//! A counting wrapper of the system allocator, for the memory benchmarks:
//! the bytes of live heap allocations and their high-water mark since the
//! last [`reset_peak`], exact to the byte and free of the page granularity
//! and allocator slack that make a child's peak RSS scatter from run to run.
//!
//! The binary installs it as its global allocator (`src/main.rs`); counting
//! is off until [`enable`] (the benchmark children turn it on), so other
//! runs pay one relaxed load per allocation. The counters are measurements
//! of the process, never inputs of a result.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};

static ENABLED: AtomicBool = AtomicBool::new(false);
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, counting the bytes it hands out while enabled.
pub struct Counting;

impl Counting {
    #[inline]
    fn grow(by: usize) {
        let now = LIVE.fetch_add(by, Relaxed) + by;
        PEAK.fetch_max(now, Relaxed);
    }

    #[inline]
    fn shrink(by: usize) {
        // Saturating: a block allocated before counting began may be freed
        // after (its bytes were never added).
        let _ = LIVE.fetch_update(Relaxed, Relaxed, |v| Some(v.saturating_sub(by)));
    }
}

// SAFETY: every call is forwarded to `System` unchanged; the wrapper only
// counts sizes.
unsafe impl GlobalAlloc for Counting {
    #[inline]
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() && ENABLED.load(Relaxed) {
            Self::grow(layout.size());
        }
        p
    }

    #[inline]
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() && ENABLED.load(Relaxed) {
            Self::grow(layout.size());
        }
        p
    }

    #[inline]
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        if ENABLED.load(Relaxed) {
            Self::shrink(layout.size());
        }
    }

    #[inline]
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() && ENABLED.load(Relaxed) {
            if new_size >= layout.size() {
                Self::grow(new_size - layout.size());
            } else {
                Self::shrink(layout.size() - new_size);
            }
        }
        p
    }
}

/// Starts counting (from zero live bytes: blocks allocated before are not
/// seen, and their frees are not subtracted below zero).
pub fn enable() {
    ENABLED.store(true, Relaxed);
}

/// Whether counting is on (false in a process without [`Counting`] as its
/// allocator, where the counters stay zero).
pub fn enabled() -> bool {
    ENABLED.load(Relaxed)
}

/// Live heap bytes allocated since [`enable`] and not yet freed.
pub fn live_bytes() -> usize {
    LIVE.load(Relaxed)
}

/// The highest [`live_bytes`] since the last [`reset_peak`].
pub fn peak_bytes() -> usize {
    PEAK.load(Relaxed)
}

/// Restarts the high-water mark at the bytes live now.
pub fn reset_peak() {
    PEAK.store(LIVE.load(Relaxed), Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Consistency check: blocks allocated, grown, shrunk and freed through
    /// the wrapper move the live count by their sizes, and the peak holds
    /// the highest live count since the reset (other threads of the test
    /// binary allocate through `System`, not through this wrapper).
    #[test]
    fn counts_the_bytes_it_hands_out() {
        enable();
        let a = Counting;
        let layout = Layout::from_size_align(4096, 8).unwrap();
        reset_peak();
        let (live0, peak0) = (live_bytes(), peak_bytes());
        assert_eq!(peak0, live0);
        unsafe {
            let p = a.alloc(layout);
            assert!(!p.is_null());
            assert_eq!(live_bytes(), live0 + 4096);
            let p = a.realloc(p, layout, 10_000);
            assert!(!p.is_null());
            assert_eq!(live_bytes(), live0 + 10_000);
            let grown = Layout::from_size_align(10_000, 8).unwrap();
            let p = a.realloc(p, grown, 1000);
            assert_eq!(live_bytes(), live0 + 1000);
            a.dealloc(p, Layout::from_size_align(1000, 8).unwrap());
            let z = a.alloc_zeroed(layout);
            assert!(std::slice::from_raw_parts(z, 4096).iter().all(|&b| b == 0));
            a.dealloc(z, layout);
        }
        assert_eq!(live_bytes(), live0);
        assert_eq!(peak_bytes(), live0 + 10_000);
        reset_peak();
        assert_eq!(peak_bytes(), live0);
    }
}
