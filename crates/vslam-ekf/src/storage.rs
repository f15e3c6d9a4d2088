//! Dense symmetric covariance storage with spare capacity: one column-major buffer with a
//! leading dimension (`ld`) larger than the active size, so that landmarks can be appended
//! without reallocation and removed by moving blocks in place.
//!
//! **The lower triangle is the covariance.** Entry (i, j) with i ≥ j is stored at row i of
//! column j; the upper triangle is not kept up to date (the update's kernel writes the
//! lower one only: mirroring every tile into the upper triangle cost as much as the
//! update's flops). Readers go through [`SymStorage::sym`] (any entry, from the lower
//! triangle) or first make whole columns valid with [`SymStorage::sync_columns`] and
//! then read them through [`SymStorage::lower`].
//!
//! The buffer is allocated zeroed and lazily (an anonymous memory map for large buffers,
//! `calloc` for small ones), so the operating system maps pages only when they are first
//! written: the resident memory is that of the active n×n part, even when the capacity is
//! larger. On Linux, large buffers are advised to use transparent huge pages: the robot
//! rows touched by a prediction and the mirrored tiles of an update touch one page per
//! column, and with 4 KiB pages those accesses are bound by TLB misses. The capacity grows
//! by a factor 1.5 (amortized O(n) per inserted component), or is set exactly with
//! [`crate::Ekf::reserve`].
//!
//! Every allocation is fallible: a capacity the machine cannot provide is an
//! [`EkfError::AllocationFailed`], never an abort. An anonymous map is only a reservation of
//! address space, so on a system that overcommits memory a huge capacity can succeed (and
//! costs nothing until written); it fails when the map is refused (beyond the address space,
//! or beyond what the kernel's overcommit policy accepts), and then the heap fallback is
//! tried, fallibly as well.

use faer::{MatMut, MatRef};

use crate::error::{EkfError, Result};

/// Growth factor numerator/denominator for the capacity (1.5).
const GROWTH_NUM: usize = 3;
const GROWTH_DEN: usize = 2;
/// Buffers of at least this many bytes are memory-mapped (and advised to use huge pages).
const MAP_THRESHOLD: usize = 4 << 20;

/// A zero-initialized, lazily committed buffer of f64.
enum Buffer {
    Heap(Vec<f64>),
    Mapped(memmap2::MmapMut),
}

impl Buffer {
    /// `len` zeros, or `None` when neither a map nor a heap allocation of `bytes` succeeds.
    /// The caller has checked that `bytes = len × 8` does not overflow.
    fn zeroed(len: usize) -> Option<Self> {
        let bytes = len * core::mem::size_of::<f64>();
        if bytes >= MAP_THRESHOLD
            && let Ok(map) = memmap2::MmapMut::map_anon(bytes)
        {
            #[cfg(target_os = "linux")]
            {
                // Advice only: without huge pages everything works, with more TLB misses.
                let _ = map.advise(memmap2::Advice::HugePage);
            }
            return Some(Buffer::Mapped(map));
        }
        let mut v = Vec::new();
        v.try_reserve_exact(len).ok()?;
        v.resize(len, 0.0);
        Some(Buffer::Heap(v))
    }
}

impl core::ops::Deref for Buffer {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        match self {
            Buffer::Heap(v) => v,
            // A page-aligned map whose length is a multiple of 8: the cast cannot fail.
            Buffer::Mapped(m) => bytemuck::cast_slice(&m[..]),
        }
    }
}

impl core::ops::DerefMut for Buffer {
    fn deref_mut(&mut self) -> &mut [f64] {
        match self {
            Buffer::Heap(v) => v,
            Buffer::Mapped(m) => bytemuck::cast_slice_mut(&mut m[..]),
        }
    }
}

impl core::fmt::Debug for Buffer {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Buffer::Heap(v) => write!(f, "Heap({} f64)", v.len()),
            Buffer::Mapped(m) => write!(f, "Mapped({} bytes)", m.len()),
        }
    }
}

/// The covariance: active dimension `n`, capacity `ld` (rows and columns).
#[derive(Debug)]
pub(crate) struct SymStorage {
    data: Buffer,
    ld: usize,
    n: usize,
}

impl Clone for SymStorage {
    /// Copies the active part only (the spare capacity stays uncommitted). A clone is
    /// infallible: if the full capacity cannot be allocated, the clone gets a capacity equal
    /// to the active dimension, and only if even that fails does it abort, as any
    /// standard-library clone does when memory is exhausted.
    fn clone(&self) -> Self {
        let n = self.n;
        let (ld, mut data) = match alloc(self.ld) {
            Ok(data) => (self.ld, data),
            Err(_) => (n, Buffer::Heap(vec![0.0; n * n])),
        };
        for j in 0..n {
            data[j * ld..j * ld + n].copy_from_slice(&self.data[j * self.ld..j * self.ld + n]);
        }
        Self { data, ld, n }
    }
}

/// Bytes of a cap×cap buffer, if they fit in `isize::MAX`.
fn buffer_bytes(cap: usize) -> Option<usize> {
    cap.checked_mul(cap)?
        .checked_mul(core::mem::size_of::<f64>())
        .filter(|&b| b <= isize::MAX as usize)
}

/// A zeroed cap×cap buffer: [`EkfError::CapacityOverflow`] when its size overflows the
/// address space, [`EkfError::AllocationFailed`] when the system refuses it.
fn alloc(cap: usize) -> Result<Buffer> {
    let bytes = buffer_bytes(cap).ok_or(EkfError::CapacityOverflow { requested: cap })?;
    Buffer::zeroed(cap * cap).ok_or(EkfError::AllocationFailed {
        requested: cap,
        bytes,
    })
}

impl SymStorage {
    /// An n×n zero matrix with room for `cap` ≥ n.
    pub(crate) fn zeros(n: usize, cap: usize) -> Result<Self> {
        let cap = cap.max(n);
        Ok(Self {
            data: alloc(cap)?,
            ld: cap,
            n,
        })
    }

    pub(crate) fn capacity(&self) -> usize {
        self.ld
    }

    /// Bytes allocated for the covariance buffer.
    pub(crate) fn allocated_bytes(&self) -> usize {
        self.data.len() * core::mem::size_of::<f64>()
    }

    /// The active n×n part as stored: only its lower triangle (i ≥ j) is the covariance,
    /// and the columns made whole by [`sync_columns`](Self::sync_columns).
    pub(crate) fn lower(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice_with_stride(&self.data, self.n, self.n, self.ld.max(1))
    }

    /// The covariance, read symmetrically from the lower triangle.
    pub(crate) fn sym(&self) -> crate::covariance::Covariance<'_> {
        crate::covariance::Covariance::new(self.lower())
    }

    /// Makes columns `start..start + len` whole: their rows above the diagonal are copied
    /// from the lower triangle (row j of each earlier column). The covariance does not
    /// change; afterwards [`lower`](Self::lower)`.subcols(start, len)` is exact. O(n·len).
    pub(crate) fn sync_columns(&mut self, start: usize, len: usize) {
        let (n, ld) = (self.n, self.ld);
        debug_assert!(start + len <= n);
        for c in 0..len {
            let j = start + c;
            for i in 0..j {
                self.data[j * ld + i] = self.data[i * ld + j];
            }
        }
    }

    pub(crate) fn view_mut(&mut self) -> MatMut<'_, f64> {
        MatMut::from_column_major_slice_with_stride_mut(
            &mut self.data,
            self.n,
            self.n,
            self.ld.max(1),
        )
    }

    /// The raw buffer with its leading dimension and active size, for the kernels.
    pub(crate) fn raw_mut(&mut self) -> (&mut [f64], usize, usize) {
        (&mut self.data, self.ld, self.n)
    }

    /// Makes room for an active dimension of `needed` (geometric growth when exact is false).
    pub(crate) fn reserve(&mut self, needed: usize, exact: bool) -> Result<()> {
        if needed <= self.ld {
            return Ok(());
        }
        let new_ld = if exact {
            needed
        } else {
            needed.max(self.ld * GROWTH_NUM / GROWTH_DEN).max(8)
        };
        let mut data = alloc(new_ld)?;
        let n = self.n;
        for j in 0..n {
            data[j * new_ld..j * new_ld + n]
                .copy_from_slice(&self.data[j * self.ld..j * self.ld + n]);
        }
        self.data = data;
        self.ld = new_ld;
        Ok(())
    }

    /// Releases spare capacity beyond the active dimension.
    pub(crate) fn shrink_to_fit(&mut self) -> Result<()> {
        if self.ld == self.n {
            return Ok(());
        }
        let n = self.n;
        let mut data = alloc(n)?;
        for j in 0..n {
            data[j * n..j * n + n].copy_from_slice(&self.data[j * self.ld..j * self.ld + n]);
        }
        self.data = data;
        self.ld = n;
        Ok(())
    }

    /// Appends a block of dimension d: `cross` (n×d) is the new columns' top part (and,
    /// transposed, the new rows' left part), `corner` (d×d, symmetric) the diagonal block.
    /// Capacity must have been reserved.
    pub(crate) fn push_block(&mut self, cross: MatRef<'_, f64>, corner: MatRef<'_, f64>) {
        let (n, d, ld) = (self.n, corner.nrows(), self.ld);
        debug_assert!(n + d <= ld && cross.nrows() == n && cross.ncols() == d);
        for c in 0..d {
            let col = &mut self.data[(n + c) * ld..(n + c) * ld + n + d];
            for (i, v) in col[..n].iter_mut().enumerate() {
                *v = cross[(i, c)];
            }
            for (i, v) in col[n..].iter_mut().enumerate() {
                *v = corner[(i, c)];
            }
        }
        for j in 0..n {
            let col = &mut self.data[j * ld + n..j * ld + n + d];
            for (c, v) in col.iter_mut().enumerate() {
                *v = cross[(j, c)];
            }
        }
        self.n = n + d;
    }

    /// Appends a copy of rows and columns `start..start+d`: the new block equals that
    /// block and has the same cross-covariances with everything (its own copy included).
    /// Capacity must have been reserved.
    pub(crate) fn push_copy_of(&mut self, start: usize, d: usize) {
        let (n, ld) = (self.n, self.ld);
        debug_assert!(start + d <= n && n + d <= ld);
        self.sync_columns(start, d);
        for c in 0..d {
            let (src, dst) = ((start + c) * ld, (n + c) * ld);
            // Rows 0..n of the new column: the source column.
            self.data.copy_within(src..src + n, dst);
            // The corner: rows n..n+d are the source block's rows of the same column.
            self.data.copy_within(dst + start..dst + start + d, dst + n);
        }
        // The new rows (lower triangle): row n + c of column j is P(start + c, j), row j
        // of the (now whole) source column start + c.
        for c in 0..d {
            let src = (start + c) * ld;
            for j in 0..n {
                self.data[j * ld + n + c] = self.data[src + j];
            }
        }
        self.n = n + d;
    }

    /// Drops rows and columns `a..a+d` (exact marginalization of that block), moving the
    /// later blocks up and left in place.
    pub(crate) fn remove_range(&mut self, a: usize, d: usize) {
        let (n, ld) = (self.n, self.ld);
        debug_assert!(a + d <= n);
        let tail = n - a - d;
        // Columns before the block: shift their rows below the block up by d.
        if tail > 0 {
            for j in 0..a {
                let base = j * ld;
                self.data.copy_within(base + a + d..base + n, base + a);
            }
        }
        // Columns after the block: move column j to j - d, with the same row shift.
        // Destinations never overlap sources not yet read (dst index ≤ src index).
        for j in a + d..n {
            let src = j * ld;
            let dst = (j - d) * ld;
            self.data.copy_within(src..src + a, dst);
            if tail > 0 {
                self.data.copy_within(src + a + d..src + n, dst + a);
            }
        }
        self.n = n - d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    /// Push, copy, remove, grow and clone against a plain dense model, for a heap buffer and a
    /// memory-mapped one (capacity 800: 5 MB ≥ the mapping threshold). After every step the
    /// upper triangle is overwritten with NaN: no operation may read it.
    #[test]
    fn storage_matches_dense_model() {
        for cap in [0usize, 800] {
            let mut st = SymStorage::zeros(2, cap).unwrap();
            let mut model = Mat::<f64>::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 0.5 });
            st.view_mut().copy_from(&model);
            let mut seed = 1.0f64;
            for step in 0..60 {
                let n = model.nrows();
                if step % 5 == 4 {
                    let (a, d) = ((step * 3) % n, 1);
                    let d = d.max((n - a).min(2));
                    st.reserve(n + d, false).unwrap();
                    st.push_copy_of(a, d);
                    let src = |i: usize| if i < n { i } else { a + i - n };
                    model = Mat::from_fn(n + d, n + d, |i, j| model[(src(i), src(j))]);
                } else if step % 4 == 3 && n > 6 {
                    let (a, d) = ((step * 7) % (n - 3), 1 + step % 3);
                    st.remove_range(a, d);
                    let keep: Vec<usize> = (0..n).filter(|&i| i < a || i >= a + d).collect();
                    model = Mat::from_fn(keep.len(), keep.len(), |i, j| model[(keep[i], keep[j])]);
                } else {
                    let d = 1 + step % 3;
                    seed += 1.0;
                    let cross =
                        Mat::<f64>::from_fn(n, d, |i, j| (seed * (i + 2 * j + 1) as f64).sin());
                    let corner = Mat::<f64>::from_fn(d, d, |i, j| if i == j { 2.0 } else { 0.1 });
                    st.reserve(n + d, false).unwrap();
                    st.push_block(cross.as_ref(), corner.as_ref());
                    model = Mat::from_fn(n + d, n + d, |i, j| match (i < n, j < n) {
                        (true, true) => model[(i, j)],
                        (true, false) => cross[(i, j - n)],
                        (false, true) => cross[(j, i - n)],
                        (false, false) => corner[(i - n, j - n)],
                    });
                }
                assert_eq!(st.sym().to_mat(), model, "cap {cap} step {step}");
                let n = model.nrows();
                let mut v = st.view_mut();
                for j in 0..n {
                    for i in 0..j {
                        v[(i, j)] = f64::NAN;
                    }
                }
            }
            let cl = st.clone();
            assert_eq!(cl.sym().to_mat(), model);
            assert_eq!(cl.capacity(), st.capacity());
            st.shrink_to_fit().unwrap();
            assert_eq!(st.capacity(), model.nrows());
            assert_eq!(st.sym().to_mat(), model);
            // Synced columns are whole.
            let n = model.nrows();
            st.sync_columns(n / 2, n - n / 2);
            assert_eq!(
                st.lower().subcols(n / 2, n - n / 2),
                model.as_ref().subcols(n / 2, n - n / 2)
            );
        }
    }

    /// A buffer the system cannot provide is an error (not an abort, as `vec!` was), and a
    /// failed `reserve` keeps the old buffer. 3·10⁸² × 8 B = 7.2·10¹⁷ B is below isize::MAX
    /// but beyond any 64-bit user address space, so both the map and the heap fallback are
    /// refused without touching memory.
    #[cfg(target_pointer_width = "64")]
    #[test]
    fn impossible_buffers_are_errors() {
        const HUGE: usize = 300_000_000;
        assert!(matches!(
            SymStorage::zeros(1, HUGE),
            Err(EkfError::AllocationFailed {
                requested: HUGE,
                bytes
            }) if bytes == HUGE * HUGE * 8
        ));
        assert!(Buffer::zeroed(HUGE * HUGE).is_none());
        let mut st = SymStorage::zeros(2, 4).unwrap();
        st.view_mut()[(1, 0)] = 3.0;
        assert!(matches!(
            st.reserve(HUGE, true),
            Err(EkfError::AllocationFailed { .. })
        ));
        assert_eq!(st.capacity(), 4);
        assert_eq!(st.sym()[(1, 0)], 3.0);
        assert!(matches!(
            st.reserve(usize::MAX / 2, true),
            Err(EkfError::CapacityOverflow { .. })
        ));
    }
}
