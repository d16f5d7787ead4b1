//! A counting global allocator, the one the control path's "no heap allocation" is checked
//! with: a thread marks itself while it steps, and every allocation made on a marked thread is
//! counted, with its bytes. The controller node reports the count (zero when the loop keeps
//! its promise); the allocation tests assert it. Install it with
//! `#[global_allocator] static A: pushcore::counting::Counting = pushcore::counting::Counting;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The system allocator, counting what marked threads allocate.
#[derive(Debug)]
pub struct Counting;

static COUNT: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static MARKED: Cell<bool> = const { Cell::new(false) };
    /// This thread's own allocations and bytes while marked (tests counting on parallel
    /// threads do not disturb each other).
    static OWN: Cell<(u64, u64)> = const { Cell::new((0, 0)) };
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

fn note(bytes: usize) {
    // `try_with`: the thread-local may be gone while a thread exits.
    if MARKED.try_with(Cell::get).unwrap_or(false) {
        COUNT.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(bytes as u64, Ordering::Relaxed);
        let _ = OWN.try_with(|c| {
            let (n, b) = c.get();
            c.set((n + 1, b + bytes as u64));
        });
    }
}

/// Counts the allocations of the calling thread from now on (`true`) or stops (`false`).
pub fn mark(on: bool) {
    MARKED.with(|m| m.set(on));
}

/// Allocations counted so far (on every marked thread).
pub fn count() -> u64 {
    COUNT.load(Ordering::Relaxed)
}

/// Bytes of the allocations counted so far.
pub fn bytes() -> u64 {
    BYTES.load(Ordering::Relaxed)
}

/// The allocations and bytes the calling thread makes while running `f` (marked for the call
/// only; other threads' allocations do not count).
pub fn counted<R>(f: impl FnOnce() -> R) -> (R, u64, u64) {
    let (n0, b0) = OWN.with(Cell::get);
    let was = MARKED.with(Cell::get);
    mark(true);
    let r = f();
    mark(was);
    let (n1, b1) = OWN.with(Cell::get);
    (r, n1 - n0, b1 - b0)
}
