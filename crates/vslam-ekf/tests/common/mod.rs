//! Shared helpers of the integration tests: a tiny deterministic RNG, random well-conditioned
//! problems (SPD covariances, Jacobians, observations) and comparisons with the reference.

#![allow(dead_code, missing_docs, clippy::type_complexity)]

use faer::{Mat, MatRef};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, wrap_angle};

use crate::reference::{NaiveEkf, RefObs};

/// SplitMix64: small, deterministic, good enough for test data.
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    pub fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(-scale, scale)).collect()
    }
    pub fn mat(&mut self, r: usize, c: usize, scale: f64) -> Mat<f64> {
        Mat::from_fn(r, c, |_, _| self.uniform(-scale, scale))
    }
    /// A Jacobian near the identity pattern (well conditioned).
    pub fn jac(&mut self, r: usize, c: usize) -> Mat<f64> {
        let m = self.mat(r, c, 0.5);
        Mat::from_fn(r, c, |i, j| m[(i, j)] + if i == j { 1.0 } else { 0.0 })
    }
    /// A symmetric positive definite matrix with eigenvalues roughly in [floor, floor + d·scale²].
    pub fn spd(&mut self, d: usize, scale: f64, floor: f64) -> Mat<f64> {
        let a = self.mat(d, d, scale);
        let s = &a * a.transpose();
        Mat::from_fn(d, d, |i, j| {
            0.5 * (s[(i, j)] + s[(j, i)]) + if i == j { floor } else { 0.0 }
        })
    }
}

/// A random observation over `blocks` (block, dimension), in that order: innovation,
/// one Jacobian per block (the last one near the identity pattern, so that S is well
/// conditioned), noise.
/// A robot (x, y, θ) and `count` correlated 3-D landmarks, each inserted from the robot
/// with a Jacobian near the identity (for tests that need a big, coupled state).
pub fn correlated_map(rng: &mut Rng, count: usize) -> (Ekf, Vec<BlockId>) {
    let p0 = Mat::<f64>::from_fn(3, 3, |i, j| if i == j { 0.05 } else { 0.0 });
    let mut ekf = Ekf::new(&[0.0, 0.0, 0.3], p0.as_ref(), &[2]).unwrap();
    let added = Mat::<f64>::from_fn(3, 3, |a, b| if a == b { 0.2 } else { 0.0 });
    let ids = (0..count)
        .map(|i| {
            let j = Mat::<f64>::identity(3, 3) + rng.mat(3, 3, 0.4);
            let mean = [i as f64, 1.0, 0.5];
            ekf.insert_landmark(&mean, &[], &[(Block::Robot, j.as_ref())], added.as_ref())
                .unwrap()
        })
        .collect();
    (ekf, ids)
}

pub fn random_obs_over(rng: &mut Rng, blocks: &[(Block, usize)], m: usize) -> RefObs {
    let innovation = rng.vec(m, 0.3);
    let last = blocks.len() - 1;
    let jacobians = blocks
        .iter()
        .enumerate()
        .map(|(k, &(b, d))| {
            let h = if k == last {
                rng.jac(m, d)
            } else {
                rng.mat(m, d, 1.0)
            };
            (b, h)
        })
        .collect();
    RefObs::new(innovation, jacobians, rng.spd(m, 0.3, 0.05))
}

/// A random observation of landmark `id` (dimension `d`) from the robot (dimension `r`).
pub fn random_obs(rng: &mut Rng, id: BlockId, r: usize, d: usize, m: usize) -> RefObs {
    random_obs_over(rng, &[(Block::Robot, r), (Block::Id(id), d)], m)
}

/// Both filters with the same robot block: r-dimensional, last component an angle.
pub fn pair(rng: &mut Rng, r: usize, joseph: bool) -> (Ekf, NaiveEkf) {
    let x = rng.vec(r, 2.0);
    let p = rng.spd(r, 0.5, 0.05);
    let angles = [r - 1];
    let fast = Ekf::new(&x, p.as_ref(), &angles)
        .unwrap()
        .with_options(vslam_ekf::UpdateOptions {
            joseph,
            ..Default::default()
        });
    let naive = NaiveEkf::new(&x, p.as_ref(), &angles);
    (fast, naive)
}

/// Random insertion arguments: sources are the robot and sometimes an existing block.
pub fn random_insert(
    rng: &mut Rng,
    ekf: &Ekf,
    d: usize,
) -> (Vec<f64>, Vec<usize>, Vec<(Block, Mat<f64>)>, Mat<f64>) {
    let mean = rng.vec(d, 5.0);
    let angles = if rng.below(4) == 0 {
        vec![d - 1]
    } else {
        vec![]
    };
    let mut sources = vec![(Block::Robot, rng.jac(d, ekf.robot_dim()))];
    let ids: Vec<BlockId> = ekf.blocks().map(|b| b.0).collect();
    if !ids.is_empty() && rng.below(2) == 0 {
        let id = ids[rng.below(ids.len())];
        let dl = ekf.block_dim(id).unwrap();
        sources.push((Block::Id(id), rng.mat(d, dl, 0.5)));
    }
    let added = rng.spd(d, 0.4, 0.02);
    (mean, angles, sources, added)
}

pub fn insert_both(rng: &mut Rng, fast: &mut Ekf, naive: &mut NaiveEkf, d: usize) -> BlockId {
    let (mean, angles, sources, added) = random_insert(rng, fast, d);
    let srcs: Vec<(Block, MatRef<'_, f64>)> =
        sources.iter().map(|(b, j)| (*b, j.as_ref())).collect();
    let id = fast
        .insert_landmark(&mean, &angles, &srcs, added.as_ref())
        .unwrap();
    let id2 = naive.insert(&mean, &angles, &srcs, added.as_ref());
    assert_eq!(id, id2);
    id
}

/// Clones components `components` of `source` in both filters.
pub fn clone_both(
    fast: &mut Ekf,
    naive: &mut NaiveEkf,
    source: Block,
    components: core::ops::Range<usize>,
) -> BlockId {
    let id = fast.clone_block(source, components.clone()).unwrap();
    let id2 = naive.clone_block(source, components);
    assert_eq!(id, id2);
    assert_eq!(fast.kind(id), Ok(BlockKind::Clone));
    id
}

/// The dimension of every added block of `kind`, by id.
pub fn blocks_of(ekf: &Ekf, kind: BlockKind) -> Vec<(BlockId, usize)> {
    ekf.blocks()
        .filter(|b| b.1 == kind)
        .map(|b| (b.0, ekf.block_dim(b.0).unwrap()))
        .collect()
}

/// Largest absolute entry.
pub fn max_abs(m: MatRef<'_, f64>) -> f64 {
    let mut s = 0.0f64;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            s = s.max(m[(i, j)].abs());
        }
    }
    s
}

/// Asserts the fast filter equals the reference to `tol` relative (angles compared wrapped).
pub fn assert_close(fast: &Ekf, naive: &NaiveEkf, tol: f64, ctx: &str) {
    assert_eq!(fast.dim(), naive.dim(), "{ctx}: dim");
    let ids: Vec<(BlockId, BlockKind)> = fast.blocks().collect();
    assert_eq!(ids, naive.ids(), "{ctx}: ids and kinds");
    for (id, _) in &ids {
        let b = Block::Id(*id);
        assert_eq!(fast.block_range(b).unwrap(), naive.range(b), "{ctx}: range");
        let mut angles = naive.angles(b);
        angles.sort_unstable();
        assert_eq!(fast.block_angles(b).unwrap(), angles, "{ctx}: angles");
    }
    let p = fast.covariance().to_mat();
    let p = p.as_ref();
    let scale = max_abs(naive.p.as_ref()).max(1.0);
    for j in 0..p.ncols() {
        for i in 0..p.nrows() {
            let (a, b) = (p[(i, j)], naive.p[(i, j)]);
            assert!(
                (a - b).abs() <= tol * scale,
                "{ctx}: P({i},{j}) = {a} vs reference {b} (scale {scale})"
            );
        }
    }
    let xs = naive.x.iter().fold(1.0f64, |s, v| s.max(v.abs()));
    for (i, (a, b)) in fast.mean().iter().zip(&naive.x).enumerate() {
        let diff = wrap_angle(a - b).abs().min((a - b).abs());
        assert!(diff <= tol * xs, "{ctx}: x[{i}] = {a} vs reference {b}");
    }
}

/// Exact symmetry and positive semi-definiteness (min eigenvalue ≥ −tol·max|P|).
pub fn assert_sym_psd(p: MatRef<'_, f64>, tol: f64, ctx: &str) {
    let n = p.nrows();
    for j in 0..n {
        for i in 0..j {
            assert_eq!(
                p[(i, j)].to_bits(),
                p[(j, i)].to_bits(),
                "{ctx}: P not exactly symmetric at ({i},{j})"
            );
        }
    }
    if n == 0 {
        return;
    }
    let eig = p.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        min >= -tol * max_abs(p).max(1e-300),
        "{ctx}: min eigenvalue {min}"
    );
}

/// Asserts |a − b| ≤ tol · max(max|b|, 1) entrywise (and equal shapes).
pub fn assert_mat_close(a: MatRef<'_, f64>, b: MatRef<'_, f64>, tol: f64, ctx: &str) {
    assert_eq!(
        (a.nrows(), a.ncols()),
        (b.nrows(), b.ncols()),
        "{ctx}: shape"
    );
    let scale = max_abs(b).max(1.0);
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            assert!(
                (a[(i, j)] - b[(i, j)]).abs() <= tol * scale,
                "{ctx}: ({i},{j}) = {} vs {} (scale {scale})",
                a[(i, j)],
                b[(i, j)]
            );
        }
    }
}

/// Asserts two matrices are bit-for-bit equal.
pub fn assert_mat_bits(a: MatRef<'_, f64>, b: MatRef<'_, f64>, ctx: &str) {
    assert_eq!(
        (a.nrows(), a.ncols()),
        (b.nrows(), b.ncols()),
        "{ctx}: shape"
    );
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            assert_eq!(
                a[(i, j)].to_bits(),
                b[(i, j)].to_bits(),
                "{ctx}: ({i},{j}) = {} vs {}",
                a[(i, j)],
                b[(i, j)]
            );
        }
    }
}

/// Asserts a NIS (or any non-negative scalar) equals the reference to `tol` relative
/// (absolute below 1).
pub fn assert_scalar_close(got: f64, want: f64, tol: f64, ctx: &str) {
    assert!(
        (got - want).abs() <= tol * want.abs().max(1.0),
        "{ctx}: {got} vs reference {want}"
    );
}

/// `got` equals `want`: the same blocks, means to `tol` relative (to 1 + |x|), covariance
/// entries to `tol` relative to √(Pᵢᵢ Pⱼⱼ).
pub fn assert_same_filter(got: &Ekf, want: &Ekf, tol: f64, what: &str) {
    assert_eq!(got.dim(), want.dim(), "{what}: dimension");
    let (pg, pw) = (got.covariance().to_mat(), want.covariance().to_mat());
    let (pg, pw) = (pg.as_ref(), pw.as_ref());
    let n = want.dim();
    for i in 0..n {
        let (a, b) = (got.mean()[i], want.mean()[i]);
        let scale = pw[(i, i)].sqrt().max(1e-300);
        assert!(
            (a - b).abs() <= tol * (1.0 + b.abs()),
            "{what}: mean {i}: {a} vs {b}"
        );
        for j in 0..n {
            let s = scale * pw[(j, j)].sqrt();
            let (a, b) = (pg[(i, j)], pw[(i, j)]);
            assert!((a - b).abs() <= tol * s, "{what}: P({i},{j}) {a} vs {b}");
        }
    }
    let ids_g: Vec<_> = got.blocks().collect();
    let ids_w: Vec<_> = want.blocks().collect();
    assert_eq!(ids_g, ids_w, "{what}: blocks");
}
