//! This machine's measured limits: memory bandwidth (a STREAM triad) and one core's matmul
//! throughput, in the same run as the cases they bound.

use std::hint::black_box;
use std::time::Instant;

use faer::{Accum, Mat, Par};

/// This machine's measured limits.
#[derive(Clone, Copy)]
pub(crate) struct Machine {
    /// Bytes per second (STREAM triad).
    pub(crate) bandwidth: f64,
    /// Flops per second (faer matmul, one core).
    pub(crate) flops: f64,
}

pub(crate) fn triad_bandwidth() -> f64 {
    let len = 1 << 25;
    let mut a = vec![0.0f64; len];
    let b = vec![1.0f64; len];
    let c = vec![2.0f64; len];
    let mut best = f64::INFINITY;
    for rep in 0..6 {
        let s = 3.0 + rep as f64;
        let t = Instant::now();
        for ((x, &y), &z) in a.iter_mut().zip(&b).zip(&c) {
            *x = y + s * z;
        }
        black_box(&mut a);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    24.0 * len as f64 / best
}

pub(crate) fn matmul_throughput(size: usize) -> f64 {
    let a = Mat::<f64>::from_fn(size, size, |i, j| ((i * 31 + j * 17) % 100) as f64 * 1e-2);
    let b = Mat::<f64>::from_fn(size, size, |i, j| ((i * 7 + j * 13) % 100) as f64 * 1e-2);
    let mut c = Mat::<f64>::zeros(size, size);
    let mut best = f64::INFINITY;
    for rep in 0..4 {
        let t = Instant::now();
        faer::linalg::matmul::matmul(
            c.as_mut(),
            Accum::Replace,
            a.as_ref(),
            b.as_ref(),
            1.0,
            Par::Seq,
        );
        black_box(&mut c);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    2.0 * (size as f64).powi(3) / best
}
