//! The renderer's landmark marks: one planar disc per landmark, centred exactly on its
//! 3-D point, whose pattern makes that point the mark's one strong corner.
//!
//! The pattern in the mark's own rotated axes (a, b) (metres in its plane) is
//!
//! ```text
//! δ = A · w(r) · (c0 + c3·sa·sb + blobs(a, b) + ring(r)),   w(r) = (1 − r²)²
//! ```
//!
//! with r = |(a, b)| / R and sa, sb the anti-aliased signs of a and b (a box filter
//! 1/supersample pixel wide across each edge, from the exact per-pixel derivatives of
//! (a, b) w.r.t. (u, v)). `c3·sa·sb` is a 2 × 2 checker: an X-junction, a saddle, at the
//! landmark's point; c0 (the two diagonal pairs of squares differ in level) lightens or
//! darkens the whole disc. The window w and its slope vanish at r = 1, so the mark fades
//! into what is behind it and its rim makes no corner. **Every term is point-symmetric about
//! the centre** (δ(−a, −b) = δ(a, b)): the image is locally symmetric about the
//! landmark's projection, so a symmetric corner detector's sub-pixel position is unbiased
//! (quadrants of four different levels, or a single off-centre blob, would pull a Harris
//! peak off the junction). Each mark has its own appearance, drawn from the seed and its
//! landmark id only: the checker's rotation in [0°, 90°) and its polarity, the amplitude
//! A, the two diagonal levels, a pair of soft compact bumps at ±p and a soft ring
//! (low-frequency, low-contrast structure that makes the patches of neighbouring marks
//! differ without making corners).
//!
//! Near the junction, where a corner's patch is taken, a mark is its checker: its rotation
//! and polarity are what tell neighbours apart. A checker turned by 90° is its own negative,
//! so the two are one angle ψ in [0°, 180°) (rotation ψ mod 90°, polarity by the half),
//! spread over the ids like a golden-angle sequence: ψ = 180°·frac(u + id·(√5 − 1)/2)
//! ± 2° of jitter, u drawn from the seed. Consecutive ids (neighbours along a generated
//! room's wall, and across its corners) differ by at least 64°, ids up to 7 apart by at
//! least 12°.

use nalgebra::{Vector2, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use vslam_map::World;

use crate::SimError;
use crate::render::{Frame, Renderer, View, appearance_rng, in_front};
use crate::render_room::Room;

/// r² below which a mark hides what is behind it (where its window w(r) ≥ ½).
pub(crate) const OPAQUE_R2: f64 = 1.0 - std::f64::consts::FRAC_1_SQRT_2;

/// A landmark's mark, in the world frame, with its appearance.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Mark {
    /// The landmark's id.
    pub id: u64,
    /// The landmark's point: the mark's centre and X-junction.
    pub centre: Vector3<f64>,
    /// Unit normal (towards the side it is seen from; either side when double-sided).
    pub normal: Vector3<f64>,
    /// Unit in-plane axis of a (the checker's rotated axis).
    pub e1: Vector3<f64>,
    /// Unit in-plane axis of b.
    pub e2: Vector3<f64>,
    /// Seen from both sides (a mark not on a wall).
    pub double_sided: bool,
    /// The disc lies in the room's closed box (so from inside the room no surface hides
    /// it); set by the renderer.
    pub contained: bool,
    /// `None`: the mark lies on its wall and adds to the wall's shading; `Some(level)`: it
    /// floats, and its own base level is blended over what is behind it.
    pub base: Option<f32>,
    /// Amplitude A \[gray levels\].
    pub amplitude: f32,
    /// c0 and c3 in units of A.
    pub coeffs: [f32; 2],
    /// Blob centre (a, b) \[m\] (and its mirror −(a, b)), 1/radius² \[1/m²\] of its
    /// compact bump, amplitude in units of A.
    pub blob: (f64, f64, f64, f32),
    /// Ring radius and 1/half-width² (in units of R) of its compact bump, amplitude in
    /// units of A.
    pub ring: (f64, f64, f32),
}

impl Mark {
    /// A mark with normal `normal` (unit, horizontal) whose checker angle is
    /// ψ = 180°·`turn` (`turn` in [0, 1)) and whose other traits come from `rng` (the
    /// generator of this landmark id).
    pub(crate) fn new(
        id: u64,
        centre: Vector3<f64>,
        normal: Vector3<f64>,
        base: Option<f32>,
        radius: f64,
        turn: f64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        // In-plane horizontal axis and the vertical: (h, z, n) right-handed.
        let up = Vector3::z();
        let h = up.cross(&normal);
        let h = if h.norm() > 1e-9 {
            h.normalize()
        } else {
            Vector3::x()
        };
        let v = normal.cross(&h);
        let half_turns = 2.0 * turn.rem_euclid(1.0);
        let phi = std::f64::consts::FRAC_PI_2 * half_turns.fract();
        let (s, c) = phi.sin_cos();
        let e1 = h * c + v * s;
        let e2 = v * c - h * s;
        let sign = |rng: &mut ChaCha8Rng| if rng.random::<bool>() { 1.0f32 } else { -1.0 };
        let polarity = if half_turns < 1.0 { 1.0 } else { -1.0 };
        let amplitude = rng.random_range(55.0f32..85.0);
        // Levels of the squares (+, +) and (−, −), and of (+, −) and (−, +): opposite signs.
        let (m1, m2) = (
            rng.random_range(0.45f32..1.0),
            rng.random_range(0.45f32..1.0),
        );
        let coeffs = [0.5 * polarity * (m1 - m2), 0.5 * polarity * (m1 + m2)];
        let rho = rng.random_range(0.4..0.65) * radius;
        let psi = rng.random_range(0.0..std::f64::consts::TAU);
        let blob_radius = 0.4 * radius;
        let blob_amp = rng.random_range(0.12f32..0.22) * sign(rng);
        let blob = (
            rho * psi.cos(),
            rho * psi.sin(),
            1.0 / (blob_radius * blob_radius),
            blob_amp,
        );
        let ring_halfwidth: f64 = 0.25;
        let ring = (
            rng.random_range(0.5..0.75),
            1.0 / (ring_halfwidth * ring_halfwidth),
            rng.random_range(0.08f32..0.16) * sign(rng),
        );
        Self {
            id,
            centre,
            normal,
            e1,
            e2,
            double_sided: base.is_some(),
            contained: false,
            base,
            amplitude,
            coeffs,
            blob,
            ring,
        }
    }
}

/// Where a ray meets a mark's plane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    /// Ray parameter (the camera depth, rays having unit camera z).
    pub t: f64,
    /// In-plane coordinates \[m\].
    pub a: f64,
    /// In-plane coordinates \[m\].
    pub b: f64,
    /// (a² + b²)/R².
    pub r2: f64,
    /// 1/(n·d), e1·d, e2·d.
    inv_nd: f64,
    ad: f64,
    bd: f64,
}

/// A mark as seen in one frame: its geometry relative to the camera centre.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MarkView {
    /// Index of the mark (its landmark's position in the world).
    pub index: u32,
    /// Centre − camera centre.
    pub rel: Vector3<f64>,
    /// n·rel, e1·rel, e2·rel, 1/|n·rel|.
    n_rel: f64,
    e1_rel: f64,
    e2_rel: f64,
    inv_abs_n_rel: f64,
    /// n, e1, e2 dotted with ∂d/∂u.
    du: [f64; 3],
    /// n, e1, e2 dotted with ∂d/∂v.
    dv: [f64; 3],
    /// 1/R².
    inv_r2: f64,
    /// Whether the room's surface may hide part of the mark (else the depth test is
    /// skipped: it would pass).
    pub occludable: bool,
    /// Pixel box (i0, j0, i1, j1), inclusive, inside the image.
    pub bbox: [u32; 4],
    /// Camera depth of the centre (drawing order: far to near).
    pub depth: f64,
}

impl MarkView {
    /// The view of `mark` (radius `radius`) from camera centre `c` with pixel derivatives
    /// of the ray `du`, `dv` (world frame); the box is filled in by the caller.
    pub(crate) fn new(
        index: u32,
        mark: &Mark,
        radius: f64,
        c: &Vector3<f64>,
        du: &Vector3<f64>,
        dv: &Vector3<f64>,
    ) -> Self {
        let rel = mark.centre - c;
        let dots = |d: &Vector3<f64>| [mark.normal.dot(d), mark.e1.dot(d), mark.e2.dot(d)];
        let n_rel = mark.normal.dot(&rel);
        Self {
            index,
            rel,
            n_rel,
            e1_rel: mark.e1.dot(&rel),
            e2_rel: mark.e2.dot(&rel),
            inv_abs_n_rel: 1.0 / n_rel.abs(),
            du: dots(du),
            dv: dots(dv),
            inv_r2: 1.0 / (radius * radius),
            occludable: true,
            bbox: [0; 4],
            depth: 0.0,
        }
    }

    /// The ray d (unnormalized, unit camera z) meets the mark's disc in front of the
    /// camera (t ≥ `near`) on a side the mark is seen from: `None` otherwise.
    #[inline]
    pub(crate) fn intersect(&self, mark: &Mark, d: &Vector3<f64>, near: f64) -> Option<Hit> {
        let nd = mark.normal.dot(d);
        if !(nd.abs() > 1e-12) || (!mark.double_sided && nd >= 0.0) {
            return None;
        }
        let inv_nd = 1.0 / nd;
        let t = self.n_rel * inv_nd;
        if !(t >= near) || !t.is_finite() {
            return None;
        }
        let ad = mark.e1.dot(d);
        let bd = mark.e2.dot(d);
        let (a, b) = (t * ad - self.e1_rel, t * bd - self.e2_rel);
        let r2 = (a * a + b * b) * self.inv_r2;
        (r2 < 1.0).then_some(Hit {
            t,
            a,
            b,
            r2,
            inv_nd,
            ad,
            bd,
        })
    }

    /// The mark's contribution at a hit, in gray levels, given the intensity behind it
    /// (`behind`) and the number of sub-pixel rays per axis `ss` (the anti-aliasing box is
    /// 1/ss pixel wide).
    #[inline]
    pub(crate) fn shade(&self, mark: &Mark, hit: &Hit, ss: f32, behind: f32) -> f32 {
        let r2 = hit.r2 as f32;
        let w = (1.0 - r2) * (1.0 - r2);
        // Exact pixel derivatives of a and b: ∂(t d)/∂u = t (∂d/∂u − d (n·∂d/∂u)/(n·d)),
        // and 1/|t| = |n·d|/|n·rel|.
        let (k_u, k_v) = (self.du[0] * hit.inv_nd, self.dv[0] * hit.inv_nd);
        let (ga_u, ga_v) = (self.du[1] - hit.ad * k_u, self.dv[1] - hit.ad * k_v);
        let (gb_u, gb_v) = (self.du[2] - hit.bd * k_u, self.dv[2] - hit.bd * k_v);
        let inv_t = (self.inv_abs_n_rel / hit.inv_nd.abs()) as f32;
        let scale = 2.0 * ss * inv_t;
        let sa = smooth_sign(hit.a as f32 * scale, (ga_u * ga_u + ga_v * ga_v) as f32);
        let sb = smooth_sign(hit.b as f32 * scale, (gb_u * gb_u + gb_v * gb_v) as f32);
        let [c0, c3] = mark.coeffs;
        let (ba, bb, bk, bamp) = mark.blob;
        let (da, db) = ((hit.a - ba) as f32, (hit.b - bb) as f32);
        let (ea, eb) = ((hit.a + ba) as f32, (hit.b + bb) as f32);
        let bk = bk as f32;
        let blobs = bump((da * da + db * db) * bk) + bump((ea * ea + eb * eb) * bk);
        let (ring_r, ring_k, ring_amp) = mark.ring;
        let dr = r2.sqrt() - ring_r as f32;
        let ring = bump(dr * dr * ring_k as f32);
        let pattern = c0 + c3 * sa * sb + bamp * blobs + ring_amp * ring;
        match mark.base {
            None => w * mark.amplitude * pattern,
            Some(base) => w * (base + mark.amplitude * pattern - behind),
        }
    }
}

/// A smooth compact bump of s = (distance / its radius)²: (1 − s)⁴ for s < 1, else 0.
#[inline]
fn bump(s: f32) -> f32 {
    if s < 1.0 {
        let q = 1.0 - s;
        let q2 = q * q;
        q2 * q2
    } else {
        0.0
    }
}

/// The sign of x box-filtered over 1/ss pixel across its zero line, given
/// `x_scaled` = 2·ss·x/|t| and `g2` = |∇(x)/t|² (x per pixel, over t, squared).
#[inline]
fn smooth_sign(x_scaled: f32, g2: f32) -> f32 {
    (x_scaled / g2.max(1e-30).sqrt()).clamp(-1.0, 1.0)
}

/// The marks of a world's landmarks (in world order), in `room` if it has one, of radius
/// `radius`, their appearance from `seed` and their ids.
///
/// # Errors
/// [`SimError::InvalidWorld`] for a non-finite landmark.
pub(crate) fn build_marks(
    world: &World,
    room: Option<&Room>,
    radius: f64,
    seed: u64,
) -> Result<Vec<Mark>, SimError> {
    // The golden-angle spread of the checkers' angles (see the module documentation).
    let golden = (5f64.sqrt() - 1.0) / 2.0;
    let start = appearance_rng(seed, (1 << 63) + 1024).random_range(0.0..1.0);
    world
        .landmarks
        .iter()
        .map(|l| {
            if !l.position.iter().all(|v| v.is_finite()) {
                return Err(SimError::InvalidWorld {
                    reason: format!("landmark {} has a non-finite position", l.id),
                });
            }
            let mut rng = appearance_rng(seed, (l.id & ((1 << 59) - 1)) << 4);
            let (normal, on_wall) = match room {
                Some(room) => nearest_wall(room, &l.position),
                None => {
                    let psi = rng.random_range(0.0..std::f64::consts::TAU);
                    (Vector3::new(psi.cos(), psi.sin(), 0.0), false)
                }
            };
            let base = (!on_wall).then(|| rng.random_range(120.0f32..170.0));
            let jitter = rng.random_range(-1.0..1.0) / 90.0;
            let turn = (start + (l.id as f64 * golden).fract() + jitter).rem_euclid(1.0);
            let mut mark = Mark::new(l.id, l.position, normal, base, radius, turn, &mut rng);
            // The disc within the closed box: ±R along every axis but its wall's.
            mark.contained = room.is_some_and(|room| {
                let (p, r) = (&l.position, radius);
                (0..3).all(|a| {
                    let on_wall_axis = on_wall && mark.normal[a] != 0.0;
                    on_wall_axis || (room.lo[a] <= p[a] - r && p[a] + r <= room.hi[a])
                })
            });
            Ok(mark)
        })
        .collect()
}

/// The inward normal of the wall nearest to `p`, and whether `p` lies exactly on it (as a
/// generated room's landmarks do).
fn nearest_wall(room: &Room, p: &Vector3<f64>) -> (Vector3<f64>, bool) {
    let walls = [
        ((p.x - room.lo[0]).abs(), Vector3::x()),
        ((room.hi[0] - p.x).abs(), -Vector3::x()),
        ((p.y - room.lo[1]).abs(), Vector3::y()),
        ((room.hi[1] - p.y).abs(), -Vector3::y()),
    ];
    let (distance, normal) = walls
        .into_iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::INFINITY, Vector3::x()));
    (normal, distance == 0.0)
}

impl Renderer {
    /// The marks that may be seen, far to near, with their pixel boxes.
    pub(crate) fn visible_marks(&self, view: &View, w: u32, h: u32) -> Vec<MarkView> {
        let near = self.camera.min_depth;
        let k = &self.camera.intrinsics;
        let radius = self.options.mark_radius_m / (std::f64::consts::PI / 16.0).cos();
        let inside = self
            .surfaces
            .room
            .as_ref()
            .map(|room| (0..3).all(|a| room.lo[a] < view.c[a] && view.c[a] < room.hi[a]));
        let mut out = Vec::new();
        for (index, mark) in self.marks.iter().enumerate() {
            let Ok(index) = u32::try_from(index) else {
                break;
            };
            let mut mv = MarkView::new(
                index,
                mark,
                self.options.mark_radius_m,
                &view.c,
                &view.du,
                &view.dv,
            );
            if let Some(max) = self.options.max_range
                && mv.rel.norm() > max
            {
                continue;
            }
            // From inside a convex room nothing hides a point of the closed box.
            mv.occludable = match inside {
                None => false,
                Some(inside) => !(inside && mark.contained),
            };
            // The box of the 16-gon circumscribing the disc, clipped to the near plane.
            let corners: [Vector3<f64>; 16] = std::array::from_fn(|n| {
                let (s, c) = (std::f64::consts::TAU * n as f64 / 16.0).sin_cos();
                let q = mv.rel + (mark.e1 * c + mark.e2 * s) * radius;
                Vector3::new(view.rx.dot(&q), view.ry.dot(&q), view.rz.dot(&q))
            });
            let (mut lo, mut hi) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
            let mut add = |p: &Vector3<f64>| {
                let z = p.z.max(near);
                let px = Vector2::new(k.alpha_u * p.x / z + k.u0, k.alpha_v * p.y / z + k.v0);
                lo = lo.inf(&px);
                hi = hi.sup(&px);
            };
            for (n, p) in corners.iter().enumerate() {
                let q = &corners[(n + 1) % 16];
                if p.z >= near {
                    add(p);
                }
                if (p.z >= near) != (q.z >= near) {
                    let s = (near - p.z) / (q.z - p.z);
                    add(&(p + (q - p) * s));
                }
            }
            let (wf, hf) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
            if !(hi.x >= -1.0 && hi.y >= -1.0 && lo.x <= wf + 1.0 && lo.y <= hf + 1.0) {
                continue;
            }
            let bbox = [
                (lo.x - 1.0).floor().clamp(0.0, wf),
                (lo.y - 1.0).floor().clamp(0.0, hf),
                (hi.x + 1.0).ceil().clamp(0.0, wf),
                (hi.y + 1.0).ceil().clamp(0.0, hf),
            ];
            mv.bbox = bbox.map(|x| x as u32);
            mv.depth = view.rz.dot(&mv.rel);
            out.push(mv);
        }
        out.sort_by(|a, b| b.depth.total_cmp(&a.depth));
        out
    }

    /// Splats every visible mark over the surfaces.
    pub(crate) fn draw_marks(&self, frame: &mut Frame, view: &View) {
        let (w, h) = (frame.image.width(), frame.image.height());
        let ss = frame.sub.per_axis;
        let norm = 1.0 / (ss * ss) as f32;
        for mv in self.visible_marks(view, w, h) {
            let Some(mark) = self.marks.get(mv.index as usize) else {
                continue;
            };
            let [i0, j0, i1, j1] = mv.bbox;
            for j in j0 as usize..=j1 as usize {
                for i in i0 as usize..=i1 as usize {
                    let pix = j * w as usize + i;
                    let behind = frame.radiance[pix];
                    let centre = frame.centre.rows[j] + frame.centre.cols[i];
                    let mut acc = 0.0;
                    let seen = if ss == 1 {
                        self.mark_ray(mark, &mv, view, &centre, behind, &mut acc)
                    } else {
                        for row in &frame.sub.rows[j * ss..(j + 1) * ss] {
                            for col in &frame.sub.cols[i * ss..(i + 1) * ss] {
                                self.mark_ray(mark, &mv, view, &(row + col), behind, &mut acc);
                            }
                        }
                        self.mark_hit(mark, &mv, view, &centre)
                    };
                    frame.radiance[pix] = behind + acc * norm;
                    // Which mark the pixel centre sees.
                    if let Some(hit) = seen
                        && hit.r2 < OPAQUE_R2
                        && (hit.t as f32) < frame.mark_depth[pix]
                    {
                        frame.mark_depth[pix] = hit.t as f32;
                        frame.marks[pix] = mv.index;
                    }
                }
            }
        }
    }

    /// Where ray `d` meets the disc of a mark, not behind the room's surface.
    #[inline]
    fn mark_hit(&self, mark: &Mark, mv: &MarkView, view: &View, d: &Vector3<f64>) -> Option<Hit> {
        let hit = mv.intersect(mark, d, self.camera.min_depth)?;
        (!mv.occludable || in_front(hit.t, self.surfaces.exit_t(&view.c, d))).then_some(hit)
    }

    /// Adds the mark's shading along ray `d` to `acc`; returns its hit as
    /// [`Renderer::mark_hit`] does.
    #[inline]
    fn mark_ray(
        &self,
        mark: &Mark,
        mv: &MarkView,
        view: &View,
        d: &Vector3<f64>,
        behind: f32,
        acc: &mut f32,
    ) -> Option<Hit> {
        let hit = self.mark_hit(mark, mv, view, d)?;
        *acc += mv.shade(mark, &hit, self.options.supersample as f32, behind);
        Some(hit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_checker_dominates_and_the_axes_are_right_handed() {
        for seed in 0..200 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let turn = seed as f64 / 200.0;
            let m = Mark::new(
                0,
                Vector3::zeros(),
                Vector3::x(),
                None,
                0.12,
                turn,
                &mut rng,
            );
            let [c0, c3] = m.coeffs;
            assert!(c3.abs() >= 0.45 && c0.abs() <= 0.28, "{:?}", m.coeffs);
            assert_eq!(c3 > 0.0, turn < 0.5);
            assert!((m.e1.dot(&m.e2)).abs() < 1e-12 && (m.e1.dot(&m.normal)).abs() < 1e-12);
            assert!((m.e1.cross(&m.e2) - m.normal).norm() < 1e-12);
        }
    }
}
