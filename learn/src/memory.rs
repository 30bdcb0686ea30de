//! How a training process uses memory.

/// Makes this process keep the memory it frees for its next allocations instead of handing it
/// back to the kernel (glibc: no `mmap` for large blocks, no trimming). Training allocates and
/// frees tensors of tens to hundreds of MB every step; returned to the kernel, each comes back
/// as fresh zeroed pages, and the page faults took longer than the arithmetic (sys 1 min 48 s of
/// a 4 min benchmark). For a command that trains and exits: its footprint stays at its peak.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before training allocates.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
