//! Zero-initialised arrays in anonymous memory advised onto transparent huge pages: a build
//! touches its bin arrays (hundreds of MB at the reference grid) at random, and with 4 KiB pages
//! most of those touches would also miss the TLB.

use bytemuck::Zeroable;
use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

/// `len` zeroed `T`s (see the module docs).
pub(crate) struct HugeArray<T> {
    map: memmap2::MmapMut,
    len: usize,
    _t: PhantomData<T>,
}

impl<T: Zeroable> HugeArray<T> {
    /// Panics when the kernel refuses the memory (the build checked its budget before).
    pub(crate) fn zeroed(len: usize) -> HugeArray<T> {
        let bytes = (len * size_of::<T>()).max(1);
        let map = memmap2::MmapMut::map_anon(bytes).expect("anonymous memory for a bin array");
        #[cfg(target_os = "linux")]
        {
            let _ = map.advise(memmap2::Advice::HugePage);
        }
        debug_assert!((map.as_ptr() as usize).is_multiple_of(align_of::<T>()));
        HugeArray {
            map,
            len,
            _t: PhantomData,
        }
    }
}

impl<T> Deref for HugeArray<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        // SAFETY: the map holds `len` zero-initialised (valid, `Zeroable`) `T`s, page-aligned.
        unsafe { std::slice::from_raw_parts(self.map.as_ptr() as *const T, self.len) }
    }
}

impl<T> DerefMut for HugeArray<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        // SAFETY: as in `deref`, and the map is uniquely borrowed.
        unsafe { std::slice::from_raw_parts_mut(self.map.as_mut_ptr() as *mut T, self.len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU8, Ordering};

    #[test]
    fn zeroed_writable_and_sized() {
        let mut a: HugeArray<u64> = HugeArray::zeroed(1 << 20);
        assert_eq!(a.len(), 1 << 20);
        assert!(a.iter().all(|&x| x == 0));
        a[12345] = 7;
        assert_eq!(a.iter().sum::<u64>(), 7);
        let b: HugeArray<AtomicU8> = HugeArray::zeroed(3);
        b[2].fetch_add(5, Ordering::Relaxed);
        assert_eq!(b[2].load(Ordering::Relaxed), 5);
        let e: HugeArray<u8> = HugeArray::zeroed(0);
        assert!(e.is_empty());
    }
}
