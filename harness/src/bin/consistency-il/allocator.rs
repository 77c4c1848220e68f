//! Process-wide settings of the C allocator.
//!
//! Training allocates and frees tensors of 0.1–1.5 MB at every gradient step (Candle allocates
//! every op's output). With glibc's defaults, blocks above the dynamic mmap threshold are mapped
//! and unmapped per allocation, and freed memory at the top of the heap is returned to the kernel
//! as soon as 128 KiB are free, so the next step faults the same pages in again: about 550,000
//! minor page faults and 0.5 s of system time in a 9 s Panda ThriftyDAgger run
//! (docs/performance.md, "Allocator"). Raising both thresholds keeps those pages in the process;
//! the peak resident size does not change (about 80 MB).

/// Serve blocks up to 32 MiB (glibc's maximum for this setting) from the heap.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;
/// Return free memory at the top of the heap to the kernel only beyond 64 MiB.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 64 << 20;

/// Keeps freed memory in the process instead of handing it back to the kernel at once (glibc
/// only; elsewhere nothing changes). Results do not depend on it, only time does.
pub(crate) fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only changes allocator parameters; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}
