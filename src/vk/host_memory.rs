//! Host memory the crate allocates itself and lends the device through
//! VK_EXT_external_memory_host. On a device that computes in host memory
//! (lavapipe), a buffer the kernel writes is then memory whose pages the
//! crate chose: faulted in before the first dispatch rather than during it,
//! and advised for transparent huge pages, so a 2 MiB page costs one fault
//! where 4 KiB pages cost 512. The driver's own allocations are plain
//! `malloc` memory, faulted 4 KiB at a time by whichever thread writes first.

use std::ptr::NonNull;

use ash::vk;

use super::{VkError, VkResult};

/// The size of a transparent huge page on x86-64 and most aarch64 kernels.
const HUGE_PAGE: usize = 2 << 20;
/// The smallest page on every platform vkmarch runs on.
const PAGE: usize = 4096;

/// An anonymous private mapping, unmapped on drop: whole pages of the
/// import's alignment, and from one huge page up aligned to [`HUGE_PAGE`], so
/// that every whole 2 MiB of it can be a huge page (a smaller one is not
/// rounded up to one: a budget of a few MiB must hold many small buffers).
/// Whoever imports it must release the device memory made from it first
/// (the spec's rule for host pointers).
pub(super) struct HostAllocation {
    pointer: NonNull<u8>,
    bytes: usize,
}

// SAFETY: the mapping is plain memory owned by this value alone; the
// pointer is only handed to Vulkan, which synchronises its own accesses.
unsafe impl Send for HostAllocation {}
// SAFETY: as above; `&self` never touches the memory.
unsafe impl Sync for HostAllocation {}

impl HostAllocation {
    /// At least `bytes`, rounded up to a multiple of `alignment` (a power
    /// of two) and of the page size, advised for huge pages and faulted in.
    /// Fails with [`VkError::OutOfMemory`]'s host form when the kernel
    /// refuses the mapping.
    pub(super) fn new(bytes: u64, alignment: u64) -> VkResult<Self> {
        let out_of_memory = || VkError::OutOfMemory {
            bytes,
            in_use: 0,
            limit: None,
            result: vk::Result::ERROR_OUT_OF_HOST_MEMORY,
        };
        let unit = usize::try_from(alignment.max(PAGE as u64)).map_err(|_| out_of_memory())?;
        let wanted = usize::try_from(bytes)
            .ok()
            .and_then(|b| b.checked_next_multiple_of(unit))
            .filter(|&b| b > 0)
            .ok_or_else(out_of_memory)?;
        let start_alignment = if wanted >= HUGE_PAGE {
            HUGE_PAGE.max(unit)
        } else {
            unit
        };
        // Over-map and trim, so the start is aligned as chosen.
        let mapped = wanted + start_alignment;
        // SAFETY: an anonymous private mapping at an address the kernel
        // picks touches no existing memory.
        let start = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                mapped,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if start == libc::MAP_FAILED {
            return Err(out_of_memory());
        }
        let head = (start as usize).next_multiple_of(start_alignment) - start as usize;
        let tail = mapped - head - wanted;
        // SAFETY: both ranges lie inside the mapping just made, page aligned
        // (mmap's start is, and both alignments are multiples of the page
        // size); a zero-length range is skipped.
        unsafe {
            if head > 0 {
                libc::munmap(start, head);
            }
            if tail > 0 {
                libc::munmap(start.cast::<u8>().add(head + wanted).cast(), tail);
            }
        }
        // SAFETY: `start + head` lies inside the mapping.
        let aligned = unsafe { start.cast::<u8>().add(head) };
        let allocation = Self {
            pointer: NonNull::new(aligned).ok_or_else(out_of_memory)?,
            bytes: wanted,
        };
        allocation.advise_and_fault();
        Ok(allocation)
    }

    /// Asks for huge pages and faults every page in now. Both are advice: a
    /// kernel without transparent huge pages, or with them off, gives 4 KiB
    /// pages; one before Linux 5.14 has no MADV_POPULATE_WRITE, and the pages
    /// are touched one by one instead.
    fn advise_and_fault(&self) {
        let start = self.pointer.as_ptr();
        // SAFETY: the range is exactly this value's mapping.
        let populated = unsafe {
            libc::madvise(start.cast(), self.bytes, libc::MADV_HUGEPAGE);
            libc::madvise(start.cast(), self.bytes, libc::MADV_POPULATE_WRITE) == 0
        };
        if !populated {
            for page in (0..self.bytes).step_by(PAGE) {
                // SAFETY: `page` is inside the mapping, which nothing else uses yet.
                unsafe { start.add(page).write_volatile(0) };
            }
        }
    }

    /// The mapping's first byte, for `VkImportMemoryHostPointerInfoEXT`.
    pub(super) fn pointer(&self) -> *mut u8 {
        self.pointer.as_ptr()
    }

    /// The mapping's length.
    pub(super) fn bytes(&self) -> u64 {
        self.bytes as u64
    }

    /// How many of the mapping's bytes the kernel backs with huge pages
    /// now (`AnonHugePages` of its range in /proc/self/smaps); `None` where
    /// that file cannot be read.
    #[cfg(test)]
    fn huge_page_bytes(&self) -> Option<u64> {
        let smaps = std::fs::read_to_string("/proc/self/smaps").ok()?;
        let start = self.pointer.as_ptr() as usize;
        let end = start + self.bytes;
        let mut inside = false;
        let mut huge = 0;
        for line in smaps.lines() {
            if let Some((range, _)) = line.split_once(' ') {
                if let Some((from, to)) = range.split_once('-') {
                    if let (Ok(from), Ok(to)) = (
                        usize::from_str_radix(from, 16),
                        usize::from_str_radix(to, 16),
                    ) {
                        inside = from < end && to > start;
                        continue;
                    }
                }
            }
            if inside {
                if let Some(kib) = line.strip_prefix("AnonHugePages:") {
                    huge += kib
                        .trim()
                        .trim_end_matches("kB")
                        .trim()
                        .parse::<u64>()
                        .ok()?
                        * 1024;
                }
            }
        }
        Some(huge)
    }
}

impl Drop for HostAllocation {
    fn drop(&mut self) {
        // SAFETY: the range is this value's mapping, and whoever imported it
        // freed the device memory first (see the type's contract).
        unsafe { libc::munmap(self.pointer.as_ptr().cast(), self.bytes) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocations_are_aligned_whole_and_writable() {
        let small = HostAllocation::new(10_000, 4096).unwrap();
        assert_eq!(small.pointer() as usize % PAGE, 0);
        assert_eq!(small.bytes(), 3 * 4096);
        let allocation = HostAllocation::new(3 * 1024 * 1024 + 5, 4096).unwrap();
        assert_eq!(allocation.pointer() as usize % HUGE_PAGE, 0);
        assert_eq!(allocation.bytes(), 3 * 1024 * 1024 + 4096);
        // SAFETY: the whole range is mapped and only this test uses it.
        let bytes = unsafe {
            std::slice::from_raw_parts_mut(allocation.pointer(), allocation.bytes() as usize)
        };
        assert!(bytes.iter().all(|&b| b == 0));
        bytes[allocation.bytes() as usize - 1] = 7;
        assert_eq!(bytes[allocation.bytes() as usize - 1], 7);
        // Whether huge pages back it is the kernel's choice; the count never
        // exceeds the mapping.
        if let Some(huge) = allocation.huge_page_bytes() {
            assert!(huge <= allocation.bytes());
        }
    }
}
