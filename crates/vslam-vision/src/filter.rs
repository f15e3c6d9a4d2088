//! Row filters on `f32` slices with replicated (clamped) borders: the building blocks of
//! the Harris response. Every loop runs along a row over contiguous slices, so the
//! compiler vectorizes the interior; the few border pixels take the clamped path.
//! Symmetric kernels are applied folded, `g₀·s[x] + Σₜ gₜ·(s[x−t] + s[x+t])`, which is
//! also exactly symmetric under mirroring the row.

/// A normalized Gaussian kernel of standard deviation `sigma`, truncated at 3σ: `2r + 1`
/// taps with `r = ceil(3σ)` (at least 1), summing to 1.
pub(crate) fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil().max(1.0) as usize;
    let two_s2 = 2.0 * f64::from(sigma) * f64::from(sigma);
    let taps: Vec<f64> = (0..=2 * r)
        .map(|i| {
            let d = i as f64 - r as f64;
            (-d * d / two_s2).exp()
        })
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.iter().map(|t| (t / sum) as f32).collect()
}

/// Filters one row with the symmetric odd-length kernel `g` (centred), clamping indices
/// at the borders. `src` and `dst` have the same length.
pub(crate) fn filter_row(src: &[f32], dst: &mut [f32], g: &[f32]) {
    let width = src.len();
    if width == 0 {
        return;
    }
    let r = g.len() / 2;
    if width > 2 * r {
        let n = width - 2 * r;
        let out = &mut dst[r..r + n];
        for (o, &c) in out.iter_mut().zip(&src[r..r + n]) {
            *o = g[r] * c;
        }
        for t in 1..=r {
            let gt = g[r + t];
            let (left, right) = (&src[r - t..r - t + n], &src[r + t..r + t + n]);
            for ((o, &a), &b) in out.iter_mut().zip(left).zip(right) {
                *o += gt * (a + b);
            }
        }
        for x in (0..r).chain(width - r..width) {
            dst[x] = clamped(src, x, g);
        }
    } else {
        for (x, d) in dst.iter_mut().enumerate() {
            *d = clamped(src, x, g);
        }
    }
}

/// One output of the folded correlation at `x`, with clamped indices (exactly the same
/// arithmetic as the vectorized interior).
fn clamped(row: &[f32], x: usize, g: &[f32]) -> f32 {
    let r = g.len() / 2;
    let last = row.len() - 1;
    let mut s = g[r] * row[x];
    for t in 1..=r {
        let a = row[x.saturating_sub(t)];
        let b = row[(x + t).min(last)];
        s += g[r + t] * (a + b);
    }
    s
}

/// `out[x] = (row[x+1] − row[x−1]) / 8`, indices clamped.
pub(crate) fn central_difference(row: &[f32], out: &mut [f32]) {
    let w = row.len();
    if w < 2 {
        out.fill(0.0);
        return;
    }
    out[0] = (row[1] - row[0]) * 0.125;
    out[w - 1] = (row[w - 1] - row[w - 2]) * 0.125;
    for ((o, &a), &b) in out[1..w - 1].iter_mut().zip(&row[..w - 2]).zip(&row[2..]) {
        *o = (b - a) * 0.125;
    }
}

/// `out[x] = (row[x−1] + 2·row[x] + row[x+1]) / 8`, indices clamped.
pub(crate) fn smooth_121(row: &[f32], out: &mut [f32]) {
    let w = row.len();
    if w < 2 {
        out.iter_mut().zip(row).for_each(|(o, &v)| *o = 0.5 * v);
        return;
    }
    out[0] = (row[0] + 2.0 * row[0] + row[1]) * 0.125;
    out[w - 1] = (row[w - 2] + 2.0 * row[w - 1] + row[w - 1]) * 0.125;
    for (((o, &a), &c), &b) in out[1..w - 1]
        .iter_mut()
        .zip(&row[..w - 2])
        .zip(&row[1..w - 1])
        .zip(&row[2..])
    {
        *o = (a + 2.0 * c + b) * 0.125;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_is_normalized_symmetric_and_three_sigma_wide() {
        let g = gaussian_kernel(1.0);
        assert_eq!(g.len(), 7);
        assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        for i in 0..3 {
            assert_eq!(g[i], g[6 - i]);
        }
        assert_eq!(gaussian_kernel(0.1).len(), 3);
    }

    #[test]
    fn the_row_filters_agree_with_direct_clamped_sums() {
        let src: Vec<f32> = (0..9).map(|i| ((i * 37) % 11) as f32).collect();
        let at = |x: i64| src[x.clamp(0, 8) as usize];
        let g = [0.25, 0.5, 0.25];
        let (mut f, mut d, mut s) = (vec![0.0; 9], vec![0.0; 9], vec![0.0; 9]);
        filter_row(&src, &mut f, &g);
        central_difference(&src, &mut d);
        smooth_121(&src, &mut s);
        for x in 0..9i64 {
            let want = 0.25 * at(x - 1) + 0.5 * at(x) + 0.25 * at(x + 1);
            assert!((f[x as usize] - want).abs() < 1e-6);
            assert!((s[x as usize] - want / 2.0).abs() < 1e-6);
            assert!((d[x as usize] - (at(x + 1) - at(x - 1)) / 8.0).abs() < 1e-6);
        }
        // Rows narrower than the kernel take the clamped path everywhere.
        let mut narrow = vec![0.0; 2];
        filter_row(&[1.0, 3.0], &mut narrow, &gaussian_kernel(2.0));
        assert!(narrow.iter().all(|v| (1.0..=3.0).contains(v)));
    }
}
