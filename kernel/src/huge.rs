//! Transparent huge pages for the buffers the kernel samples (#16, "fewer
//! gathers per sample": `madvise(MADV_HUGEPAGE)`).
//!
//! A ray walks the volume in every direction, so its samples land on
//! pages all over the buffer: with 4 KiB pages a 16 MiB volume is 4096
//! pages, twice what the second-level TLB of a Zen 2 core holds (2048
//! entries), and every step that lands on a page out of the TLB pays a
//! page walk. Transparent huge pages (2 MiB) cover the same buffer with 8
//! entries, but the machines this runs on enable them only where a
//! mapping asks (`/sys/kernel/mm/transparent_hugepage/enabled` =
//! `madvise`). So every large buffer the kernel samples — the padded
//! lattice of a volume or member, in-memory rank files, bricks in memory,
//! precomputed gradients, memory-mapped rank files — is advised as it is
//! allocated, before it is filled (a page is given its size when it is
//! faulted in). A large allocation is fresh pages from the system (glibc
//! maps it); memory the allocator hands out again keeps the pages it has
//! (the advice then applies to pages faulted in later, and khugepaged may
//! merge the rest). Measured on the AMD EPYC: within the noise at 256³ and
//! 512³ (README, "A measured plan per machine"); the pixels are the same
//! either way (tests/cli.rs).
//!
//! On or off for the whole process ([`set`]: `ivr render --huge-pages`, a
//! variant `ivr tune` measures); on by default; off advises
//! `MADV_NOHUGEPAGE`, so it holds where THP is `always` too. Where the
//! kernel does not support it (not Linux, THP `never`) the advice is
//! refused and nothing changes.
use std::sync::atomic::{AtomicBool, Ordering};

/// The size of a transparent huge page on x86-64 and most aarch64 kernels.
pub const HUGE_PAGE: usize = 2 << 20;

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Turns the advice on or off for buffers made from now on.
pub fn set(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Whether buffers are advised ([`set`]).
pub fn enabled() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// Asks for huge pages over the whole 2 MiB pages inside `[ptr, ptr +
/// len)` (or, when [`enabled`] is off, for none: `MADV_NOHUGEPAGE`, so
/// that off is off even where THP is `always`); true when the kernel took
/// the advice. Nothing is asked for a range that holds no whole huge page.
fn advise_range(ptr: *const u8, len: usize) -> bool {
    let start = (ptr as usize).div_ceil(HUGE_PAGE) * HUGE_PAGE;
    let end = (ptr as usize).saturating_add(len) / HUGE_PAGE * HUGE_PAGE;
    if end <= start {
        return false;
    }
    #[cfg(target_os = "linux")]
    {
        // Safety: madvise only changes how the kernel backs pages of this
        // process's own mapping, and MADV_(NO)HUGEPAGE never changes their
        // contents: even a range that were not mapped would get ENOMEM,
        // not undefined behaviour. The callers (`advise_capacity` on a
        // Vec's spare capacity, `advise_map` on a live mapping) pass a
        // live allocation of `len` bytes at `ptr`; it is rounded inwards
        // to whole huge pages.
        let advice = if enabled() {
            libc::MADV_HUGEPAGE
        } else {
            libc::MADV_NOHUGEPAGE
        };
        unsafe { libc::madvise(start as *mut libc::c_void, end - start, advice) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// Advises the allocated capacity of `v` (call it before the buffer is
/// filled: pages already touched keep their size).
pub fn advise_capacity<T>(v: &mut Vec<T>) -> bool {
    let bytes = v.capacity().saturating_mul(std::mem::size_of::<T>());
    advise_range(v.as_ptr() as *const u8, bytes)
}

/// A zeroed buffer of `n` elements, advised before any page of it is
/// touched (a large zeroed allocation is fresh zero pages from the
/// system, which the elements' first writes fault in).
pub fn zeroed<T: bytemuck::Zeroable + Clone>(n: usize) -> Vec<T> {
    let mut v = vec![T::zeroed(); n];
    advise_capacity(&mut v);
    v
}

/// An empty buffer with room for `n` elements, advised.
pub fn with_capacity<T>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_capacity(&mut v);
    v
}

/// Advises a read-only memory map (rank files). File-backed huge pages
/// need a kernel built for them; where they are not, this is refused.
pub fn advise_map(map: &memmap2::Mmap) -> bool {
    if map.len() < HUGE_PAGE {
        return false;
    }
    #[cfg(target_os = "linux")]
    {
        let advice = if enabled() {
            memmap2::Advice::HugePage
        } else {
            memmap2::Advice::NoHugePage
        };
        map.advise(advice).is_ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_buffers_are_not_advised_and_contents_are_kept() {
        let mut v = vec![7u8; 4096];
        assert!(!advise_capacity(&mut v), "4 KiB holds no huge page");
        assert!(v.iter().all(|&b| b == 7));
        let z = zeroed::<u8>(3 * HUGE_PAGE);
        assert_eq!(z.len(), 3 * HUGE_PAGE);
        assert!(z.iter().all(|&b| b == 0));
    }
}
