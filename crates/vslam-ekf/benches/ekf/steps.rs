//! The whole-step cases of the estimator's benchmark: [`Stepper`] (predict, block update,
//! clone, insertion, marginalization of a clone) and [`Local`] (the compressed EKF's local
//! steps and global updates), with their bounds.

use std::hint::black_box;
use std::time::{Duration, Instant};

use faer::Mat;
use vslam_ekf::{Block, BlockId, Ekf, Observations};

use crate::machine::Machine;
use crate::reference::RefObs;
use crate::{D, M, R, bound_predict, bound_update, refill};

/// The bound of a whole step: its predict and its update (m = 20, k = 40); the clone,
/// the insertion and the marginalization of a clone move O(n) bytes, not counted.
pub(crate) fn bound_step(n: usize, mc: Machine) -> f64 {
    bound_predict(n, mc) + bound_update(n, 20 * M, 20, mc)
}

pub(crate) fn two_threads() -> vslam_ekf::UpdateOptions {
    vslam_ekf::UpdateOptions {
        threads: 2,
        ..Default::default()
    }
}

/// A whole step as the pipeline makes one: predict; a block update of m = 20
/// observations; a clone of the robot's pose; a new landmark inserted from the robot
/// (cross-covariances with everything); the previous step's clone marginalized.
///
/// The map grows by one landmark per step; after [`Stepper::REGROW`] steps the filter is
/// reset to its starting copy, outside the timed part (`step` returns the time of the
/// step alone).
pub(crate) struct Stepper<'a> {
    /// The filter to reset to (none: never reset).
    pub(crate) start: Option<&'a Ekf>,
    pub(crate) ekf: Ekf,
    pub(crate) threads: usize,
    pub(crate) batch: Observations,
    pub(crate) obs: &'a [RefObs],
    pub(crate) last_clone: Option<BlockId>,
    pub(crate) steps: usize,
    pub(crate) source: Mat<f64>,
    pub(crate) added: Mat<f64>,
    /// Each timed step's clone, insertion and marginalization times \[s\] (in that
    /// order), with the state dimension before each.
    pub(crate) layout: [Vec<(f64, usize)>; 3],
}

/// The layout operations of a step, their record names and byte models (see
/// [`layout_bytes`]).
pub(crate) const LAYOUT_OPS: [&str; 3] = ["clone", "insert", "marginalize"];

/// Bytes a layout operation must move at state dimension n, counted as STREAM does
/// (read and written bytes, no write-allocate), in whole 64-byte cache lines where the
/// access is one short run per column (the storage keeps the lower triangle, so a block's
/// rows are one short run in each earlier column):
/// - clone of the robot (r = 3): its r columns read (8 r n) and r entries written in
///   every column (one line each, 64 n);
/// - insertion from the robot: the robot's columns read for the cross-covariances
///   (8 r n) and the new block's rows written (64 n);
/// - marginalizing the previous step's clone, a few blocks from the end: in every
///   earlier column the short run below it moved up (one line read, one written:
///   128 n).
pub(crate) fn layout_bytes(op: usize, n: usize) -> f64 {
    let n = n as f64;
    match op {
        0 | 1 => 8.0 * R as f64 * n + 64.0 * n,
        _ => 128.0 * n,
    }
}

impl<'a> Stepper<'a> {
    pub(crate) const REGROW: usize = 32;

    /// Steps on a copy of `start` (its capacity: reserve 2·d per step when building it).
    pub(crate) fn new(start: &'a Ekf, threads: usize, obs: &'a [RefObs]) -> Self {
        let mut s = Self::owning(start.clone(), obs);
        s.start = Some(start);
        s.set_threads(threads);
        s
    }

    /// Steps on `ekf` itself, never reset.
    pub(crate) fn owning(ekf: Ekf, obs: &'a [RefObs]) -> Self {
        Self {
            start: None,
            ekf,
            threads: 1,
            batch: Observations::new(),
            obs,
            last_clone: None,
            steps: 0,
            source: Mat::from_fn(D, R, |i, j| if i == j { 1.0 } else { 0.1 }),
            added: Mat::from_fn(D, D, |i, j| if i == j { 0.5 } else { 0.0 }),
            layout: Default::default(),
        }
    }

    pub(crate) fn set_threads(&mut self, threads: usize) {
        self.threads = threads;
        self.ekf.set_options(vslam_ekf::UpdateOptions {
            threads,
            ..Default::default()
        });
    }

    pub(crate) fn step(&mut self, g: &Mat<f64>, q: &Mat<f64>) -> Duration {
        if let Some(start) = self.start.filter(|_| self.steps == Self::REGROW) {
            self.ekf.clone_from(start);
            self.set_threads(self.threads);
            self.last_clone = None;
            self.steps = 0;
        }
        self.steps += 1;
        let t = Instant::now();
        let ekf = &mut self.ekf;
        let mean = ekf.robot_mean().to_vec();
        ekf.predict(&mean, g.as_ref(), q.as_ref()).expect("predict");
        refill(&mut self.batch, self.obs);
        black_box(ekf.update(&self.batch).expect("update"));
        let (t1, n1) = (Instant::now(), ekf.dim());
        let clone = ekf.clone_block(Block::Robot, 0..R).expect("clone");
        let (t2, n2) = (Instant::now(), ekf.dim());
        let mean = [self.steps as f64, -1.0, 0.5];
        ekf.insert_landmark(
            &mean,
            &[],
            &[(Block::Robot, self.source.as_ref())],
            self.added.as_ref(),
        )
        .expect("insert");
        let (t3, n3) = (Instant::now(), ekf.dim());
        let marginalized = match self.last_clone.replace(clone) {
            Some(old) => {
                ekf.marginalize(old).expect("marginalize");
                true
            }
            None => false,
        };
        let t4 = Instant::now();
        self.layout[0].push(((t2 - t1).as_secs_f64(), n1));
        self.layout[1].push(((t3 - t2).as_secs_f64(), n2));
        if marginalized {
            self.layout[2].push(((t4 - t3).as_secs_f64(), n3));
        }
        t4 - t
    }
}

/// The compressed EKF ([`LocalArea`]): an area of the robot and the m = 20 observed
/// landmarks. A local step is predict + the block update (m = 20) + one landmark
/// inserted from the robot, in the area; every [`Local::CYCLE`] steps the area is
/// reopened from the (unchanged) full filter, untimed, so that it does not grow. A
/// global update is [`Local::CYCLE`] local steps (untimed) and then
/// [`Ekf::apply_local`] (timed); every [`Local::RESET`] global updates the full filter is
/// reset to its starting copy (untimed), so that the map does not grow either.
pub(crate) struct Local<'a> {
    /// The filter to reset to (none: never reset).
    pub(crate) start: Option<&'a Ekf>,
    pub(crate) ekf: Ekf,
    pub(crate) area: vslam_ekf::LocalArea,
    pub(crate) blocks: Vec<BlockId>,
    pub(crate) batch: Observations,
    pub(crate) obs: &'a [RefObs],
    pub(crate) steps: usize,
    pub(crate) globals: usize,
    pub(crate) source: Mat<f64>,
    pub(crate) added: Mat<f64>,
}

impl<'a> Local<'a> {
    pub(crate) const CYCLE: usize = 10;
    pub(crate) const RESET: usize = 8;

    pub(crate) fn new(start: Option<&'a Ekf>, ekf: Ekf, threads: usize, obs: &'a [RefObs]) -> Self {
        let mut ekf = ekf;
        ekf.set_options(vslam_ekf::UpdateOptions {
            threads,
            ..Default::default()
        });
        let mut blocks: Vec<BlockId> = obs
            .iter()
            .filter_map(|o| match o.jacobians[1].0 {
                Block::Id(id) => Some(id),
                Block::Robot => None,
            })
            .collect();
        blocks.sort_unstable();
        blocks.dedup();
        let area = ekf.local_area(&blocks).expect("area");
        Self {
            start,
            ekf,
            area,
            blocks,
            batch: Observations::new(),
            obs,
            steps: 0,
            globals: 0,
            source: Mat::from_fn(D, R, |i, j| if i == j { 1.0 } else { 0.1 }),
            added: Mat::from_fn(D, D, |i, j| if i == j { 0.5 } else { 0.0 }),
        }
    }

    pub(crate) fn reopen(&mut self) {
        self.area = self.ekf.local_area(&self.blocks).expect("area");
        self.steps = 0;
    }

    pub(crate) fn local_step(&mut self, g: &Mat<f64>, q: &Mat<f64>) -> Duration {
        if self.steps == Self::CYCLE {
            self.reopen();
        }
        self.steps += 1;
        let t = Instant::now();
        let mean = self.area.filter().robot_mean().to_vec();
        self.area
            .predict(&mean, g.as_ref(), q.as_ref())
            .expect("predict");
        refill(&mut self.batch, self.obs);
        black_box(self.area.update(&self.batch).expect("update"));
        let mean = [self.steps as f64, -1.0, 0.5];
        self.area
            .insert_landmark(
                &mean,
                &[],
                &[(Block::Robot, self.source.as_ref())],
                self.added.as_ref(),
            )
            .expect("insert");
        t.elapsed()
    }

    pub(crate) fn global_update(&mut self, g: &Mat<f64>, q: &Mat<f64>) -> Duration {
        if let Some(start) = self.start.filter(|_| self.globals == Self::RESET) {
            let threads = self.ekf.options().threads;
            self.ekf.clone_from(start);
            self.ekf.set_options(vslam_ekf::UpdateOptions {
                threads,
                ..Default::default()
            });
            self.globals = 0;
        }
        self.globals += 1;
        self.reopen();
        for _ in 0..Self::CYCLE {
            self.local_step(g, q);
        }
        let t = Instant::now();
        self.ekf.apply_local(&mut self.area).expect("global update");
        t.elapsed()
    }

    /// The rank of the global update's P_BB correction: the area's starting dimension.
    pub(crate) fn rank(&self) -> usize {
        R + D * self.blocks.len()
    }
}

/// The compressed EKF against the full one: [`Local::CYCLE`] local steps (predict, block
/// update, insertion) in an area and on a copy of the full filter, then the global update;
/// the largest relative differences of the mean and of the covariance.
pub(crate) fn compressed_difference(
    start: &Ekf,
    obs: &[RefObs],
    g: &Mat<f64>,
    q: &Mat<f64>,
) -> (f64, f64) {
    let mut full = start.clone();
    let mut local = Local::new(None, start.clone(), 1, obs);
    let mut batch = Observations::new();
    for step in 1..=Local::CYCLE {
        let mean = full.robot_mean().to_vec();
        full.predict(&mean, g.as_ref(), q.as_ref())
            .expect("predict");
        refill(&mut batch, obs);
        full.update(&batch).expect("update");
        let m = [step as f64, -1.0, 0.5];
        full.insert_landmark(
            &m,
            &[],
            &[(Block::Robot, local.source.as_ref())],
            local.added.as_ref(),
        )
        .expect("insert");
        local.local_step(g, q);
    }
    local
        .ekf
        .apply_local(&mut local.area)
        .expect("global update");
    let (a, b) = (local.ekf.covariance().to_mat(), full.covariance().to_mat());
    let (a, b) = (a.as_ref(), b.as_ref());
    let n = full.dim();
    assert_eq!(local.ekf.dim(), n);
    let dx = (0..n)
        .map(|i| (local.ekf.mean()[i] - full.mean()[i]).abs() / (1.0 + full.mean()[i].abs()))
        .fold(0.0, f64::max);
    let mut dp = 0.0f64;
    for j in 0..n {
        for i in 0..n {
            let s = (b[(i, i)] * b[(j, j)]).sqrt();
            dp = dp.max((a[(i, j)] - b[(i, j)]).abs() / s);
        }
    }
    (dx, dp)
}

/// The bound of a global update: one pass over one triangle of P (read and written) and
/// the flops of the rank-n_a0 update of one triangle; the O(n · n_a²) gathers are not
/// counted.
pub(crate) fn bound_global(n: usize, rank: usize, mc: Machine) -> f64 {
    let nf = n as f64;
    (8.0 * nf * nf / mc.bandwidth).max(nf * nf * rank as f64 / mc.flops)
}
