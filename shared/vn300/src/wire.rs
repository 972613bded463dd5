//! Little-endian readers and writers for field payloads.

/// Reads little-endian values from a byte slice; every read is bounds-checked.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, pos: 0 }
    }

    pub(crate) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }

    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }
}

/// A value with a fixed little-endian wire form.
pub(crate) trait Wire: Sized {
    fn read(r: &mut Reader<'_>) -> Option<Self>;
    fn write(&self, out: &mut Vec<u8>);
}

macro_rules! wire_prim {
    ($($t:ty),*) => {$(
        impl Wire for $t {
            #[inline]
            fn read(r: &mut Reader<'_>) -> Option<Self> {
                let b = r.take(core::mem::size_of::<$t>())?;
                Some(<$t>::from_le_bytes(b.try_into().ok()?))
            }
            #[inline]
            fn write(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    )*};
}
wire_prim!(u8, i8, u16, i16, u32, u64, f32, f64);

impl<T: Wire + Copy + Default, const N: usize> Wire for [T; N] {
    #[inline]
    fn read(r: &mut Reader<'_>) -> Option<Self> {
        let mut a = [T::default(); N];
        for x in &mut a {
            *x = T::read(r)?;
        }
        Some(a)
    }
    #[inline]
    fn write(&self, out: &mut Vec<u8>) {
        for x in self {
            x.write(out);
        }
    }
}

/// Bytes of an undocumented ("internal") field, kept so a packet re-encodes unchanged; not
/// decoded and not printed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Raw<const N: usize>(pub [u8; N]);

impl<const N: usize> Default for Raw<N> {
    fn default() -> Self {
        Raw([0; N])
    }
}

impl<const N: usize> Wire for Raw<N> {
    fn read(r: &mut Reader<'_>) -> Option<Self> {
        Some(Raw(r.take(N)?.try_into().ok()?))
    }
    fn write(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.0);
    }
}
