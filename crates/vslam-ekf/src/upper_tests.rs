//! The estimator's operations write nothing above the diagonal of P outside each block's
//! own diagonal block: the upper triangle's pages of a large filter are never committed,
//! so its resident memory is that of one triangle (see `storage.rs`).

use faer::Mat;

use crate::{Block, BlockId, Ekf, Observations};

/// Every block here has 3 components: entry (i, j) lies in a diagonal block iff
/// i / 3 = j / 3.
const D: usize = 3;

fn poison_upper(ekf: &mut Ekf) {
    let (data, ld, _) = ekf.p.raw_mut();
    for j in 0..ld {
        for i in 0..j {
            data[j * ld + i] = f64::NAN;
        }
    }
}

fn assert_upper_unwritten(ekf: &mut Ekf, what: &str) {
    let (data, ld, _) = ekf.p.raw_mut();
    for j in 0..ld {
        for i in (0..j).filter(|i| i / D != j / D) {
            let v = data[j * ld + i];
            assert!(
                v.is_nan() || v.to_bits() == 0,
                "{what}: ({i}, {j}) written: {v}"
            );
        }
    }
}

/// A deterministic pseudo-random matrix.
fn mat(rows: usize, cols: usize, seed: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |i, j| {
        (((i * 31 + j * 17 + seed * 7) % 23) as f64 / 23.0 - 0.5) * 0.4
    })
}

fn observe(ekf: &mut Ekf, ids: &[BlockId], seed: usize) {
    let mut obs = Observations::new();
    let noise = Mat::<f64>::from_fn(2, 2, |a, b| if a == b { 0.01 } else { 0.0 });
    for (k, &id) in ids.iter().enumerate() {
        let (hr, hl) = (mat(2, D, seed + k), mat(2, D, seed + k + 1));
        obs.push(
            &[0.01, -0.02],
            &[(Block::Robot, hr.as_ref()), (Block::Id(id), hl.as_ref())],
            noise.as_ref(),
        )
        .unwrap();
    }
    ekf.update(&obs).unwrap();
}

/// Insertion, prediction, update, clone, marginalization, inflation and a compressed
/// area's global update, on a memory-mapped filter (capacity 900: 6.5 MB).
#[test]
fn no_operation_writes_the_upper_triangle() {
    let p0 = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 0.1 } else { 0.0 });
    let mut ekf = Ekf::with_capacity(&[0.0, 0.0, 0.0], p0.as_ref(), &[2], 900).unwrap();
    poison_upper(&mut ekf);
    let added = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 0.5 } else { 0.0 });
    let mut ids = Vec::new();
    for i in 0..60 {
        let j = mat(D, D, i);
        let mean = [i as f64, 1.0, 0.5];
        let id = ekf
            .insert_landmark(&mean, &[], &[(Block::Robot, j.as_ref())], added.as_ref())
            .unwrap();
        ids.push(id);
    }
    assert_upper_unwritten(&mut ekf, "insertions");
    let g = Mat::<f64>::identity(D, D) + mat(D, D, 5);
    let q = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 1e-3 } else { 0.0 });
    for step in 0..5 {
        let mean = ekf.robot_mean().to_vec();
        ekf.predict(&mean, g.as_ref(), q.as_ref()).unwrap();
        assert_upper_unwritten(&mut ekf, "predict");
        let seen: Vec<BlockId> = ids.iter().copied().skip(step * 7).step_by(5).collect();
        observe(&mut ekf, &seen, step);
        assert_upper_unwritten(&mut ekf, "update");
        let clone = ekf.clone_block(Block::Robot, 0..D).unwrap();
        assert_upper_unwritten(&mut ekf, "clone");
        let jc = mat(D, D, step + 11);
        let jr = mat(D, D, step + 13);
        let id = ekf
            .insert_landmark(
                &[1.0, 2.0, 3.0],
                &[],
                &[(Block::Id(clone), jc.as_ref()), (Block::Robot, jr.as_ref())],
                added.as_ref(),
            )
            .unwrap();
        ids.push(id);
        assert_upper_unwritten(&mut ekf, "insertion from a clone");
        ekf.marginalize(clone).unwrap();
        assert_upper_unwritten(&mut ekf, "marginalization");
        ekf.marginalize(ids.remove(step * 3)).unwrap();
        assert_upper_unwritten(&mut ekf, "removal");
        let inflation = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 1e-2 } else { 0.0 });
        ekf.inflate(Block::Id(ids[10]), inflation.as_ref()).unwrap();
        assert_upper_unwritten(&mut ekf, "inflation");
    }
    let area_ids: Vec<BlockId> = ids.iter().copied().take(6).collect();
    let mut area = ekf.local_area(&area_ids).unwrap();
    let mut obs = Observations::new();
    let noise = Mat::<f64>::from_fn(2, 2, |a, b| if a == b { 0.01 } else { 0.0 });
    let (hr, hl) = (mat(2, D, 40), mat(2, D, 41));
    obs.push(
        &[0.01, 0.02],
        &[
            (Block::Robot, hr.as_ref()),
            (Block::Id(area_ids[2]), hl.as_ref()),
        ],
        noise.as_ref(),
    )
    .unwrap();
    area.update(&obs).unwrap();
    ekf.apply_local(&mut area).unwrap();
    assert_upper_unwritten(&mut ekf, "compressed global update");
    // An area of `open_area`, with a clone, an insertion and a removal in it.
    let (mut local, open) = ekf.open_area(&area_ids).unwrap();
    local.update(&obs).unwrap();
    let clone = local.clone_block(Block::Robot, 0..D).unwrap();
    let j = mat(D, D, 42);
    let added = Mat::<f64>::from_fn(D, D, |i, j| if i == j { 0.1 } else { 0.0 });
    let sources = [(Block::Id(clone), j.as_ref())];
    local
        .insert_landmark(&[1.0; D], &[], &sources, added.as_ref())
        .unwrap();
    local.marginalize(area_ids[4]).unwrap();
    ekf.close_area(&local, &open).unwrap();
    assert_upper_unwritten(&mut ekf, "closing an area");
}
