//! This machine's measured limits: memory bandwidth (a STREAM triad) and matmul throughput,
//! on one core and on two (rayon's pool), in the same run as the cases they bound; and the
//! process's memory as Linux reports it (`vm_status`).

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

impl Machine {
    /// One core's limits (`threads` = 1) or two cores' (2).
    pub(crate) fn measure(threads: usize) -> Self {
        Self {
            bandwidth: triad_bandwidth(threads),
            flops: matmul_throughput(1000, threads),
        }
    }

    /// The least time of a predict over a state of dimension n with an r-dimensional
    /// robot: its r contiguous columns read and written (the robot's rows are in the upper
    /// triangle, which the filter does not keep).
    pub(crate) fn predict_bound(self, n: usize, r: usize) -> f64 {
        2.0 * (8 * r * n) as f64 / self.bandwidth
    }

    /// The least time of an update with k stacked rows over a state of dimension n that
    /// gathers `gathered` columns of P: one triangle read and written (8 n² bytes) plus the
    /// gathered columns, or the n²·k flops of one triangle's rank-k update, whichever is
    /// longer.
    pub(crate) fn update_bound(self, n: usize, k: usize, gathered: usize) -> f64 {
        let nf = n as f64;
        let bytes = 8.0 * nf * nf + (8 * n * gathered) as f64;
        (bytes / self.bandwidth).max(nf * nf * k as f64 / self.flops)
    }

    /// The larger of two measurements of each limit.
    pub(crate) fn max(self, other: Self) -> Self {
        Self {
            bandwidth: self.bandwidth.max(other.bandwidth),
            flops: self.flops.max(other.flops),
        }
    }
}

/// The triad on `threads` threads (each on its contiguous share of the three arrays).
pub(crate) fn triad_bandwidth(threads: usize) -> f64 {
    let len = 1 << 25;
    let mut a = vec![0.0f64; len];
    let b = vec![1.0f64; len];
    let c = vec![2.0f64; len];
    let mut best = f64::INFINITY;
    let chunk = len.div_ceil(threads.max(1));
    for rep in 0..6 {
        let s = 3.0 + rep as f64;
        let t = Instant::now();
        std::thread::scope(|scope| {
            for ((a, b), c) in a
                .chunks_mut(chunk)
                .zip(b.chunks(chunk))
                .zip(c.chunks(chunk))
            {
                scope.spawn(move || {
                    for ((x, &y), &z) in a.iter_mut().zip(b).zip(c) {
                        *x = y + s * z;
                    }
                });
            }
        });
        black_box(&mut a);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    24.0 * len as f64 / best
}

/// faer's matmul of two size×size matrices on `threads` threads (`Par::Seq` for 1).
pub(crate) fn matmul_throughput(size: usize, threads: usize) -> f64 {
    let par = if threads > 1 {
        Par::rayon(threads)
    } else {
        Par::Seq
    };
    let a = Mat::<f64>::from_fn(size, size, |i, j| ((i * 31 + j * 17) % 100) as f64 * 1e-2);
    let b = Mat::<f64>::from_fn(size, size, |i, j| ((i * 7 + j * 13) % 100) as f64 * 1e-2);
    let mut c = Mat::<f64>::zeros(size, size);
    let mut best = f64::INFINITY;
    for rep in 0..4 {
        let t = Instant::now();
        faer::linalg::matmul::matmul(c.as_mut(), Accum::Replace, a.as_ref(), b.as_ref(), 1.0, par);
        black_box(&mut c);
        if rep > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    2.0 * (size as f64).powi(3) / best
}

/// A line of `/proc/self/status` (`VmRSS:`, `VmHWM:`, …) in bytes; `None` off Linux.
pub(crate) fn vm_status(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}
