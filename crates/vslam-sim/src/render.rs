//! A renderer of the pan–tilt camera's view of the simulated world: an 8-bit grayscale
//! image of the room with one planar X-junction mark per landmark, and the geometric truth
//! of every pixel ([`Renderer::point_under`]), which is what tells an evaluation which
//! landmark a detected corner really is.
//!
//! # Pixel convention
//! The centre of pixel column i, row j is at (u, v) = (i, j) (OpenCV), in the camera
//! model's pinhole u = α_u X/Z + u0, v = α_v Y/Z + v0 ([`PtzCamera`]; camera x right,
//! y down, z forward). Pixel (i, j) is shaded from the ray through (i, j), or with
//! `supersample = 2` from the mean of the 2 × 2 rays at (i ± ¼, j ± ¼).
//!
//! # What is drawn
//! - **Room** (a world with [`World::room`]; `render_room.rs`): the walls, the floor
//!   (z = 0) and the ceiling (z = room height) of the axis-aligned box, found from each
//!   ray's analytic exit distance. Each of the six surfaces has its own base intensity
//!   (walls 146–156, floor 138, ceiling 162 gray levels) and a smooth, low-contrast texture
//!   in its own 2-D coordinates: four sinusoids of wavelength 0.35–1.5 m and ±1–2 gray
//!   levels each, seeded per surface. Within 0.25 m of an edge of the room the two
//!   surfaces blend (half and half on the edge itself), so **the room's own edges and
//!   corners are deliberately low-contrast ramps**: a corner detector fires on the marks,
//!   not on the room. The walls are one-sided: a camera outside the room sees through the
//!   walls facing it into the room. This shading has no detail finer than a few pixels, so
//!   it is evaluated on a grid of rays every 4 px (and at the last row and column) and
//!   interpolated bilinearly; the marks and all geometry are per ray.
//! - **No room** (a random field, or a ray leaving a room seen from outside): a smooth
//!   sky/ground gradient at infinity, ground 115 below the horizon to sky 175 above it,
//!   blended over ±14.5° of elevation; no texture.
//! - **Marks** (`render_marks.rs` has the pattern): a disc of radius `mark_radius_m`
//!   centred exactly on each landmark's 3-D point, an anti-aliased 2 × 2 checker (the
//!   X-junction at the point) under a smooth window, with low-contrast structure of its own.
//!   In a room a landmark exactly on a wall (as generated ones are) gets a one-sided mark
//!   on that wall (normal: the wall's inward normal) that adds its pattern to the wall's
//!   shading; any other landmark (a random field, a hand-built world) gets a floating
//!   double-sided mark (normal horizontal: the nearest wall's inward normal in a room, else
//!   seeded at random) with its own base level, blended over what is behind it by its
//!   window, far marks first. Marks are splatted: each mark within `max_range` whose disc
//!   reaches in front of the camera's near plane (`min_depth`) projects the disc (clipped
//!   to that plane) to a pixel box, and only the rays of that box meet the mark's plane. A
//!   mark point behind the room's surface along the ray is not drawn.
//! - **Noise**: an optional Gaussian blur of σ `blur_px` (separable, edges clamped), then
//!   additive Gaussian noise of σ `noise_sigma` gray levels, then rounding and clamping to
//!   \[0, 255\]. The noise comes from the caller's generator, five 12-bit draws per
//!   64-bit word, each mapped through the table of the 4096 equiprobable quantiles of the
//!   standard normal (so it is Gaussian truncated at ±3.7σ).

//! # Truth
//! [`Renderer::point_under`] intersects the ray of any sub-pixel position with the same
//! geometry: the nearest mark whose window is at least ½ there (the mark hides what is
//! behind it), else the room's surface. It reports a landmark only when that point is
//! within `core_radius_m` of the landmark's point on its visible mark, i.e. a corner
//! detected there is that landmark's X-junction. It never consults feature ids.

use image::GrayImage;
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::World;
use vslam_sensors::PtzCamera;

use crate::SimError;
use crate::render_marks::{Mark, MarkView, OPAQUE_R2, build_marks};
use crate::render_room::{Grid, Surfaces};
use crate::rng::{MARK_STREAM, stream};
use crate::scenario::{Scenario, WorldConfig};

/// Largest image side the renderer accepts \[px\].
const MAX_SIDE: u32 = 16_384;
/// Entries of the noise's inverse-CDF table (a power of two, 12 bits).
const NOISE_N: usize = 4096;

/// The renderer's options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Radius of a landmark's mark \[m\], in (0, 10].
    pub mark_radius_m: f64,
    /// A point within this distance of a landmark's point on its visible mark is that
    /// landmark's corner \[m\], in (0, mark_radius_m / 2].
    pub core_radius_m: f64,
    /// σ of the additive Gaussian image noise \[gray levels\], in \[0, 255\].
    pub noise_sigma: f64,
    /// σ of a Gaussian blur \[px\], in \[0, 20\] (0: none).
    pub blur_px: f64,
    /// Rays per pixel along each axis: 1 or 2.
    pub supersample: u32,
    /// Marks farther than this from the camera centre are not drawn \[m\] (`None`: all).
    pub max_range: Option<f64>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            mark_radius_m: 0.12,
            core_radius_m: 0.03,
            noise_sigma: 2.0,
            blur_px: 0.0,
            supersample: 1,
            max_range: None,
        }
    }
}

impl RenderOptions {
    /// Checks every option.
    ///
    /// # Errors
    /// [`SimError::OutOfRange`] whose key is the field's name (`mark_radius_m`,
    /// `core_radius_m`, `noise_sigma`, `blur_px`, `supersample`, `max_range`).
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.mark_radius_m > 0.0 && self.mark_radius_m <= 10.0) {
            return Err(SimError::out_of_range(
                "mark_radius_m",
                self.mark_radius_m,
                "must be in (0, 10] m",
            ));
        }
        if !(self.core_radius_m > 0.0 && self.core_radius_m <= 0.5 * self.mark_radius_m) {
            return Err(SimError::out_of_range(
                "core_radius_m",
                self.core_radius_m,
                "must be in (0, mark_radius_m / 2]",
            ));
        }
        if !(self.noise_sigma >= 0.0 && self.noise_sigma <= 255.0) {
            return Err(SimError::out_of_range(
                "noise_sigma",
                self.noise_sigma,
                "must be in [0, 255]",
            ));
        }
        if !(self.blur_px >= 0.0 && self.blur_px <= 20.0) {
            return Err(SimError::out_of_range(
                "blur_px",
                self.blur_px,
                "must be in [0, 20] px",
            ));
        }
        if !matches!(self.supersample, 1 | 2) {
            return Err(SimError::out_of_range(
                "supersample",
                f64::from(self.supersample),
                "must be 1 or 2",
            ));
        }
        if let Some(r) = self.max_range
            && !(r > 0.0)
        {
            return Err(SimError::out_of_range("max_range", r, "must be > 0"));
        }
        Ok(())
    }
}

/// A rendered frame: the image, which mark each pixel's centre sees, and the renderer's
/// reusable buffers (see [`Renderer::render_into`]).
#[derive(Debug, Clone)]
pub struct Frame {
    /// The image (row-major, `camera.image` in size).
    pub image: GrayImage,
    /// Per pixel (row-major), the index of the mark whose opaque part (window ≥ ½) the
    /// pixel centre's ray sees (its landmark's position in the world;
    /// [`Renderer::mark_id`] gives the id), `u32::MAX` for none.
    pub marks: Vec<u32>,
    pub(crate) radiance: Vec<f32>,
    pub(crate) mark_depth: Vec<f32>,
    tmp: Vec<f32>,
    pub(crate) centre: Rays,
    pub(crate) sub: Rays,
    grid: Grid,
}

impl Frame {
    /// Image width \[px\].
    pub fn width(&self) -> u32 {
        self.image.width()
    }

    /// Image height \[px\].
    pub fn height(&self) -> u32 {
        self.image.height()
    }

    /// The index of the mark seen at the centre of pixel (i, j), if any (`None` outside
    /// the image too).
    pub fn mark_at(&self, i: u32, j: u32) -> Option<u32> {
        if i >= self.width() || j >= self.height() {
            return None;
        }
        let k = j as usize * self.width() as usize + i as usize;
        self.marks.get(k).copied().filter(|&m| m != u32::MAX)
    }

    fn prepare(&mut self, w: u32, h: u32, ss: usize) {
        if self.image.width() != w || self.image.height() != h {
            self.image = GrayImage::new(w, h);
        }
        let n = w as usize * h as usize;
        for buffer in [&mut self.radiance, &mut self.mark_depth, &mut self.tmp] {
            buffer.resize(n, 0.0);
        }
        self.marks.resize(n, u32::MAX);
        self.marks.fill(u32::MAX);
        self.mark_depth.fill(f32::INFINITY);
        self.centre.resize(w, h, 1);
        self.sub.resize(w, h, ss);
        self.grid.resize(w, h);
    }
}

/// Ray directions (world frame, unit camera z) of one frame, split as d = row + column.
#[derive(Debug, Clone, Default)]
pub(crate) struct Rays {
    pub cols: Vec<Vector3<f64>>,
    pub rows: Vec<Vector3<f64>>,
    pub per_axis: usize,
}

impl Rays {
    fn resize(&mut self, w: u32, h: u32, ss: usize) {
        self.cols.resize(w as usize * ss, Vector3::zeros());
        self.rows.resize(h as usize * ss, Vector3::zeros());
        self.per_axis = ss;
    }

    /// Fills the directions for sub-pixel offsets (k + ½)/ss − ½, k < ss.
    fn fill(&mut self, view: &View, camera: &PtzCamera) {
        let k = &camera.intrinsics;
        let ss = self.per_axis.max(1);
        let offset = |n: usize| (n % ss) as f64 + 0.5 - 0.5 * ss as f64;
        for (n, col) in self.cols.iter_mut().enumerate() {
            let u = (n / ss) as f64 + offset(n) / ss as f64;
            *col = view.du * (u - k.u0);
        }
        for (n, row) in self.rows.iter_mut().enumerate() {
            let v = (n / ss) as f64 + offset(n) / ss as f64;
            *row = view.rz + view.dv * (v - k.v0);
        }
    }
}

/// The camera of one frame in the world: centre, optical axis, and ∂d/∂u, ∂d/∂v.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View {
    /// Camera centre.
    pub c: Vector3<f64>,
    /// Camera axes x, y, z in the world.
    pub rx: Vector3<f64>,
    pub ry: Vector3<f64>,
    pub rz: Vector3<f64>,
    /// ∂d/∂u and ∂d/∂v.
    pub du: Vector3<f64>,
    pub dv: Vector3<f64>,
}

/// What a sub-pixel position of a frame sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// The 3-D point seen: the ray's intersection with the visible mark's plane, else with
    /// the room's surface.
    pub point: Vector3<f64>,
    /// The landmark whose X-junction this is: its visible mark, within `core_radius_m` of
    /// its point.
    pub landmark: Option<u64>,
    /// The landmark whose mark the point lies on (anywhere on its opaque part).
    pub on_mark: Option<u64>,
}

/// Standard normal deviates by inverse CDF: the 4096 equiprobable quantiles
/// Φ⁻¹((k + ½)/4096) (so |z| ≤ 3.67), scaled to unit variance.
#[derive(Debug, Clone, PartialEq)]
struct NoiseTable(Box<[f32; NOISE_N]>);

impl NoiseTable {
    fn new() -> Self {
        let z: Vec<f64> = (0..NOISE_N)
            .map(|k| inverse_normal_cdf((k as f64 + 0.5) / NOISE_N as f64))
            .collect();
        let scale = 1.0 / (z.iter().map(|z| z * z).sum::<f64>() / NOISE_N as f64).sqrt();
        let mut t = Box::new([0.0f32; NOISE_N]);
        for (t, z) in t.iter_mut().zip(&z) {
            *t = (z * scale) as f32;
        }
        Self(t)
    }
}

/// Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation (relative error < 1.2·10⁻⁹).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    const LOW: f64 = 0.02425;
    if p < LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// Draws the camera's view of a world; see the [module documentation](self).
#[derive(Debug, Clone, PartialEq)]
pub struct Renderer {
    pub(crate) camera: PtzCamera,
    pub(crate) options: RenderOptions,
    pub(crate) surfaces: Surfaces,
    pub(crate) marks: Vec<Mark>,
    noise: NoiseTable,
}

/// The appearance generator of block `block` of the mark stream.
pub(crate) fn appearance_rng(seed: u64, block: u64) -> ChaCha8Rng {
    let mut rng = stream(seed, MARK_STREAM);
    rng.set_word_pos(u128::from(block) * 16);
    rng
}

impl Renderer {
    /// A renderer of `world` seen by `camera`. `room_height` is the ceiling's height when
    /// the world has a room (ignored otherwise). Each mark's normal, axes and appearance
    /// come from `seed` and its landmark id only (ids modulo 2⁵⁹), the surfaces' textures
    /// from `seed`.
    ///
    /// # Errors
    /// The options' errors ([`RenderOptions::validate`]); [`SimError::Sensor`] for an
    /// invalid camera; [`SimError::OutOfRange`] for an image side over 16384 px
    /// (`camera.width`, `camera.height`) or a room height that is not finite and > 0
    /// (`room_height`); [`SimError::InvalidWorld`] for a non-finite landmark, an empty or
    /// non-finite room outline, or a room without its height.
    pub fn new(
        camera: PtzCamera,
        world: &World,
        room_height: Option<f64>,
        options: RenderOptions,
        seed: u64,
    ) -> Result<Self, SimError> {
        options.validate()?;
        camera.validate()?;
        for (key, side) in [
            ("camera.width", camera.image.width),
            ("camera.height", camera.image.height),
        ] {
            if side > MAX_SIDE {
                return Err(SimError::out_of_range(
                    key,
                    f64::from(side),
                    format!("the renderer draws at most {MAX_SIDE} px"),
                ));
            }
        }
        let surfaces = Surfaces::new(world.room, room_height, seed)?;
        let marks = build_marks(world, surfaces.room.as_ref(), options.mark_radius_m, seed)?;
        Ok(Self {
            camera,
            options,
            surfaces,
            marks,
            noise: NoiseTable::new(),
        })
    }

    /// The renderer of a scenario's world (built from its `world` table and seed, with its
    /// room's height) seen by its camera, appearance seeded by the scenario's seed.
    ///
    /// # Errors
    /// The world's errors ([`crate::world_from_config`]) and those of
    /// [`Renderer::new`].
    pub fn from_scenario(scenario: &Scenario, options: RenderOptions) -> Result<Self, SimError> {
        let world = crate::world::from_config(&scenario.world, scenario.seed)?;
        let height = match &scenario.world {
            WorldConfig::Room(r) => Some(r.height),
            WorldConfig::Random(_) => None,
        };
        Self::new(
            scenario.camera.to_camera(),
            &world,
            height,
            options,
            scenario.seed,
        )
    }

    /// The camera model.
    pub fn camera(&self) -> &PtzCamera {
        &self.camera
    }

    /// The options.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// The landmark id of mark `index` (as in [`Frame::marks`]).
    pub fn mark_id(&self, index: u32) -> Option<u64> {
        self.marks.get(index as usize).map(|m| m.id)
    }

    /// The unit normal of landmark `id`'s mark (the side it is seen from; either side for
    /// a double-sided mark).
    pub fn mark_normal(&self, id: u64) -> Option<Vector3<f64>> {
        self.marks.iter().find(|m| m.id == id).map(|m| m.normal)
    }

    /// An empty frame of the camera's size, for [`Renderer::render_into`].
    pub fn new_frame(&self) -> Frame {
        let (w, h) = (self.camera.image.width, self.camera.image.height);
        let mut frame = Frame {
            image: GrayImage::new(w, h),
            marks: Vec::new(),
            radiance: Vec::new(),
            mark_depth: Vec::new(),
            tmp: Vec::new(),
            centre: Rays::default(),
            sub: Rays::default(),
            grid: Grid::default(),
        };
        frame.prepare(w, h, self.options.supersample as usize);
        frame
    }

    /// The camera's view from the robot at `pose` with the unit at `pan_tilt`, noise drawn
    /// from `rng` (none drawn when `noise_sigma` is 0). A non-finite pose or pan/tilt
    /// gives a black frame that sees no mark.
    pub fn render(&self, pose: &Pose2, pan_tilt: PanTilt, rng: &mut ChaCha8Rng) -> Frame {
        let mut frame = self.new_frame();
        self.render_into(&mut frame, pose, pan_tilt, rng);
        frame
    }

    /// As [`Renderer::render`], reusing `frame`'s buffers (resized if needed).
    pub fn render_into(
        &self,
        frame: &mut Frame,
        pose: &Pose2,
        pan_tilt: PanTilt,
        rng: &mut ChaCha8Rng,
    ) {
        let (w, h) = (self.camera.image.width, self.camera.image.height);
        let ss = self.options.supersample as usize;
        frame.prepare(w, h, ss);
        let Some(view) = self.view(pose, pan_tilt) else {
            frame.image.fill(0);
            return;
        };
        frame.centre.fill(&view, &self.camera);
        frame.sub.fill(&view, &self.camera);
        let k = &self.camera.intrinsics;
        self.surfaces
            .draw(&mut frame.grid, &mut frame.radiance, &view, k);
        self.draw_marks(frame, &view);
        if self.options.blur_px > 0.0 {
            blur(
                &mut frame.radiance,
                &mut frame.tmp,
                w as usize,
                self.options.blur_px,
            );
        }
        let sigma = self.options.noise_sigma as f32;
        let quantize = |v: f32| v.clamp(0.0, 255.0) as i32 as u8;
        if sigma > 0.0 {
            // Five 12-bit draws per 64-bit word.
            let pixels = frame.image.chunks_mut(5).zip(frame.radiance.chunks(5));
            for (out, values) in pixels {
                let mut bits = rng.next_u64();
                for (o, &v) in out.iter_mut().zip(values) {
                    let z = self.noise.0[(bits as usize) & (NOISE_N - 1)];
                    bits >>= 12;
                    *o = quantize(v + sigma * z + 0.5);
                }
            }
        } else {
            for (out, &value) in frame.image.iter_mut().zip(&frame.radiance) {
                *out = quantize(value + 0.5);
            }
        }
    }

    fn view(&self, pose: &Pose2, pan_tilt: PanTilt) -> Option<View> {
        let finite = [pose.x, pose.y, pose.theta, pan_tilt.pan, pan_tilt.tilt]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        let wc = self.camera.mount.world_from_camera(pose, pan_tilt);
        let r = wc.rotation();
        let k = &self.camera.intrinsics;
        let (rx, ry, rz) = (
            r.column(0).into_owned(),
            r.column(1).into_owned(),
            r.column(2).into_owned(),
        );
        Some(View {
            c: wc.translation(),
            rx,
            ry,
            rz,
            du: rx / k.alpha_u,
            dv: ry / k.alpha_v,
        })
    }

    /// What the sub-pixel position `pixel` = (u, v) of `frame`, rendered from `pose` at
    /// `pan_tilt`, sees: the point on the nearest mark whose opaque part (window ≥ ½) its
    /// ray meets (and the landmark when within `core_radius_m` of its point), else on the
    /// room's surface. `None` for a position outside the frame's pixels
    /// (−½ ≤ u ≤ width − ½, −½ ≤ v ≤ height − ½), non-finite input, or a ray that sees no
    /// surface (the sky).
    pub fn point_under(
        &self,
        frame: &Frame,
        pose: &Pose2,
        pan_tilt: PanTilt,
        pixel: Vector2<f64>,
    ) -> Option<SurfacePoint> {
        let (wf, hf) = (f64::from(frame.width()), f64::from(frame.height()));
        if !((-0.5..=wf - 0.5).contains(&pixel.x) && (-0.5..=hf - 0.5).contains(&pixel.y)) {
            return None;
        }
        let view = self.view(pose, pan_tilt)?;
        let k = &self.camera.intrinsics;
        let d = view.rz + view.du * (pixel.x - k.u0) + view.dv * (pixel.y - k.v0);
        let surface = self
            .surfaces
            .room
            .as_ref()
            .and_then(|r| r.exit(&view.c, &d));
        let t_surface = surface.map_or(f64::INFINITY, |(t, _)| t);
        let mut best: Option<(f64, &Mark, f64)> = None;
        for (index, mark) in self.marks.iter().enumerate() {
            let radius = self.options.mark_radius_m;
            let mv = MarkView::new(index as u32, mark, radius, &view.c, &view.du, &view.dv);
            if let Some(max) = self.options.max_range
                && mv.rel.norm() > max
            {
                continue;
            }
            let Some(hit) = mv.intersect(mark, &d, self.camera.min_depth) else {
                continue;
            };
            let r = hit.a.hypot(hit.b);
            if hit.r2 < OPAQUE_R2
                && in_front(hit.t, t_surface)
                && best.is_none_or(|(t, _, _)| hit.t < t)
            {
                best = Some((hit.t, mark, r));
            }
        }
        if let Some((t, mark, r)) = best {
            return Some(SurfacePoint {
                point: view.c + d * t,
                landmark: (r <= self.options.core_radius_m).then_some(mark.id),
                on_mark: Some(mark.id),
            });
        }
        let (room, (t, s)) = (self.surfaces.room.as_ref()?, surface?);
        Some(SurfacePoint {
            point: room.point(&view.c, &d, t, s),
            landmark: None,
            on_mark: None,
        })
    }
}

/// A mark point at ray depth `t` is not behind the surface at `t_surface` (a mark on a
/// wall is at the wall's depth up to rounding).
#[inline]
pub(crate) fn in_front(t: f64, t_surface: f64) -> bool {
    t <= t_surface * (1.0 + 1e-9) + 1e-9
}

/// Separable Gaussian blur of σ `sigma` px of a row-major image `width` wide, edges
/// clamped; `tmp` is scratch of the same size.
fn blur(image: &mut [f32], tmp: &mut [f32], width: usize, sigma: f64) {
    if width == 0 || image.is_empty() {
        return;
    }
    let height = image.len() / width;
    let radius = (3.0 * sigma).ceil() as usize;
    let mut kernel: Vec<f32> = (0..=2 * radius)
        .map(|k| {
            let x = k as f64 - radius as f64;
            (-(x * x) / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let r = radius as isize;
    for j in 0..height {
        let row = &image[j * width..(j + 1) * width];
        for i in 0..width {
            let mut acc = 0.0;
            for (k, &wk) in kernel.iter().enumerate() {
                let x = (i as isize + k as isize - r).clamp(0, width as isize - 1) as usize;
                acc += wk * row[x];
            }
            tmp[j * width + i] = acc;
        }
    }
    for j in 0..height {
        for i in 0..width {
            let mut acc = 0.0;
            for (k, &wk) in kernel.iter().enumerate() {
                let y = (j as isize + k as isize - r).clamp(0, height as isize - 1) as usize;
                acc += wk * tmp[y * width + i];
            }
            image[j * width + i] = acc;
        }
    }
}
