//! Counting the heap allocations a piece of code makes on its thread, for the tests that
//! prove a real-time path allocates nothing. One allocator wrapper for all of them:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: CountingAlloc<std::alloc::System> = CountingAlloc(std::alloc::System);
//! let (result, n) = allocations(|| hot_path());
//! assert_eq!(n, 0);
//! ```
//!
//! Under the real-time pool (`RtAllocator<CountingAlloc<System>>`) it counts only what the
//! pool could not serve, which is what reaches the system allocator.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::Cell;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// Wraps an allocator; counts allocations (and reallocations) of a thread inside
/// [`allocations`].
pub struct CountingAlloc<A>(pub A);

fn count() {
    // try_with: during thread teardown the thread-locals are gone.
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    }
}

// SAFETY: every call is passed on unchanged to the wrapped allocator.
unsafe impl<A: GlobalAlloc> GlobalAlloc for CountingAlloc<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        self.0.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        self.0.dealloc(ptr, layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        self.0.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        self.0.realloc(ptr, layout, new_size)
    }
}

/// Runs `f` on this thread and returns its result with the number of allocations it made
/// (only those of this thread; only when a [`CountingAlloc`] is the global allocator).
pub fn allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = COUNT.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, COUNT.with(Cell::get) - before)
}
