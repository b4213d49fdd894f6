//! The tuning of mimalloc, the allocator the `tubehex` binary (CLI and service) and the
//! benchmarks run with.

/// mimalloc's `mi_option_purge_decommits`: its place in the `mi_option_e` enum of the v3
/// header bundled with libmimalloc-sys 0.1.49 (pinned); the crate's Rust constants do not
/// name it.
const PURGE_DECOMMITS: libmimalloc_sys::mi_option_t = 5;

/// Makes mimalloc hand freed memory back to the kernel lazily (`MADV_FREE`, which the kernel
/// acts on only under memory pressure) instead of decommitting it (`MADV_DONTNEED`). A job
/// that allocates its large buffers where the previous one freed them then pays no page
/// faults and no zeroing of fresh pages: those were ≈ 13 % of a 4 M-hex coarse mesh under
/// perf. Memory still goes back to the system when it needs it.
pub fn reuse_freed_pages() {
    // SAFETY: `mi_option_set` only stores an integer in mimalloc's option table; any option
    // index and value are accepted, at any time, from any thread.
    unsafe { libmimalloc_sys::mi_option_set(PURGE_DECOMMITS, 0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn freed_pages_are_reset_instead_of_decommitted() {
        reuse_freed_pages();
        // SAFETY: reads an integer of mimalloc's option table.
        let value = unsafe { libmimalloc_sys::mi_option_get(PURGE_DECOMMITS) };
        assert_eq!(value, 0);
    }
}
