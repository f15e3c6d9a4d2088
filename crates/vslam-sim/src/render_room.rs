//! The renderer's room: the six surfaces of the axis-aligned box (walls, floor z = 0,
//! ceiling z = height) found by each ray's analytic exit distance, their smooth
//! low-contrast textures (four sinusoids each, by table) blended across the room's edges,
//! the sky/ground gradient of a ray that sees no surface, and the grid on which this smooth
//! shading is evaluated and from which it is interpolated (see `render.rs`).

use nalgebra::Vector3;
use rand::RngExt;
use vslam_sensors::Intrinsics;

use crate::SimError;
use crate::render::{View, appearance_rng};

/// Spacing of the nodes at which the room's smooth shading is evaluated \[px\].
const GRID_STEP: u32 = 4;
/// Entries of the sine table over one turn (a power of two).
const SIN_N: usize = 1024;
/// Width of the blend across the room's edges \[m\] (at most a quarter of the room).
const EDGE_BLEND_M: f64 = 0.25;
/// Base intensities of the surfaces: walls x = x_min, x = x_max, y = y_min, y = y_max, the
/// floor and the ceiling.
const SURFACE_BASE: [f32; 6] = [150.0, 156.0, 146.0, 153.0, 138.0, 162.0];

/// What the rays see beyond the marks: the room, if the world has one, or the sky.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Surfaces {
    /// The room.
    pub room: Option<Room>,
    sin: SinTable,
}

impl Surfaces {
    /// The surfaces of a world with this room outline (if any) and height.
    ///
    /// # Errors
    /// [`SimError::InvalidWorld`] for an empty or non-finite outline or a room without its
    /// height, [`SimError::OutOfRange`] (`room_height`) for a height not finite and > 0.
    pub(crate) fn new(
        outline: Option<[f64; 4]>,
        height: Option<f64>,
        seed: u64,
    ) -> Result<Self, SimError> {
        Ok(Self {
            room: outline.map(|o| Room::new(o, height, seed)).transpose()?,
            sin: SinTable::new(),
        })
    }

    /// The room (or the sky) at every pixel of `radiance` (row-major, the grid's size):
    /// evaluated at the grid's nodes, interpolated bilinearly in between (the shading has
    /// no detail finer than the grid).
    pub(crate) fn draw(&self, grid: &mut Grid, radiance: &mut [f32], view: &View, k: &Intrinsics) {
        let w = grid.xs.last().map_or(0, |&x| x as usize + 1);
        if w == 0 {
            return;
        }
        let nx = grid.xs.len();
        for (r, &y) in grid.ys.iter().enumerate() {
            let row = view.rz + view.dv * (f64::from(y) - k.v0);
            for (c, &x) in grid.xs.iter().enumerate() {
                let d = row + view.du * (f64::from(x) - k.u0);
                grid.values[r * nx + c] = self.at(&view.c, &d);
            }
        }
        let Grid {
            values,
            row,
            xs,
            row_map,
            ..
        } = grid;
        for (out_row, &(r, fy)) in radiance.chunks_exact_mut(w).zip(row_map.iter()) {
            let r = r as usize;
            let top = &values[r * nx..(r + 1) * nx];
            let bottom = values.get((r + 1) * nx..(r + 2) * nx).unwrap_or(top);
            for ((out, &a), &b) in row.iter_mut().zip(top).zip(bottom) {
                *out = a + fy * (b - a);
            }
            // Linear between consecutive nodes (the last pixel is a node).
            for (c, pair) in xs.windows(2).enumerate() {
                let (x0, x1) = (pair[0] as usize, pair[1] as usize);
                let (a, b) = (row[c], row[c + 1]);
                let step = (b - a) / (x1 - x0) as f32;
                if let Some(span) = out_row.get_mut(x0..x1) {
                    for (k, out) in span.iter_mut().enumerate() {
                        *out = a + step * k as f32;
                    }
                }
            }
            if let (Some(out), Some(&v)) = (out_row.last_mut(), row.last()) {
                *out = v;
            }
        }
    }

    /// The shading of the surface ray `d` from `c` sees (the sky when none).
    #[inline]
    pub(crate) fn at(&self, c: &Vector3<f64>, d: &Vector3<f64>) -> f32 {
        match &self.room {
            Some(room) => match room.exit(c, d) {
                Some((t, s)) => room.shade(s, &room.point(c, d, t, s), &self.sin),
                None => sky(d),
            },
            None => sky(d),
        }
    }

    /// The exit distance of a ray from the room (∞ without one).
    #[inline]
    pub(crate) fn exit_t(&self, c: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
        self.room
            .as_ref()
            .map_or(f64::INFINITY, |room| room.exit_t(c, d))
    }
}

/// One of the room's six surfaces: base level and four sinusoids (turns/m along its two
/// coordinates, phase in turns, amplitude in gray levels).
#[derive(Debug, Clone, Copy, PartialEq)]
struct SurfaceTexture {
    base: f32,
    waves: [(f64, f64, f64, f32); 4],
}

/// The room box: floor z = 0, ceiling z = height.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Room {
    /// Lower corner (x_min, y_min, 0).
    pub lo: [f64; 3],
    /// Upper corner (x_max, y_max, height).
    pub hi: [f64; 3],
    blend: f64,
    textures: [SurfaceTexture; 6],
}

impl Room {
    /// Where the ray c + t d (t > 0) leaves the box's inside: (t, surface), surfaces
    /// numbered 2·axis + (1 at the upper bound). `None` if it sees no inside surface.
    #[inline]
    pub(crate) fn exit(&self, c: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, usize)> {
        let mut t_near = f64::NEG_INFINITY;
        let mut t_far = f64::INFINITY;
        let mut surface = 0;
        for axis in 0..3 {
            let (lo, hi, da) = (self.lo[axis] - c[axis], self.hi[axis] - c[axis], d[axis]);
            let (near, far, side) = if da > 0.0 {
                (lo / da, hi / da, 1)
            } else if da < 0.0 {
                (hi / da, lo / da, 0)
            } else if lo <= 0.0 && hi >= 0.0 {
                continue;
            } else {
                return None;
            };
            if near > t_near {
                t_near = near;
            }
            if far < t_far {
                t_far = far;
                surface = 2 * axis + side;
            }
        }
        (t_far > 0.0 && t_far >= t_near && t_far.is_finite()).then_some((t_far, surface))
    }

    /// The exit distance, ∞ when the ray sees no inside surface.
    #[inline]
    fn exit_t(&self, c: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
        self.exit(c, d).map_or(f64::INFINITY, |(t, _)| t)
    }

    /// The point c + t d on `surface`, its coordinate set exactly to the surface's.
    pub(crate) fn point(
        &self,
        c: &Vector3<f64>,
        d: &Vector3<f64>,
        t: f64,
        surface: usize,
    ) -> Vector3<f64> {
        let mut p = c + d * t;
        let axis = surface / 2;
        p[axis] = if surface % 2 == 1 {
            self.hi[axis]
        } else {
            self.lo[axis]
        };
        p
    }

    /// The texture of `surface` at a point (in its own coordinates).
    #[inline]
    fn texture(&self, surface: usize, p: &Vector3<f64>, sin: &SinTable) -> f32 {
        let (x, y) = match surface / 2 {
            0 => (p.y, p.z),
            1 => (p.x, p.z),
            _ => (p.x, p.y),
        };
        let tex = &self.textures[surface];
        let mut value = tex.base;
        for &(fx, fy, phase, amp) in &tex.waves {
            value += amp * sin.turns(fx * x + fy * y + phase);
        }
        value
    }

    /// The shading of a point on `surface`, blended with the neighbouring surface near
    /// an edge.
    #[inline]
    fn shade(&self, surface: usize, p: &Vector3<f64>, sin: &SinTable) -> f32 {
        let own = self.texture(surface, p, sin);
        let axis = surface / 2;
        let mut edge = f64::INFINITY;
        let mut neighbour = surface;
        for other in [(axis + 1) % 3, (axis + 2) % 3] {
            let (to_lo, to_hi) = (p[other] - self.lo[other], self.hi[other] - p[other]);
            if to_lo < edge {
                edge = to_lo;
                neighbour = 2 * other;
            }
            if to_hi < edge {
                edge = to_hi;
                neighbour = 2 * other + 1;
            }
        }
        if !(edge < self.blend) {
            return own;
        }
        let x = (edge / self.blend).max(0.0);
        let weight = (0.5 * (1.0 - x * x * (3.0 - 2.0 * x))) as f32;
        own + weight * (self.texture(neighbour, p, sin) - own)
    }
}

/// sin(2π x) by table (linear interpolation over 1024 entries per turn).
#[derive(Debug, Clone, PartialEq)]
struct SinTable(Box<[f32; SIN_N + 1]>);

impl SinTable {
    fn new() -> Self {
        let mut t = Box::new([0.0f32; SIN_N + 1]);
        for (k, v) in t.iter_mut().enumerate() {
            *v = (std::f64::consts::TAU * k as f64 / SIN_N as f64).sin() as f32;
        }
        Self(t)
    }

    /// sin(2π x); exact to the table's interpolation for |x| < 2²³ turns (beyond, a
    /// smooth value in \[−1, 1\] all the same).
    #[inline]
    fn turns(&self, x: f64) -> f32 {
        // Shifted positive by a whole number of turns, truncation is the floor.
        let xn = (x + 8_388_608.0) * SIN_N as f64;
        let i = xn as i64;
        let f = ((xn - i as f64) as f32).clamp(0.0, 1.0);
        let k = (i & (SIN_N as i64 - 1)) as usize;
        let (a, b) = (self.0[k], self.0[k + 1]);
        a + f * (b - a)
    }
}

impl Room {
    /// The box of a room outline \[x_min, y_min, x_max, y_max\] and ceiling height, its
    /// surfaces' textures drawn from `seed`.
    fn new(outline: [f64; 4], height: Option<f64>, seed: u64) -> Result<Room, SimError> {
        let [x0, y0, x1, y1] = outline;
        if !(outline.iter().all(|v| v.is_finite()) && x0 < x1 && y0 < y1) {
            return Err(SimError::InvalidWorld {
                reason: format!("the room outline {outline:?} is empty or not finite"),
            });
        }
        let Some(h) = height else {
            return Err(SimError::InvalidWorld {
                reason: "the room needs its height to be drawn".into(),
            });
        };
        if !(h > 0.0 && h.is_finite()) {
            return Err(SimError::out_of_range(
                "room_height",
                h,
                "must be finite and > 0",
            ));
        }
        let textures = std::array::from_fn(|s| {
            let mut rng = appearance_rng(seed, (1 << 63) + 16 * s as u64);
            SurfaceTexture {
                base: SURFACE_BASE[s],
                waves: std::array::from_fn(|_| {
                    let wavelength = rng.random_range(0.35..1.5);
                    let dir = rng.random_range(0.0..std::f64::consts::TAU);
                    (
                        dir.cos() / wavelength,
                        dir.sin() / wavelength,
                        rng.random_range(0.0..1.0),
                        rng.random_range(1.0f32..2.0),
                    )
                }),
            }
        });
        let smallest = (x1 - x0).min(y1 - y0).min(h);
        Ok(Room {
            lo: [x0, y0, 0.0],
            hi: [x1, y1, h],
            blend: EDGE_BLEND_M.min(0.25 * smallest),
            textures,
        })
    }
}

/// The sky/ground gradient of a ray that sees no surface.
#[inline]
fn sky(d: &Vector3<f64>) -> f32 {
    let s = d.z / d.norm();
    let x = (s / 0.25).clamp(-1.0, 1.0);
    (145.0 + 30.0 * x * (1.5 - 0.5 * x * x)) as f32
}

/// The room's shading on a grid of nodes every [`GRID_STEP`] pixels (and at the last
/// pixel), interpolated bilinearly.
#[derive(Debug, Clone, Default)]
pub(crate) struct Grid {
    /// Node positions along u and v \[px\].
    xs: Vec<u32>,
    ys: Vec<u32>,
    /// Per pixel row: its upper node and the fraction towards the next.
    row_map: Vec<(u32, f32)>,
    /// Node values (row-major) and one row of vertically interpolated values.
    values: Vec<f32>,
    row: Vec<f32>,
}

impl Grid {
    pub(crate) fn resize(&mut self, w: u32, h: u32) {
        if self.xs.last() == Some(&w.saturating_sub(1)) && self.row_map.len() == h as usize {
            return;
        }
        (self.xs, _) = grid_axis(w);
        (self.ys, self.row_map) = grid_axis(h);
        self.values.resize(self.xs.len() * self.ys.len(), 0.0);
        self.row.resize(self.xs.len(), 0.0);
    }
}

/// The nodes of one axis of `n` pixels, and each pixel's node and fraction.
fn grid_axis(n: u32) -> (Vec<u32>, Vec<(u32, f32)>) {
    let last = n.saturating_sub(1);
    let mut nodes: Vec<u32> = (0..n).step_by(GRID_STEP as usize).collect();
    if nodes.last() != Some(&last) {
        nodes.push(last);
    }
    let top = nodes.len().saturating_sub(2) as u32;
    let map = (0..n)
        .map(|i| {
            let k = (i / GRID_STEP).min(top);
            let (a, b) = (nodes[k as usize], nodes.get(k as usize + 1).copied());
            match b {
                Some(b) if b > a => (k, (i - a) as f32 / (b - a) as f32),
                _ => (k, 0.0),
            }
        })
        .collect();
    (nodes, map)
}
