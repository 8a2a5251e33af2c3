//! glibc malloc settings for the learner's allocation pattern.

/// A training step allocates and frees tensors of hundreds of kB to a few MB thousands of
/// times per update. With glibc's defaults each big block is mmap'd and unmapped, or the heap
/// trimmed, and then faulted in again on the next step: a profile of the learner put 23 % of
/// its time in copies, malloc and page faults. Keeping freed memory in the process instead
/// (blocks up to 32 MB from the heap, up to 1 GB of free heap kept, 256 MB of headroom per
/// growth, at most 2 arenas for the 2 gradient shards) made the same sync run's updates 15 %
/// faster (0.762 → 0.651 s median, Key-Door-Treasure). A no-op outside glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before any thread of
    // this process allocates concurrently.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}
