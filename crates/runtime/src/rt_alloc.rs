//! A global allocator that keeps the real-time thread off the system allocator.
//!
//! iceoryx2 0.10 allocates a small reference-counted state for every loaned sample (one
//! `Rc::new` of about 48 bytes in `Publisher::loan_uninit`), so even a zero-copy publish asks
//! for heap memory. On the thread marked with [`enter_rt_thread`], small requests are served
//! from a fixed pool of blocks claimed with one atomic operation: no system call, no lock, a
//! bounded number of steps. Any thread may free a pool block (a single `fetch_or`). Every other
//! request goes to the wrapped allocator, and so does an RT request the pool cannot serve,
//! which [`rt_pool_misses`] counts (the allocation test asserts it stays 0). Mark only the
//! real-time work itself (enter before the loop, [`leave_rt_thread`] after it): set-up and
//! shutdown logging are not the cycle's and would hide a real miss.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::{Cell, UnsafeCell};
use core::sync::atomic::{AtomicU64, Ordering};

/// Block size and count: 64 blocks of 256 bytes.
const BLOCK: usize = 256;
const BLOCKS: usize = 64;

#[repr(C, align(64))]
struct Pool(UnsafeCell<[u8; BLOCK * BLOCKS]>);
// SAFETY: a block is only touched by the thread that claimed it through `FREE`.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool(UnsafeCell::new([0; BLOCK * BLOCKS]));
/// Bit i set = block i free.
static FREE: AtomicU64 = AtomicU64::new(u64::MAX);
static MISSES: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static RT: Cell<bool> = const { Cell::new(false) };
}

/// Marks the calling thread as the real-time thread: its small allocations use the pool.
pub fn enter_rt_thread() {
    RT.with(|r| r.set(true));
}

/// Ends the real-time section of the calling thread: what it allocates from now on (shutdown
/// logging, summaries) goes to the system allocator and is not counted as a miss, so
/// [`rt_pool_misses`] speaks of the real-time work alone.
pub fn leave_rt_thread() {
    RT.with(|r| r.set(false));
}

/// RT-thread requests the pool could not serve (too large, or the pool was empty).
pub fn rt_pool_misses() -> u64 {
    MISSES.load(Ordering::Relaxed)
}

/// Pool blocks currently handed out.
pub fn rt_pool_in_use() -> u32 {
    FREE.load(Ordering::Relaxed).count_zeros()
}

fn pool_base() -> usize {
    POOL.0.get() as usize
}

/// The wrapper: `RtAllocator(std::alloc::System)` in a binary's `#[global_allocator]`.
pub struct RtAllocator<A>(pub A);

impl<A> RtAllocator<A> {
    fn claim() -> Option<*mut u8> {
        let mut free = FREE.load(Ordering::Relaxed);
        // At most one retry per concurrent free: frees only set bits.
        loop {
            if free == 0 {
                return None;
            }
            let i = free.trailing_zeros() as usize;
            match FREE.compare_exchange_weak(
                free,
                free & !(1 << i),
                Ordering::Acquire,
                Ordering::Relaxed,
            ) {
                Ok(_) => return Some((pool_base() + i * BLOCK) as *mut u8),
                Err(now) => free = now,
            }
        }
    }

    fn pool_index(ptr: *mut u8) -> Option<usize> {
        let p = ptr as usize;
        let base = pool_base();
        (p >= base && p < base + BLOCK * BLOCKS).then(|| (p - base) / BLOCK)
    }
}

unsafe impl<A: GlobalAlloc> GlobalAlloc for RtAllocator<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // try_with: during thread teardown the flag is gone; use the fallback.
        if RT.try_with(|r| r.get()).unwrap_or(false) {
            if layout.size() <= BLOCK && layout.align() <= 64 {
                if let Some(p) = Self::claim() {
                    return p;
                }
            }
            MISSES.fetch_add(1, Ordering::Relaxed);
        }
        self.0.alloc(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        match Self::pool_index(ptr) {
            Some(i) => {
                FREE.fetch_or(1 << i, Ordering::Release);
            }
            None => self.0.dealloc(ptr, layout),
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if Self::pool_index(ptr).is_none() && !RT.try_with(|r| r.get()).unwrap_or(false) {
            return self.0.realloc(ptr, layout, new_size);
        }
        if Self::pool_index(ptr).is_some() && new_size <= BLOCK {
            return ptr;
        }
        let new_layout = Layout::from_size_align_unchecked(new_size, layout.align());
        let new = self.alloc(new_layout);
        if !new.is_null() {
            core::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
            self.dealloc(ptr, layout);
        }
        new
    }
}
