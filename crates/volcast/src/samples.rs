//! Voxel storage: an owned `Vec<T>`, or samples borrowed from bytes that something else
//! owns (a memory-mapped file, a buffer shared with another volume).
//!
//! [`Samples<T>`] dereferences to `&[T]`, so code that reads voxels never needs to know
//! which kind it has. The core does not map files itself: a reader (see `volcast-io`)
//! wraps its mapping in a [`ByteOwner`] and hands it over with [`Samples::from_shared`].

use std::fmt;
use std::ops::{Deref, DerefMut};
use std::sync::Arc;

mod sealed {
    pub trait Sealed {}
    impl Sealed for u8 {}
    impl Sealed for u16 {}
    impl Sealed for i16 {}
    impl Sealed for f32 {}
}

/// A voxel type for which every bit pattern of its size is a valid value (`u8`, `u16`,
/// `i16`, `f32`), so native-endian bytes can be read as samples in place. Sealed.
pub trait Sample: Copy + Send + Sync + 'static + sealed::Sealed {}
impl Sample for u8 {}
impl Sample for u16 {}
impl Sample for i16 {}
impl Sample for f32 {}

/// Something that owns a block of bytes and keeps it in place.
///
/// # Safety
///
/// `bytes` must return the same slice (same address, same length) every time it is called,
/// for as long as the owner lives, and nothing may write to those bytes meanwhile. A
/// read-only memory map satisfies this *as far as this process is concerned*; see the
/// caveat on [`Samples::from_shared`] about other processes.
pub unsafe trait ByteOwner: Send + Sync + 'static {
    fn bytes(&self) -> &[u8];
    /// A word for `volcast info` and debugging, e.g. "memory-mapped file".
    fn describe(&self) -> &str {
        "shared bytes"
    }
}

// A boxed byte buffer never moves while it is behind an `Arc`, and nothing can reach it
// mutably there.
unsafe impl ByteOwner for Vec<u8> {
    fn bytes(&self) -> &[u8] {
        self
    }
    fn describe(&self) -> &str {
        "shared buffer"
    }
}

/// Samples of one voxel type, x fastest: owned, or borrowed from a [`ByteOwner`].
///
/// Dereferences to `&[T]`. Mutable access ([`DerefMut`]) to shared samples first copies
/// them into an owned `Vec` (copy on write); cloning shared samples shares them.
pub struct Samples<T: Sample> {
    repr: Repr<T>,
}

enum Repr<T> {
    Owned(Vec<T>),
    Shared {
        /// Keeps `ptr` valid.
        owner: Arc<dyn ByteOwner>,
        /// Start of the samples inside `owner.bytes()`, aligned for `T`.
        ptr: *const T,
        len: usize,
    },
}

// SAFETY: the shared form only reads through `ptr`, which points into bytes owned by a
// `Send + Sync` owner that keeps them in place and unwritten (the `ByteOwner` contract).
unsafe impl<T: Sample> Send for Samples<T> {}
unsafe impl<T: Sample> Sync for Samples<T> {}

/// Why [`Samples::from_shared`] refused a range of bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SharedError {
    /// `offset + len × size_of::<T>()` is past the end of the owner's bytes.
    OutOfBounds { need: usize, have: usize },
    /// The first sample is not aligned for the type.
    Misaligned { align: usize },
}

impl fmt::Display for SharedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SharedError::OutOfBounds { need, have } => {
                write!(f, "the samples need {need} bytes but only {have} are there")
            }
            SharedError::Misaligned { align } => {
                write!(f, "the samples are not aligned to {align} bytes")
            }
        }
    }
}

impl std::error::Error for SharedError {}

impl<T: Sample> Samples<T> {
    /// `len` samples of `T` read in place from `owner.bytes()[offset..]`, in the host's
    /// native byte order. Refused when the bytes are too short or the start is not aligned
    /// for `T` (a page-aligned memory map at offset 0 always is).
    ///
    /// **Caveat for memory-mapped files:** the samples are the file's pages. If another
    /// process truncates the file while it is mapped, reading a voxel past the new end
    /// raises SIGBUS and the program dies; if it rewrites the file, voxel values change
    /// under the renderer (the value range and octree computed at load no longer match).
    /// Neither can be prevented from inside the process; readers should map only files
    /// that are not being written.
    pub fn from_shared(
        owner: Arc<dyn ByteOwner>,
        offset: usize,
        len: usize,
    ) -> Result<Samples<T>, SharedError> {
        let bytes = owner.bytes();
        let size = std::mem::size_of::<T>();
        let need = len
            .checked_mul(size)
            .and_then(|n| n.checked_add(offset))
            .unwrap_or(usize::MAX);
        if need > bytes.len() {
            return Err(SharedError::OutOfBounds {
                need,
                have: bytes.len(),
            });
        }
        // In bounds, so `add` stays inside the allocation (or one past it).
        let start = unsafe { bytes.as_ptr().add(offset) };
        if !start.cast::<T>().is_aligned() {
            return Err(SharedError::Misaligned {
                align: std::mem::align_of::<T>(),
            });
        }
        Ok(Samples {
            repr: Repr::Shared {
                ptr: start.cast::<T>(),
                len,
                owner,
            },
        })
    }

    /// The samples as a slice (also what `Deref` gives).
    #[inline]
    pub fn as_slice(&self) -> &[T] {
        match &self.repr {
            Repr::Owned(v) => v,
            // SAFETY: `from_shared` checked bounds and alignment; the owner keeps the bytes
            // in place and unwritten while `self` holds its `Arc`; `T: Sample` accepts any
            // bit pattern.
            Repr::Shared { ptr, len, .. } => unsafe { std::slice::from_raw_parts(*ptr, *len) },
        }
    }

    /// Whether the samples are borrowed from a [`ByteOwner`] rather than owned.
    pub fn is_shared(&self) -> bool {
        matches!(self.repr, Repr::Shared { .. })
    }

    /// What holds shared samples ([`ByteOwner::describe`]); `None` when owned.
    pub fn shared_by(&self) -> Option<&str> {
        match &self.repr {
            Repr::Owned(_) => None,
            Repr::Shared { owner, .. } => Some(owner.describe()),
        }
    }

    /// The samples as an owned `Vec` (a copy when shared).
    pub fn into_vec(self) -> Vec<T> {
        match self.repr {
            Repr::Owned(v) => v,
            Repr::Shared { .. } => self.as_slice().to_vec(),
        }
    }

    /// Mutable access: shared samples are first copied into an owned `Vec`.
    pub fn make_mut(&mut self) -> &mut Vec<T> {
        if let Repr::Shared { .. } = self.repr {
            self.repr = Repr::Owned(self.as_slice().to_vec());
        }
        match &mut self.repr {
            Repr::Owned(v) => v,
            Repr::Shared { .. } => unreachable!("just made owned"),
        }
    }
}

impl<T: Sample> Deref for Samples<T> {
    type Target = [T];
    #[inline]
    fn deref(&self) -> &[T] {
        self.as_slice()
    }
}

impl<T: Sample> DerefMut for Samples<T> {
    /// Copies shared samples into an owned `Vec` first (see [`Samples::make_mut`]).
    fn deref_mut(&mut self) -> &mut [T] {
        self.make_mut()
    }
}

impl<T: Sample> AsRef<[T]> for Samples<T> {
    fn as_ref(&self) -> &[T] {
        self
    }
}

impl<T: Sample> Clone for Samples<T> {
    /// Owned samples are copied; shared samples share their owner.
    fn clone(&self) -> Self {
        let repr = match &self.repr {
            Repr::Owned(v) => Repr::Owned(v.clone()),
            Repr::Shared { owner, ptr, len } => Repr::Shared {
                owner: Arc::clone(owner),
                ptr: *ptr,
                len: *len,
            },
        };
        Samples { repr }
    }
}

impl<T: Sample + fmt::Debug> fmt::Debug for Samples<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_slice(), f)
    }
}

impl<T: Sample + PartialEq> PartialEq for Samples<T> {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl<T: Sample> From<Vec<T>> for Samples<T> {
    fn from(v: Vec<T>) -> Self {
        Samples {
            repr: Repr::Owned(v),
        }
    }
}

impl<T: Sample> From<&[T]> for Samples<T> {
    fn from(v: &[T]) -> Self {
        v.to_vec().into()
    }
}

impl<T: Sample> From<Samples<T>> for Vec<T> {
    fn from(s: Samples<T>) -> Self {
        s.into_vec()
    }
}

impl<T: Sample> FromIterator<T> for Samples<T> {
    fn from_iter<I: IntoIterator<Item = T>>(iter: I) -> Self {
        iter.into_iter().collect::<Vec<T>>().into()
    }
}

impl<'a, T: Sample> IntoIterator for &'a Samples<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

impl<T: Sample> IntoIterator for Samples<T> {
    type Item = T;
    type IntoIter = std::vec::IntoIter<T>;
    fn into_iter(self) -> Self::IntoIter {
        self.into_vec().into_iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owned_and_shared_read_the_same() {
        let owned: Samples<u16> = vec![1u16, 2, 513].into();
        let bytes: Vec<u8> = [1u16, 2, 513]
            .iter()
            .flat_map(|v| v.to_ne_bytes())
            .collect();
        let owner: Arc<dyn ByteOwner> = Arc::new(bytes);
        let shared = Samples::<u16>::from_shared(owner, 0, 3).unwrap();
        assert!(shared.is_shared() && !owned.is_shared());
        assert_eq!(shared, owned);
        assert_eq!(&shared[..], &[1, 2, 513]);
        assert_eq!(shared.shared_by(), Some("shared buffer"));
        let c = shared.clone();
        assert!(c.is_shared());
        assert_eq!(c.into_vec(), vec![1, 2, 513]);
    }

    #[test]
    fn shared_checks_bounds_and_alignment() {
        let owner: Arc<dyn ByteOwner> = Arc::new(vec![0u8; 16]);
        // Whichever of offsets 0 and 1 is odd is misaligned for u16.
        let base = owner.bytes().as_ptr() as usize;
        assert_eq!(
            Samples::<u8>::from_shared(owner.clone(), 0, 17).unwrap_err(),
            SharedError::OutOfBounds { need: 17, have: 16 }
        );
        assert!(Samples::<u8>::from_shared(owner.clone(), 16, 0).is_ok());
        assert!(Samples::<u8>::from_shared(owner.clone(), 0, usize::MAX).is_err());
        let odd = if base & 1 == 0 { 1 } else { 0 };
        assert_eq!(
            Samples::<u16>::from_shared(owner.clone(), odd, 2).unwrap_err(),
            SharedError::Misaligned { align: 2 }
        );
    }

    #[test]
    fn writing_to_shared_samples_copies_them() {
        let owner: Arc<dyn ByteOwner> = Arc::new(vec![7u8, 8, 9]);
        let mut s = Samples::<u8>::from_shared(owner.clone(), 1, 2).unwrap();
        s[0] = 1;
        assert!(!s.is_shared());
        assert_eq!(&s[..], &[1, 9]);
        assert_eq!(owner.bytes(), &[7, 8, 9]);
        let collected: Samples<u8> = (0..3u8).collect();
        assert_eq!(collected.iter().copied().sum::<u8>(), 3);
        let mut total = 0u32;
        for &x in &collected {
            total += x as u32;
        }
        assert_eq!(total, 3);
    }
}
