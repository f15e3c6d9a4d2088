//! Dense symmetric covariance storage with spare capacity: one column-major buffer with a
//! leading dimension (`ld`) larger than the active size, so that landmarks can be appended
//! without reallocation and removed by moving blocks in place.
//!
//! **The lower triangle is the covariance, and nothing else is written.** Entry (i, j)
//! with i ≥ j is stored at row i of column j. Above the diagonal only each block's own
//! diagonal block is ever written (a few entries per block); every operation here — push,
//! copy, removal, growth, clone — moves lower parts of columns only, and the filter reads
//! whole columns through [`SymStorage::mul_columns`] (the rows above a block from its rows
//! of the earlier columns) instead of copying them into the upper triangle.
//! [`SymStorage::sync_columns`] still does that, for the robot's first columns (inside its
//! own diagonal block) and for the small filters of a compressed area. Readers go through
//! [`SymStorage::sym`] (any entry, from the lower triangle).
//!
//! **Resident memory is one triangle for a large map.** The buffer is allocated zeroed
//! and lazily (an anonymous memory map for large buffers, `calloc` for small ones), so the
//! operating system maps a page only when it is first written. A column's part above the diagonal
//! is never written, so its pages stay unmapped: the resident memory is the lower triangle
//! of the active part plus at most one page per column (measured at N = 10 000 landmarks,
//! n = 30 003: 3.63 GiB peak for a 6.71 GiB n×n matrix, against 6.90 GiB when every column
//! was copied whole). The address space reserved is still the whole capacity². This holds
//! for buffers of at least [`COMPACT_THRESHOLD`] (1 GiB), which are advised *against*
//! transparent huge pages: a 2 MiB page spans several columns, and the first write to a
//! column's lower part would map its upper part with it. Smaller mapped buffers are
//! advised *for* huge pages (faster on two threads; their whole n×n part is resident). The
//! capacity grows by a factor 1.5 (amortized O(n) per inserted component), or is set
//! exactly with [`crate::Ekf::reserve`].
//!
//! Every allocation is fallible: a capacity the machine cannot provide is an
//! [`EkfError::AllocationFailed`], never an abort. An anonymous map is only a reservation of
//! address space, so on a system that overcommits memory a huge capacity can succeed (and
//! costs nothing until written); it fails when the map is refused (beyond the address space,
//! or beyond what the kernel's overcommit policy accepts), and then the heap fallback is
//! tried, fallibly as well.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::error::{EkfError, Result};

/// Growth factor numerator/denominator for the capacity (1.5).
const GROWTH_NUM: usize = 3;
const GROWTH_DEN: usize = 2;
/// Buffers of at least this many bytes are memory-mapped.
const MAP_THRESHOLD: usize = 4 << 20;
/// Mapped buffers of at least this many bytes (1 GiB: a capacity of 11 585, 3 861
/// landmarks in 3-D) are advised against transparent huge pages, so that their resident
/// memory is one triangle; smaller ones are advised for them, which their two-thread steps
/// need (measured on this project's 2-core machine, 2026-12-18: a whole step at N = 3 000
/// on two threads, median of four interleaved runs, 89 ms with huge pages and 106 ms
/// without; one thread alike; at N = 10 000 no difference beyond the runs' ±25 %).
pub(crate) const COMPACT_THRESHOLD: usize = 1 << 30;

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
                // Advice only. A transparent huge page (2 MiB) spans several columns, and
                // the first write to a column's lower part maps its upper part with it:
                // small pages keep a large buffer's resident memory at one triangle.
                let advice = if bytes >= COMPACT_THRESHOLD {
                    memmap2::Advice::NoHugePage
                } else {
                    memmap2::Advice::HugePage
                };
                let _ = map.advise(advice);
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
            data[j * ld + j..j * ld + n]
                .copy_from_slice(&self.data[j * self.ld + j..j * self.ld + n]);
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

    /// `out` (n × k) ← (or += with [`Accum::Add`]) P\[:, s..s+len\] · `m` (len × k),
    /// reading the lower triangle alone and writing nothing to P: the rows above the block
    /// are the block's rows of the earlier columns (transposed), the block itself is read
    /// symmetrically, the rows below are its columns as stored. What
    /// [`sync_columns`](Self::sync_columns) followed by a product would give, without
    /// committing the upper triangle's pages (O(n·len), the same reads).
    pub(crate) fn mul_columns(
        &self,
        s: usize,
        len: usize,
        m: MatRef<'_, f64>,
        mut out: MatMut<'_, f64>,
        accum: Accum,
    ) {
        let (n, p) = (self.n, self.lower());
        debug_assert!(s + len <= n && m.nrows() == len && out.nrows() == n);
        matmul(
            out.as_mut().subrows_mut(0, s),
            accum,
            p.submatrix(s, 0, len, s).transpose(),
            m,
            1.0,
            Par::Seq,
        );
        // The diagonal block, made whole in a small buffer (on the stack up to 8 × 8).
        let mut stack = [0.0f64; 64];
        let mut heap = Vec::new();
        let block: &mut [f64] = if len * len <= stack.len() {
            &mut stack[..len * len]
        } else {
            heap.resize(len * len, 0.0);
            &mut heap
        };
        for j in 0..len {
            for i in 0..len {
                let (r, c) = if i >= j { (i, j) } else { (j, i) };
                block[j * len + i] = p[(s + r, s + c)];
            }
        }
        matmul(
            out.as_mut().subrows_mut(s, len),
            accum,
            MatRef::from_column_major_slice(block, len, len),
            m,
            1.0,
            Par::Seq,
        );
        let below = n - s - len;
        matmul(
            out.subrows_mut(s + len, below),
            accum,
            p.submatrix(s + len, s, below, len),
            m,
            1.0,
            Par::Seq,
        );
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
            data[j * new_ld + j..j * new_ld + n]
                .copy_from_slice(&self.data[j * self.ld + j..j * self.ld + n]);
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
            data[j * n + j..j * n + n]
                .copy_from_slice(&self.data[j * self.ld + j..j * self.ld + n]);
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
        // The new columns' rows above the corner are the upper triangle: not written.
        for c in 0..d {
            let col = &mut self.data[(n + c) * ld + n..(n + c) * ld + n + d];
            for (i, v) in col.iter_mut().enumerate() {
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
        // P(i, j) read from the lower triangle.
        let at = |data: &[f64], i: usize, j: usize| {
            let (i, j) = if i >= j { (i, j) } else { (j, i) };
            data[j * ld + i]
        };
        // The corner (the new columns' lower part): the source block itself.
        for c in 0..d {
            for i in 0..d {
                self.data[(n + c) * ld + n + i] = at(&self.data, start + i, start + c);
            }
        }
        // The new rows (lower triangle): row n + c of column j is P(start + c, j), written
        // column by column (one short run per column: one pass over the columns, not d).
        for j in 0..n {
            for c in 0..d {
                self.data[j * ld + n + c] = at(&self.data, start + c, j);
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
        // Columns after the block: move column j's lower part (rows j..n, all below the
        // block) to column j - d, rows j - d..n - d. Destinations never overlap sources not
        // yet read (dst index ≤ src index).
        for j in a + d..n {
            let src = j * ld;
            let dst = (j - d) * ld;
            self.data.copy_within(src + j..src + n, dst + j - d);
        }
        self.n = n - d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::ops::Range;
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
            poison_upper(&mut st);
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
                // Nothing but a pushed block's own corner was written above the diagonal
                // (after a removal the range is empty).
                let corner = n..model.nrows();
                assert_upper_unwritten(&mut st, &corner, &format!("cap {cap} step {step}"));
                poison_upper(&mut st);
                // The product with any columns equals the dense one, upper triangle NaN.
                let n = model.nrows();
                let (s0, len) = ((step * 5) % n, 1 + step % 3);
                let len = len.min(n - s0);
                let m = Mat::<f64>::from_fn(len, 2, |i, j| (i + 3 * j) as f64 - 1.5);
                let mut out = Mat::<f64>::zeros(n, 2);
                st.mul_columns(s0, len, m.as_ref(), out.as_mut(), Accum::Replace);
                let dense = model.as_ref().subcols(s0, len) * &m;
                assert!((&out - &dense).norm_max() <= 1e-12 * (1.0 + dense.norm_max()));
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

    /// Every entry above the diagonal of the whole capacity set to NaN.
    fn poison_upper(st: &mut SymStorage) {
        let (data, ld, _) = st.raw_mut();
        for j in 0..ld {
            for i in 0..j {
                data[j * ld + i] = f64::NAN;
            }
        }
    }

    /// Every entry above the diagonal of the capacity is NaN or the allocation's zero
    /// (never written), except rows and columns both in `corner`.
    fn assert_upper_unwritten(st: &mut SymStorage, corner: &Range<usize>, what: &str) {
        let (data, ld, _) = st.raw_mut();
        for j in 0..ld {
            for i in 0..j {
                let v = data[j * ld + i];
                let unwritten = v.is_nan() || v.to_bits() == 0;
                assert!(
                    unwritten || (corner.contains(&i) && corner.contains(&j)),
                    "{what}: ({i}, {j}) written: {v}"
                );
            }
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
