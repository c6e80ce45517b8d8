//! Memory advice for the large buffers of a load. Its `unsafe` is one of the few places that
//! have any (docs/ARCHITECTURE.md lists them); each block says why it is sound.
//!
//! Two kernel hints make a full-scale load fast and lean on this machine, where a 4 KiB page fault
//! costs about 5 us (2 GB of observations = 500 k faults = 2.7 s):
//! - the destination arrays ask for transparent huge pages before they are first touched;
//! - the pages of LMDB's read-only file map are dropped from this process once a chunk's
//!   compressed bytes have been copied out, so the map does not add its size to the peak RSS.

use rustix::mm::{Advice, madvise};

/// Huge-page size on x86-64 and aarch64 Linux with 4 KiB base pages.
const HUGE_PAGE_BYTES: usize = 2 << 20;
/// Base page size.
const PAGE_BYTES: usize = 4096;

/// A zeroed `Vec` of `n` elements whose pages are backed by huge pages where the kernel allows.
///
/// `vec![zero; n]` of this size is a fresh anonymous mapping that nobody has touched yet, so the
/// advice applies to every page the decoders will fault in. Small buffers are returned as they are.
pub fn zeroed_vec<T: Clone + Default>(n: usize) -> Vec<T> {
    let v = vec![T::default(); n];
    let bytes = n * std::mem::size_of::<T>();
    if bytes >= 4 * HUGE_PAGE_BYTES {
        let start = v.as_ptr() as usize;
        let aligned = start.next_multiple_of(HUGE_PAGE_BYTES);
        let end = (start + bytes) / HUGE_PAGE_BYTES * HUGE_PAGE_BYTES;
        if end > aligned {
            // SAFETY: the range lies inside the allocation of `v`, is page aligned, and
            // MADV_HUGEPAGE only changes how the kernel backs the pages, never their contents.
            // A failure (no THP support) is harmless and ignored.
            #[allow(unsafe_code)]
            let _ = unsafe {
                madvise(
                    aligned as *mut std::ffi::c_void,
                    end - aligned,
                    Advice::LinuxHugepage,
                )
            };
        }
    }
    v
}

/// Drops the whole pages of `data`, a slice of a read-only shared file mapping, from this
/// process's resident set.
pub fn release_file_pages(data: &[u8]) {
    let start = data.as_ptr() as usize;
    let aligned = start.next_multiple_of(PAGE_BYTES);
    let end = (start + data.len()) / PAGE_BYTES * PAGE_BYTES;
    if end > aligned {
        // SAFETY: `data` borrows LMDB's map, which Sift opens read-only (MDB_RDONLY, a shared
        // mapping of the file, never written). MADV_DONTNEED on such a mapping only drops the
        // page-table entries: the next access faults the same bytes back in from the page cache,
        // so no live reference ever observes a change. Only pages wholly inside `data` are
        // advised, and a failure is harmless and ignored.
        #[allow(unsafe_code)]
        let _ = unsafe {
            madvise(
                aligned as *mut std::ffi::c_void,
                end - aligned,
                Advice::LinuxDontNeed,
            )
        };
    }
}
