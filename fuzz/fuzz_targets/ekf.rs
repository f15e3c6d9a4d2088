//! Fuzzes the estimator (`vslam_ekf::Ekf`): the input is read as a sequence of operations
//! on a small filter (robot block of 3 with its heading an angle, up to 24 state
//! components): predict, update (standard or Joseph form, several observations over
//! several blocks), insert a landmark, clone part of a block, inflate a block,
//! marginalize a block, set a block's mean.
//!
//! An operation may return an error; the filter must then be exactly as before (mean,
//! covariance and blocks, bit for bit). After every operation that succeeds:
//!
//! - P is exactly (bit-for-bit) symmetric, and every entry of P and of the mean finite;
//! - every variance (diagonal entry of P) is ≥ 0 (the estimator's guarantee at any
//!   variance accuracy, `Ekf::set_variance_accuracy`);
//! - with the strict accuracy 10⁻⁹ (chosen by the input's first byte; the default 10⁻⁶
//!   otherwise), P is also positive semidefinite: its smallest eigenvalue (nalgebra's
//!   `SymmetricEigen`) is ≥ −10⁻⁶ · max(1, largest |eigenvalue|), the bound the
//!   estimator's own 10⁵-operation test holds (docs/decisions.md);
//! - every angle of the mean is in (−π, π];
//! - what the operation must leave alone is unchanged, bit for bit: predict changes only
//!   the robot's rows and columns, inflate only the block's own covariance; insert and
//!   clone keep the old state as the leading block; a clone's rows are exact copies of
//!   its source's; marginalize removes exactly the block's rows and columns; the standard
//!   update never raises a variance.
//!
//! Numbers are drawn over a wide range (covariance scales 10⁻⁸..10¹⁴, gains up to 100)
//! so that sequences reach P ~ 10¹³ and beyond, and the overflow paths are exercised.
//! The byte format is simple on purpose (docs/fuzzing.md): seeds can be written by hand.

#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::{DMatrix, SymmetricEigen};
use vslam_ekf::faer::{Mat, MatRef};
use vslam_ekf::{Block, BlockId, BlockKind, Ekf, Observations, UpdateOptions};

/// The largest state the target grows.
const MAX_DIM: usize = 24;
/// The most operations of one input.
const MAX_OPS: usize = 64;
/// Relative tolerance of the eigenvalue check (strict accuracy only).
const PSD_TOL: f64 = 1e-6;
/// The strict variance accuracy under which P stays positive semidefinite.
const STRICT_ACCURACY: f64 = 1e-9;

/// The input as a stream of bytes; zeros once it is exhausted.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Bytes<'_> {
    fn done(&self) -> bool {
        self.pos >= self.data.len()
    }

    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    /// An integer in lo..=hi.
    fn int(&mut self, lo: i32, hi: i32) -> i32 {
        lo + i32::from(self.u8()) % (hi - lo + 1)
    }

    /// A value in [−1, 1).
    fn unit(&mut self) -> f64 {
        f64::from(i16::from_le_bytes([self.u8(), self.u8()])) / 32768.0
    }

    /// A value in (−10³, 10³), at a magnitude 10⁻³..10³.
    fn small(&mut self) -> f64 {
        let e = self.int(-3, 3);
        self.unit() * 10f64.powi(e)
    }

    /// A positive scale 10⁻⁸..2·10¹⁴.
    fn scale(&mut self) -> f64 {
        let e = self.int(-8, 14);
        (1.0 + f64::from(self.u8()) / 256.0) * 10f64.powi(e)
    }

    /// A d×d positive semidefinite matrix s·A·Aᵀ (A d×k, k ≤ d: possibly singular),
    /// plus, on a flag, a positive diagonal; exactly symmetric.
    fn psd(&mut self, d: usize, positive_diagonal: bool) -> Mat<f64> {
        let k = 1 + usize::from(self.u8()) % d;
        let mut a = Mat::<f64>::zeros(d, k);
        for j in 0..k {
            for i in 0..d {
                a[(i, j)] = self.unit();
            }
        }
        let s = self.scale();
        let flag = self.u8();
        let diagonal = if positive_diagonal || flag & 1 == 1 {
            self.scale()
                * if positive_diagonal {
                    1.0
                } else {
                    f64::from(flag) / 256.0
                }
        } else {
            0.0
        };
        let mut m = Mat::<f64>::zeros(d, d);
        for j in 0..d {
            for i in 0..=j {
                let dot: f64 = (0..k).map(|q| a[(i, q)] * a[(j, q)]).sum();
                m[(i, j)] = s * dot + if i == j { diagonal } else { 0.0 };
                m[(j, i)] = m[(i, j)];
            }
        }
        m
    }

    /// A d×c matrix of `small` values, some entries zero.
    fn jacobian(&mut self, rows: usize, cols: usize) -> Mat<f64> {
        let zeros = self.u8();
        let mut m = Mat::<f64>::zeros(rows, cols);
        for j in 0..cols {
            for i in 0..rows {
                let v = self.small();
                m[(i, j)] = if (zeros >> ((i + j) % 8)) & 1 == 1 {
                    0.0
                } else {
                    v
                };
            }
        }
        m
    }
}

/// The filter's state, copied, to compare with after an operation.
#[derive(Clone, PartialEq)]
struct Snapshot {
    mean: Vec<u64>,
    p: Vec<u64>,
    n: usize,
    blocks: Vec<(BlockId, BlockKind)>,
}

impl Snapshot {
    fn of(ekf: &Ekf) -> Self {
        let n = ekf.dim();
        let p = ekf.covariance();
        Self {
            mean: ekf.mean().iter().map(|v| v.to_bits()).collect(),
            p: (0..n * n).map(|k| p[(k % n, k / n)].to_bits()).collect(),
            n,
            blocks: ekf.blocks().collect(),
        }
    }

    fn p(&self, i: usize, j: usize) -> u64 {
        self.p[j * self.n + i]
    }
}

fn bits(p: vslam_ekf::Covariance<'_>, i: usize, j: usize) -> u64 {
    p[(i, j)].to_bits()
}

/// Symmetry, finiteness, non-negative variances, wrapped angles; PSD when `strict`.
fn check_invariants(ekf: &Ekf, what: &str, strict: bool) {
    let n = ekf.dim();
    let p = ekf.covariance();
    assert_eq!((p.nrows(), p.ncols()), (n, n), "{what}: covariance shape");
    for j in 0..n {
        for i in 0..n {
            assert!(p[(i, j)].is_finite(), "{what}: P[{i},{j}] = {}", p[(i, j)]);
            assert_eq!(
                bits(p, i, j),
                bits(p, j, i),
                "{what}: P[{i},{j}] = {:e} but P[{j},{i}] = {:e}",
                p[(i, j)],
                p[(j, i)]
            );
        }
    }
    for (i, x) in ekf.mean().iter().enumerate() {
        assert!(x.is_finite(), "{what}: mean[{i}] = {x}");
        if ekf.is_angle(i) {
            assert!(
                *x > -std::f64::consts::PI && *x <= std::f64::consts::PI,
                "{what}: angle mean[{i}] = {x}"
            );
        }
    }
    if strict {
        let m = DMatrix::from_fn(n, n, |i, j| p[(i, j)]);
        let eig = SymmetricEigen::new(m).eigenvalues;
        let lo = eig.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = eig.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(
            lo >= -PSD_TOL * hi.max(1.0),
            "{what}: not PSD: smallest eigenvalue {lo:e}, largest |eigenvalue| {hi:e} (n = {n})"
        );
    }
    for i in 0..n {
        assert!(
            p[(i, i)] >= 0.0,
            "{what}: negative variance P[{i},{i}] = {:e} (n = {n}, largest diagonal {:e})",
            p[(i, i)],
            (0..n).map(|k| p[(k, k)]).fold(0.0, f64::max)
        );
    }
}

/// A block to address: the robot, one of the added blocks, or (rarely) one that is not
/// in the state.
fn pick_block(b: &mut Bytes<'_>, ekf: &Ekf) -> Block {
    let ids: Vec<BlockId> = ekf.blocks().map(|(id, _)| id).collect();
    let c = usize::from(b.u8());
    if c == 255 {
        return Block::Id(BlockId(1_000_000));
    }
    match c % (ids.len() + 1) {
        0 => Block::Robot,
        k => Block::Id(ids[k - 1]),
    }
}

fn block_dim(ekf: &Ekf, block: Block) -> usize {
    ekf.block_dim(block).unwrap_or(1)
}

fuzz_target!(|data: &[u8]| {
    // The top bit of the first byte picks the strict variance accuracy (the byte is also
    // read as usual below, so the seeds' meaning is unchanged).
    let strict = data.first().is_some_and(|&c| c & 0x80 != 0);
    let mut b = Bytes { data, pos: 0 };
    let mean = [b.small(), b.small(), b.unit() * 4.0];
    let p0 = b.psd(3, false);
    let Ok(mut ekf) = Ekf::new(&mean, p0.as_ref(), &[2]) else {
        return;
    };
    if strict {
        ekf.set_variance_accuracy(STRICT_ACCURACY)
            .expect("a valid tolerance");
    }
    check_invariants(&ekf, "new", strict);

    for op_index in 0..MAX_OPS {
        if b.done() {
            break;
        }
        let before = Snapshot::of(&ekf);
        let n = before.n;
        let op = b.u8() % 7;
        let (what, result): (&str, Result<(), vslam_ekf::EkfError>) = match op {
            0 => {
                let gain = b.unit() * 10f64.powi(b.int(0, 2));
                let off = b.u8() & 1 == 1;
                let mut g = Mat::<f64>::zeros(3, 3);
                for j in 0..3 {
                    for i in 0..3 {
                        let v = if off { b.small() } else { 0.0 };
                        g[(i, j)] = if i == j { gain + v } else { v };
                    }
                }
                let q = b.psd(3, false);
                let x = [
                    ekf.mean()[0] + b.small(),
                    ekf.mean()[1] + b.small(),
                    ekf.mean()[2] + b.unit(),
                ];
                let r = ekf.predict(&x, g.as_ref(), q.as_ref());
                if r.is_ok() {
                    let after = Snapshot::of(&ekf);
                    for j in 3..n {
                        for i in 3..n {
                            assert_eq!(after.p(i, j), before.p(i, j), "predict changed P[{i},{j}]");
                        }
                        assert_eq!(after.mean[j], before.mean[j], "predict changed mean[{j}]");
                    }
                }
                ("predict", r)
            }
            1 => {
                let joseph = b.u8() & 1 == 1;
                ekf.set_options(UpdateOptions { joseph, ..Default::default() });
                let mut obs = Observations::new();
                for _ in 0..1 + b.u8() % 3 {
                    let m = 1 + usize::from(b.u8() % 3);
                    let mut jacs = Vec::new();
                    for _ in 0..1 + b.u8() % 3 {
                        let block = pick_block(&mut b, &ekf);
                        jacs.push((block, b.jacobian(m, block_dim(&ekf, block))));
                    }
                    let y: Vec<f64> = (0..m).map(|_| b.small()).collect();
                    let r = b.psd(m, true);
                    let refs: Vec<(Block, MatRef<'_, f64>)> =
                        jacs.iter().map(|(k, h)| (*k, h.as_ref())).collect();
                    // A block listed twice is refused here, the batch unchanged.
                    let len = obs.len();
                    if obs.push(&y, &refs, r.as_ref()).is_err() {
                        assert_eq!(obs.len(), len);
                    }
                }
                let r = ekf.update(&obs).map(|_| ());
                if r.is_ok() && !joseph {
                    let after = Snapshot::of(&ekf);
                    for i in 0..n {
                        let (old, new) = (
                            f64::from_bits(before.p(i, i)),
                            f64::from_bits(after.p(i, i)),
                        );
                        assert!(
                            new <= old,
                            "the update raised P[{i},{i}] from {old:e} to {new:e}"
                        );
                    }
                }
                (if joseph { "update (Joseph)" } else { "update" }, r)
            }
            2 => {
                let d = 1 + usize::from(b.u8() % 3);
                let mean: Vec<f64> = (0..d).map(|_| b.small()).collect();
                let angles: Vec<usize> = if b.u8() & 1 == 1 { vec![0] } else { vec![] };
                let mut jacs = Vec::new();
                for _ in 0..b.u8() % 3 {
                    let block = pick_block(&mut b, &ekf);
                    jacs.push((block, b.jacobian(d, block_dim(&ekf, block))));
                }
                let added = b.psd(d, false);
                if n + d > MAX_DIM {
                    continue;
                }
                let refs: Vec<(Block, MatRef<'_, f64>)> =
                    jacs.iter().map(|(k, h)| (*k, h.as_ref())).collect();
                let r = ekf.insert_landmark(&mean, &angles, &refs, added.as_ref());
                if let Ok(id) = r {
                    assert!(
                        !before.blocks.iter().any(|(old, _)| *old == id),
                        "id {id} reused"
                    );
                    assert_eq!(ekf.dim(), n + d);
                    check_leading(&before, &ekf, "insert_landmark");
                }
                ("insert_landmark", r.map(|_| ()))
            }
            3 => {
                let source = pick_block(&mut b, &ekf);
                let start = usize::from(b.u8() % 4);
                let end = start + usize::from(b.u8() % 4);
                if n + end.saturating_sub(start) > MAX_DIM {
                    continue;
                }
                let src = ekf.block_range(source);
                let r = ekf.clone_block(source, start..end);
                if r.is_ok() {
                    let src = src.expect("a cloned block exists");
                    let d = end - start;
                    assert_eq!(ekf.dim(), n + d);
                    check_leading(&before, &ekf, "clone_block");
                    let after = Snapshot::of(&ekf);
                    let s = src.start + start;
                    for i in 0..d {
                        assert_eq!(after.mean[n + i], before.mean[s + i], "clone mean");
                        for j in 0..n {
                            assert_eq!(
                                after.p(n + i, j),
                                before.p(s + i, j),
                                "clone row {i}, col {j}"
                            );
                        }
                        for k in 0..d {
                            assert_eq!(
                                after.p(n + i, n + k),
                                before.p(s + i, s + k),
                                "clone block"
                            );
                        }
                    }
                }
                ("clone_block", r.map(|_| ()))
            }
            4 => {
                let block = pick_block(&mut b, &ekf);
                let added = b.psd(block_dim(&ekf, block), false);
                let range = ekf.block_range(block);
                let r = ekf.inflate(block, added.as_ref());
                if r.is_ok() {
                    let range = range.expect("an inflated block exists");
                    let after = Snapshot::of(&ekf);
                    assert_eq!(after.mean, before.mean, "inflate changed the mean");
                    for j in 0..n {
                        for i in 0..n {
                            if !(range.contains(&i) && range.contains(&j)) {
                                assert_eq!(
                                    after.p(i, j),
                                    before.p(i, j),
                                    "inflate changed P[{i},{j}]"
                                );
                            }
                        }
                    }
                }
                ("inflate", r)
            }
            5 => {
                let block = pick_block(&mut b, &ekf);
                let id = match block {
                    Block::Id(id) => id,
                    Block::Robot => BlockId(u64::from(b.u8())),
                };
                let range = ekf.block_range(id);
                let r = ekf.marginalize(id);
                if r.is_ok() {
                    let range = range.expect("a marginalized block exists");
                    let kept: Vec<usize> = (0..n).filter(|i| !range.contains(i)).collect();
                    let after = Snapshot::of(&ekf);
                    assert_eq!(after.n, kept.len());
                    assert!(!ekf.contains(id));
                    for (a, &i) in kept.iter().enumerate() {
                        assert_eq!(after.mean[a], before.mean[i], "marginalize mean");
                        for (c, &j) in kept.iter().enumerate() {
                            assert_eq!(after.p(a, c), before.p(i, j), "marginalize P[{i},{j}]");
                        }
                    }
                }
                ("marginalize", r)
            }
            _ => {
                let block = pick_block(&mut b, &ekf);
                let d = block_dim(&ekf, block);
                let mean: Vec<f64> = (0..d).map(|_| b.small()).collect();
                let r = ekf.set_block_mean(block, &mean);
                if r.is_ok() {
                    assert_eq!(Snapshot::of(&ekf).p, before.p, "set_block_mean changed P");
                }
                ("set_block_mean", r)
            }
        };
        let what = format!("op {op_index} ({what})");
        match result {
            Ok(()) => check_invariants(&ekf, &what, strict),
            Err(e) => assert!(
                Snapshot::of(&ekf) == before,
                "{what} returned {e} but changed the filter"
            ),
        }
    }
});

/// After an insertion or a clone: the old state is the leading block, bit for bit.
fn check_leading(before: &Snapshot, ekf: &Ekf, what: &str) {
    let after = Snapshot::of(ekf);
    let n = before.n;
    assert_eq!(
        &after.mean[..n],
        &before.mean[..],
        "{what} changed the old mean"
    );
    for j in 0..n {
        for i in 0..n {
            assert_eq!(after.p(i, j), before.p(i, j), "{what} changed P[{i},{j}]");
        }
    }
    assert_eq!(&after.blocks[..before.blocks.len()], &before.blocks[..]);
}
