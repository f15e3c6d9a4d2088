//! The O(n²) part of an update: the symmetric rank-k update P ← P − Σₖ sₖ uₖ uₖᵀ
//! (sₖ = ±1) of the lower triangle of the covariance (the triangle the filter keeps, see
//! `storage.rs`), without any n×n temporary.
//!
//! Two kernels:
//!
//! - **streaming** (small k, memory-bound): one pass over the lower part of every column
//!   of P. Entry (i, j) is computed as `c ← fma(−sₖ u_jk, u_ik, c)` for k = 0, 1, … in
//!   order. The loop is written over fixed-size register tiles (16 rows × 2 columns), with
//!   `u` repacked row-chunk-major so every inner access is contiguous, and runs inside a
//!   `pulp` dispatch so that it is compiled with AVX2+FMA where the CPU has them. Rows
//!   of a diagonal row block above the diagonal are computed too (and ignored).
//! - **tiled** (larger k, compute-bound): the lower triangle is updated tile by tile with
//!   faer's matrix multiply (`Par::Seq`): one triangle's flops with faer's best (AVX-512
//!   where present) micro-kernels. (Mirroring each tile into the upper triangle, as this
//!   kernel did until 2026-12-17, cost as much time as the flops: strided writes that
//!   do not overlap with the multiply.)

use core::ops::Range;
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};

use faer::{Accum, MatMut, MatRef, Par};

/// Rank at and below which the streaming kernel is used (measured crossover: at n ≈ 3000
/// the two kernels take the same time near k = 16; at k = 40 the tiled one is 2× faster).
pub(crate) const STREAM_MAX_RANK: usize = 16;
/// Below this dimension the streaming kernel is used for any rank (one tile, call overheads).
const STREAM_MAX_DIM: usize = 64;
/// Below this dimension the kernels run on the calling thread whatever the thread count:
/// the matrix (≤ 2 MiB) is in cache and a rayon hand-off costs about as much as the work.
pub(crate) const PAR_MIN_DIM: usize = 512;
/// Rows per register tile of the streaming kernel.
const R: usize = 16;
/// Tile size of the tiled kernel.
const TILE: usize = 256;

/// Reusable buffers for the kernels (kept in the filter so updates do not allocate).
#[derive(Debug, Clone, Default)]
pub(crate) struct KernelWorkspace {
    packed: Vec<f64>,
    coef: Vec<f64>,
    scaled: Vec<f64>,
}

/// P ← P − U diag(signs) Uᵀ on the active n×n part of `p` (column-major, leading
/// dimension `ld`). `u` is n×k; `signs` has k entries, each +1 or −1. With `threads` > 1
/// and n ≥ [`PAR_MIN_DIM`] the work is split into `threads` pieces run by rayon's global
/// pool; the result is bit-for-bit the same for any thread count.
pub(crate) fn sym_rank_update(
    p: &mut [f64],
    ld: usize,
    n: usize,
    u: MatRef<'_, f64>,
    signs: &[f64],
    threads: usize,
    ws: &mut KernelWorkspace,
) {
    let k = u.ncols();
    debug_assert!(u.nrows() == n && signs.len() == k);
    if n == 0 || k == 0 {
        return;
    }
    let pieces = if n >= PAR_MIN_DIM { threads.max(1) } else { 1 };
    if k <= STREAM_MAX_RANK || n < STREAM_MAX_DIM {
        stream_update(p, ld, n, u, signs, pieces, ws);
    } else {
        tiled_update(p, ld, n, u, signs, pieces, ws);
    }
}

/// The streaming kernel (public to the crate for tests and the kernel choice).
pub(crate) fn stream_update(
    p: &mut [f64],
    ld: usize,
    n: usize,
    u: MatRef<'_, f64>,
    signs: &[f64],
    pieces: usize,
    ws: &mut KernelWorkspace,
) {
    let k = u.ncols();
    let nchunks = n.div_ceil(R);
    // packed[(chunk * k + kk) * R + t] = u[chunk * R + t, kk], zero padded.
    ws.packed.clear();
    ws.packed.resize(nchunks * k * R, 0.0);
    for kk in 0..k {
        let col = u.col(kk);
        for i in 0..n {
            let (ch, t) = (i / R, i % R);
            ws.packed[(ch * k + kk) * R + t] = col[i];
        }
    }
    // coef[j * k + kk] = −s_kk u[j, kk] (exact: s = ±1).
    ws.coef.clear();
    ws.coef.resize(n * k, 0.0);
    for (kk, &s) in signs.iter().enumerate() {
        let col = u.col(kk);
        for j in 0..n {
            ws.coef[j * k + kk] = -(s * col[j]);
        }
    }
    // Rows per pass so that the packed slice in use stays in L2 (≈ 256 KiB).
    let rb = ((32_768 / k) / R * R).max(R);
    let stream = Stream {
        p,
        ld,
        n,
        k,
        packed: &ws.packed,
        coef: &ws.coef,
        rb,
        cols: 0..n,
    };
    stream.run(pieces.max(1));
}

/// The streaming kernel on columns `cols` of P; `p` starts at column `cols.start`.
struct Stream<'a> {
    p: &'a mut [f64],
    ld: usize,
    n: usize,
    k: usize,
    packed: &'a [f64],
    coef: &'a [f64],
    rb: usize,
    cols: Range<usize>,
}

impl Stream<'_> {
    /// Runs on `pieces` pieces of work: the columns split in contiguous ranges (each entry
    /// is computed by the same operations whichever piece owns its column).
    fn run(self, pieces: usize) {
        let ncols = self.cols.len();
        if pieces <= 1 || ncols < 2 {
            pulp::Arch::new().dispatch(self);
            return;
        }
        let Stream {
            p,
            ld,
            n,
            k,
            packed,
            coef,
            rb,
            cols,
        } = self;
        let first = pieces / 2;
        // Column j carries n − j entries of the lower triangle: split the work, not the
        // columns, in the ratio first : pieces − first.
        let work = |j: usize| (n - j) as f64;
        let total: f64 = cols.clone().map(work).sum();
        let target = total * first as f64 / pieces as f64;
        let (mut mid, mut acc) = (cols.start, 0.0);
        while mid + 1 < cols.end && acc + work(mid) <= target {
            acc += work(mid);
            mid += 1;
        }
        let mid = mid.max(cols.start + 1);
        let (left, right) = p.split_at_mut((mid - cols.start) * ld);
        let part = |p, cols| Stream {
            p,
            ld,
            n,
            k,
            packed,
            coef,
            rb,
            cols,
        };
        let (a, b) = (part(left, cols.start..mid), part(right, mid..cols.end));
        rayon::join(|| a.run(first), || b.run(pieces - first));
    }
}

impl pulp::WithSimd for Stream<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        stream_kernel(self);
    }
}

#[inline(always)]
fn tile1(c: &mut [f64; R], packed_chunk: &[f64], a: &[f64]) {
    for (uk, &x) in packed_chunk.chunks_exact(R).zip(a) {
        for t in 0..R {
            c[t] = x.mul_add(uk[t], c[t]);
        }
    }
}

#[inline(always)]
fn tile2(c0: &mut [f64; R], c1: &mut [f64; R], packed_chunk: &[f64], a0: &[f64], a1: &[f64]) {
    for ((uk, &x0), &x1) in packed_chunk.chunks_exact(R).zip(a0).zip(a1) {
        for t in 0..R {
            c0[t] = x0.mul_add(uk[t], c0[t]);
            c1[t] = x1.mul_add(uk[t], c1[t]);
        }
    }
}

#[inline(always)]
fn stream_kernel(s: Stream<'_>) {
    let Stream {
        p,
        ld,
        n,
        k,
        packed,
        coef,
        rb,
        cols,
    } = s;
    let c0 = cols.start;
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + rb).min(n);
        let block = &packed[(r0 / R) * k * R..r1.div_ceil(R) * k * R];
        // Columns with entries of the lower triangle in rows r0..r1.
        let end = cols.end.min(r1);
        let mut j = c0;
        while j + 2 <= end {
            let (first, rest) = p[(j - c0) * ld..].split_at_mut(ld);
            let s0 = &mut first[r0..r1];
            let s1 = &mut rest[r0..r1];
            let a0 = &coef[j * k..j * k + k];
            let a1 = &coef[(j + 1) * k..(j + 1) * k + k];
            let mut it0 = s0.chunks_exact_mut(R);
            let mut it1 = s1.chunks_exact_mut(R);
            let mut itp = block.chunks_exact(k * R);
            for ((x0, x1), pc) in (&mut it0).zip(&mut it1).zip(&mut itp) {
                let mut c0 = [0.0; R];
                let mut c1 = [0.0; R];
                c0.copy_from_slice(x0);
                c1.copy_from_slice(x1);
                tile2(&mut c0, &mut c1, pc, a0, a1);
                x0.copy_from_slice(&c0);
                x1.copy_from_slice(&c1);
            }
            let (x0, x1) = (it0.into_remainder(), it1.into_remainder());
            if let (false, Some(pc)) = (x0.is_empty(), itp.next()) {
                let l = x0.len();
                let mut c0 = [0.0; R];
                let mut c1 = [0.0; R];
                c0[..l].copy_from_slice(x0);
                c1[..l].copy_from_slice(x1);
                tile2(&mut c0, &mut c1, pc, a0, a1);
                x0.copy_from_slice(&c0[..l]);
                x1.copy_from_slice(&c1[..l]);
            }
            j += 2;
        }
        if j < end {
            let s0 = &mut p[(j - c0) * ld + r0..(j - c0) * ld + r1];
            let a0 = &coef[j * k..j * k + k];
            for (x0, pc) in s0.chunks_mut(R).zip(block.chunks_exact(k * R)) {
                let l = x0.len();
                let mut c0 = [0.0; R];
                c0[..l].copy_from_slice(x0);
                tile1(&mut c0, pc, a0);
                x0.copy_from_slice(&c0[..l]);
            }
        }
        r0 = r1;
    }
}

/// The tiled kernel: faer on the lower triangle, tile by tile, the tiles shared among
/// `pieces` pieces of work run by rayon (1: on the calling thread).
///
/// The tile grid is fixed (origins at multiples of [`TILE`] from 0) whatever `pieces` is,
/// and each tile is the same faer call on the same data, so the result is bit-for-bit the
/// same for any number of pieces.
pub(crate) fn tiled_update(
    p: &mut [f64],
    ld: usize,
    n: usize,
    u: MatRef<'_, f64>,
    signs: &[f64],
    pieces: usize,
    ws: &mut KernelWorkspace,
) {
    let k = u.ncols();
    // v = u diag(signs), so that tile(I, J) −= u_I v_Jᵀ.
    ws.scaled.clear();
    ws.scaled.resize(n * k, 0.0);
    for (kk, &s) in signs.iter().enumerate() {
        let col = u.col(kk);
        for (i, v) in ws.scaled[kk * n..(kk + 1) * n].iter_mut().enumerate() {
            *v = s * col[i];
        }
    }
    let v = MatRef::from_column_major_slice(&ws.scaled, n, k);
    let pm = MatMut::from_column_major_slice_with_stride_mut(p, n, n, ld);
    tiled_block(pm, u, v, pieces.max(1));
}

/// The tiles of one diagonal block (its origin on the tile grid): split in two halves
/// along the grid, the two diagonal halves and the two halves of the off-diagonal part
/// below them go to two pieces of work.
fn tiled_block(p: MatMut<'_, f64>, u: MatRef<'_, f64>, v: MatRef<'_, f64>, pieces: usize) {
    let sz = p.nrows();
    let tiles = sz.div_ceil(TILE);
    if pieces <= 1 || tiles < 2 {
        diagonal_block(p, u, v);
        return;
    }
    let h = (tiles / 2) * TILE;
    // a = [..h, ..h], c = [h.., ..h], d = [h.., h..] (the upper part is not kept).
    let (a, _, c, d) = p.split_at_mut(h, h);
    let hc = (h / TILE / 2) * TILE;
    let (c1, c2) = c.split_at_col_mut(hc);
    let (u_top, u_bottom) = u.split_at_row(h);
    let (v_top, v_bottom) = v.split_at_row(h);
    let (v_left, v_right) = v_top.split_at_row(hc);
    let first = pieces / 2;
    rayon::join(
        || {
            tiled_block(a, u_top, v_top, first);
            off_diagonal(c1, u_bottom, v_left);
        },
        || {
            tiled_block(d, u_bottom, v_bottom, pieces - first);
            off_diagonal(c2, u_bottom, v_right);
        },
    );
}

/// One diagonal block on one thread, column of tiles by column of tiles.
fn diagonal_block(mut p: MatMut<'_, f64>, u: MatRef<'_, f64>, v: MatRef<'_, f64>) {
    let n = p.nrows();
    let mut j0 = 0;
    while j0 < n {
        let bj = TILE.min(n - j0);
        let (_, _, _, rest) = p.as_mut().split_at_mut(j0, j0);
        let (d, _, below, _) = rest.split_at_mut(bj, bj);
        triangular::matmul(
            d,
            BlockStructure::TriangularLower,
            Accum::Add,
            u.subrows(j0, bj),
            BlockStructure::Rectangular,
            v.subrows(j0, bj).transpose(),
            BlockStructure::Rectangular,
            -1.0,
            Par::Seq,
        );
        off_diagonal(below, u.subrows(j0 + bj, n - j0 - bj), v.subrows(j0, bj));
        j0 += bj;
    }
}

/// An off-diagonal part c (rows × cols, below the diagonal) −= u vᵀ, tile by tile on the
/// grid.
fn off_diagonal(mut c: MatMut<'_, f64>, u: MatRef<'_, f64>, v: MatRef<'_, f64>) {
    let (rows, cols) = (c.nrows(), c.ncols());
    let mut j0 = 0;
    while j0 < cols {
        let bj = TILE.min(cols - j0);
        let mut i0 = 0;
        while i0 < rows {
            let bi = TILE.min(rows - i0);
            matmul(
                c.as_mut().submatrix_mut(i0, j0, bi, bj),
                Accum::Add,
                u.subrows(i0, bi),
                v.subrows(j0, bj).transpose(),
                -1.0,
                Par::Seq,
            );
            i0 += bi;
        }
        j0 += bj;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn sample(n: usize, k: usize, ld: usize) -> (Vec<f64>, Mat<f64>, Vec<f64>) {
        let mut p = vec![0.0; ld * ld];
        let mut rnd = crate::test_rng::lcg(12345);
        for j in 0..n {
            for i in 0..=j {
                let x = rnd();
                p[j * ld + i] = x;
                p[i * ld + j] = x;
            }
        }
        let u = Mat::from_fn(n, k, |_, _| rnd());
        let signs = (0..k)
            .map(|kk| if kk % 3 == 2 { -1.0 } else { 1.0 })
            .collect();
        (p, u, signs)
    }

    fn check(n: usize, k: usize, tiled: bool) {
        let ld = n + 3;
        let (mut p, u, signs) = sample(n, k, ld);
        let p0 = p.clone();
        let mut ws = KernelWorkspace::default();
        if tiled {
            tiled_update(&mut p, ld, n, u.as_ref(), &signs, 1, &mut ws);
        } else {
            stream_update(&mut p, ld, n, u.as_ref(), &signs, 1, &mut ws);
        }
        for j in 0..n {
            for i in j..n {
                let mut want = p0[j * ld + i];
                for kk in 0..k {
                    want -= signs[kk] * u[(i, kk)] * u[(j, kk)];
                }
                let got = p[j * ld + i];
                assert!(
                    (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "({i},{j}) {got} vs {want}"
                );
            }
            // padding rows untouched
            for i in n..ld {
                assert_eq!(p[j * ld + i], p0[j * ld + i]);
            }
        }
    }

    #[test]
    fn stream_kernel_matches_definition() {
        for &(n, k) in &[(1, 1), (5, 2), (17, 3), (33, 2), (40, 7), (70, 12)] {
            check(n, k, false);
        }
    }

    #[test]
    fn tiled_kernel_matches_definition() {
        for &(n, k) in &[(1, 13), (20, 16), (300, 14), (530, 40)] {
            check(n, k, true);
        }
    }

    /// Any number of pieces gives the same bits as one (both kernels, sizes that split
    /// the tile grid and the columns unevenly, including a last partial tile).
    #[test]
    fn parallel_kernels_equal_the_sequential_ones_bit_for_bit() {
        for &(n, k, tiled) in &[
            (1, 3, false),
            (37, 5, false),
            (1031, 6, false),
            (1031, 40, true),
            (1300, 17, true),
            (520, 20, true),
            (2 * TILE + 1, 18, true),
        ] {
            let ld = n + 5;
            let (p0, u, signs) = sample(n, k, ld);
            let mut ws = KernelWorkspace::default();
            let mut want = p0.clone();
            if tiled {
                tiled_update(&mut want, ld, n, u.as_ref(), &signs, 1, &mut ws);
            } else {
                stream_update(&mut want, ld, n, u.as_ref(), &signs, 1, &mut ws);
            }
            for pieces in [2, 3, 4, 7] {
                let mut got = p0.clone();
                if tiled {
                    tiled_update(&mut got, ld, n, u.as_ref(), &signs, pieces, &mut ws);
                } else {
                    stream_update(&mut got, ld, n, u.as_ref(), &signs, pieces, &mut ws);
                }
                let same = got
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "n = {n}, k = {k}, tiled = {tiled}, pieces = {pieces}");
            }
        }
    }
}
