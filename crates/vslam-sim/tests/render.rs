//! The renderer: every landmark the camera model projects has its mark's X-junction at that
//! pixel (by geometry and in the image), `point_under` is exact, renders are deterministic,
//! options are checked, odd views do not panic, and a Harris response fires on the marks
//! and not on the room.

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vslam_geometry::{PanTilt, Pose2};
use vslam_sim::scenario::WorldConfig;
use vslam_sim::{Frame, RenderOptions, Renderer, Scenario, SimError, World, world_from_config};

fn default_world() -> (Scenario, World) {
    let s = Scenario::default_scenario();
    let w = world_from_config(&s.world, s.seed).unwrap();
    (s, w)
}

/// The default options changed by `f`.
fn options(f: fn(&mut RenderOptions)) -> RenderOptions {
    let mut o = RenderOptions::default();
    f(&mut o);
    o
}

fn noise_free() -> RenderOptions {
    options(|o| o.noise_sigma = 0.0)
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Views of the default room: poses on the trajectory and pan/tilts of its schedule.
fn views() -> Vec<(Pose2, PanTilt)> {
    [
        (0.0, 0.0, 0.0, 0.0, 15.0),
        (3.0, 0.2, 0.3, -50.0, 5.0),
        (6.0, 2.0, 1.5, 40.0, 25.0),
        (1.0, 4.0, 3.0, -20.0, -10.0),
        (5.5, 3.5, -2.2, 70.0, 15.0),
    ]
    .map(|(x, y, th, p, t): (f64, f64, f64, f64, f64)| {
        (
            Pose2::new(x, y, th),
            PanTilt::new(p.to_radians(), t.to_radians()),
        )
    })
    .to_vec()
}

/// Bilinear sample of the image at (u, v) (pixel centres at integers).
fn sample(frame: &Frame, u: f64, v: f64) -> f64 {
    let (i, j) = (u.floor(), v.floor());
    let (fu, fv) = (u - i, v - j);
    let px = |a: f64, b: f64| f64::from(frame.image.get_pixel(a as u32, b as u32)[0]);
    let top = px(i, j) * (1.0 - fu) + px(i + 1.0, j) * fu;
    let bottom = px(i, j + 1.0) * (1.0 - fu) + px(i + 1.0, j + 1.0) * fu;
    top * (1.0 - fv) + bottom * fv
}

/// The smaller semi-axis of a mark's image \[px\], approximately: radius · focal / depth
/// · |cos(incidence)|.
fn minor_axis_px(renderer: &Renderer, id: u64, pose: &Pose2, pt: PanTilt, p: &Vector3<f64>) -> f64 {
    let cam = renderer.camera();
    let wc = cam.mount.world_from_camera(pose, pt);
    let ray = p - wc.translation();
    let depth = cam.camera_from_world(pt, pose).transform_point(p).z;
    let cos = renderer.mark_normal(id).unwrap().dot(&ray).abs() / ray.norm();
    renderer.options().mark_radius_m * cam.intrinsics.alpha_u / depth * cos
}

/// The landmarks the camera model projects at least `margin` px inside the image: id,
/// pixel, and the smaller semi-axis of the mark's image.
fn projected(
    r: &Renderer,
    w: &World,
    pose: &Pose2,
    pt: PanTilt,
    margin: f64,
) -> Vec<(u64, Vector2<f64>, f64)> {
    let cam = r.camera();
    let (wf, hf) = (f64::from(cam.image.width), f64::from(cam.image.height));
    let inside =
        |z: &Vector2<f64>| z.x.min(z.y) >= margin && z.x <= wf - margin && z.y <= hf - margin;
    w.landmarks
        .iter()
        .filter_map(|l| {
            let z = cam.project(pt, pose, &l.position).ok().filter(inside)?;
            Some((l.id, z, minor_axis_px(r, l.id, pose, pt, &l.position)))
        })
        .collect()
}

/// The circular profile at radius `r` px around (u, v), relative to its mean: a saddle
/// changes sign exactly 4 times, and opposite samples agree (point symmetry).
fn is_saddle(frame: &Frame, u: f64, v: f64, r: f64) -> Result<(), String> {
    const N: usize = 32;
    let prof: Vec<f64> = (0..N)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / N as f64;
            sample(frame, u + r * a.cos(), v + r * a.sin())
        })
        .collect();
    let mean = prof.iter().sum::<f64>() / N as f64;
    let dev: Vec<f64> = prof.iter().map(|p| p - mean).collect();
    let big = dev.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    if big < 20.0 {
        return Err(format!("no contrast around the junction: {big:.1}"));
    }
    let changes = (0..N)
        .filter(|&k| (dev[k] > 0.0) != (dev[(k + 1) % N] > 0.0))
        .count();
    if changes != 4 {
        return Err(format!("{changes} sign changes: {dev:.0?}"));
    }
    for k in 0..N {
        let o = dev[(k + N / 2) % N];
        if dev[k].abs() > 0.3 * big && (dev[k] > 0.0) != (o > 0.0) {
            return Err(format!("opposite samples disagree at {k}: {dev:.0?}"));
        }
    }
    Ok(())
}

#[test]
fn every_projected_landmark_has_its_junction_at_the_projection() {
    let (s, world) = default_world();
    let renderer = Renderer::from_scenario(&s, noise_free()).unwrap();
    let cam = *renderer.camera();
    let margin = 10.0;
    let (mut checked, mut saddles) = (0, 0);
    for (pose, pt) in views() {
        let frame = renderer.render(&pose, pt, &mut rng(1));
        let centre = cam.mount.world_from_camera(&pose, pt).translation();
        for (index, l) in world.landmarks.iter().enumerate() {
            if (l.position - centre).norm() > s.camera.max_range {
                continue;
            }
            let Ok(z) = cam.project(pt, &pose, &l.position) else {
                continue;
            };
            let inside = z.x >= margin
                && z.y >= margin
                && z.x <= f64::from(cam.image.width) - margin
                && z.y <= f64::from(cam.image.height) - margin;
            if !inside {
                continue;
            }
            checked += 1;
            let under = renderer.point_under(&frame, &pose, pt, z).unwrap();
            assert_eq!(
                under.landmark,
                Some(l.id),
                "{pose:?} {pt:?} landmark {}",
                l.id
            );
            assert!((under.point - l.position).norm() < 1e-9);
            let (i, j) = (z.x.round() as u32, z.y.round() as u32);
            assert_eq!(frame.mark_at(i, j), Some(index as u32));
            if minor_axis_px(&renderer, l.id, &pose, pt, &l.position) >= 8.0 {
                is_saddle(&frame, z.x, z.y, 2.5)
                    .unwrap_or_else(|e| panic!("{pose:?} {pt:?} landmark {}: {e}", l.id));
                saddles += 1;
            }
        }
    }
    assert!(
        checked >= 40 && saddles >= 20,
        "{checked} checked, {saddles} saddles"
    );
}

#[test]
fn point_under_a_landmark_and_a_bare_wall() {
    let (s, world) = default_world();
    let renderer = Renderer::from_scenario(&s, noise_free()).unwrap();
    let cam = *renderer.camera();
    let (pose, pt) = views()[0];
    let frame = renderer.render(&pose, pt, &mut rng(0));
    // A landmark on the east wall (x = 8) in view.
    let l = world
        .landmarks
        .iter()
        .find(|l| l.position.x == 8.0 && cam.project(pt, &pose, &l.position).is_ok())
        .unwrap();
    let z = cam.project(pt, &pose, &l.position).unwrap();
    let under = renderer.point_under(&frame, &pose, pt, z).unwrap();
    assert_eq!(under.landmark, Some(l.id));
    assert!((under.point - l.position).norm() < 1e-3);
    // 0.5 px off: still the landmark's corner (within the core radius), not at its point.
    let off = renderer
        .point_under(&frame, &pose, pt, z + Vector2::new(0.5, 0.0))
        .unwrap();
    assert_eq!(off.landmark, Some(l.id));
    assert!((off.point - l.position).norm() > 1e-4);
    // Far from every mark on the wall: the wall plane, no landmark.
    let bare = (0..cam.image.height)
        .step_by(7)
        .flat_map(|j| (0..cam.image.width).step_by(7).map(move |i| (i, j)))
        .find_map(|(i, j)| {
            let p = renderer.point_under(
                &frame,
                &pose,
                pt,
                Vector2::new(f64::from(i), f64::from(j)),
            )?;
            let clear = world
                .landmarks
                .iter()
                .all(|l| (l.position - p.point).norm() > 0.3);
            (clear && (p.point.x - 8.0).abs() < 1e-9 && p.point.z > 0.5).then_some(p)
        })
        .unwrap();
    assert_eq!(bare.landmark, None);
    assert_eq!(bare.on_mark, None);
    assert!((bare.point.x - 8.0).abs() < 1e-9, "{:?}", bare.point);
    assert!((-2.0..=6.0).contains(&bare.point.y) && (0.0..=3.0).contains(&bare.point.z));
    // Outside the frame's pixels: nothing.
    for outside in [Vector2::new(-0.6, 10.0), Vector2::new(f64::NAN, 10.0)] {
        assert!(renderer.point_under(&frame, &pose, pt, outside).is_none());
    }
}

#[test]
fn same_seed_same_bytes_other_noise_seed_other_bytes() {
    let (s, _) = default_world();
    let renderer = Renderer::from_scenario(&s, RenderOptions::default()).unwrap();
    let (pose, pt) = views()[1];
    let a = renderer.render(&pose, pt, &mut rng(5));
    let b = renderer.render(&pose, pt, &mut rng(5));
    let c = renderer.render(&pose, pt, &mut rng(6));
    assert_eq!(a.image.as_raw(), b.image.as_raw());
    assert_ne!(a.image.as_raw(), c.image.as_raw());
    assert_eq!(a.marks, c.marks);
    // render_into a reused frame gives the same bytes.
    let mut reused = renderer.new_frame();
    renderer.render_into(&mut reused, &views()[3].0, views()[3].1, &mut rng(9));
    renderer.render_into(&mut reused, &pose, pt, &mut rng(5));
    assert_eq!(reused.image.as_raw(), a.image.as_raw());
    // The appearance seed changes the marks, not the geometry.
    let world = world_from_config(&s.world, s.seed).unwrap();
    let other = Renderer::new(s.camera.to_camera(), &world, Some(3.0), noise_free(), 99).unwrap();
    let d = other.render(&pose, pt, &mut rng(5));
    let e = Renderer::from_scenario(&s, noise_free())
        .unwrap()
        .render(&pose, pt, &mut rng(5));
    assert_ne!(d.image.as_raw(), e.image.as_raw());
    assert_eq!(d.marks, e.marks);
    // max_range leaves the far marks out (from the start, the side walls are near).
    let (pose, pt) = views()[0];
    let count = |o: RenderOptions| {
        let f = Renderer::from_scenario(&s, o)
            .unwrap()
            .render(&pose, pt, &mut rng(5));
        f.marks.iter().filter(|&&m| m != u32::MAX).count()
    };
    let (near, all) = (
        count(options(|o| o.max_range = Some(4.0))),
        count(noise_free()),
    );
    assert!(near < all && near > 0, "{near} {all}");
}

#[test]
fn invalid_options_name_the_field() {
    let (s, world) = default_world();
    let cases = [
        ("mark_radius_m", options(|o| o.mark_radius_m = 0.0)),
        ("mark_radius_m", options(|o| o.mark_radius_m = f64::NAN)),
        ("core_radius_m", options(|o| o.core_radius_m = 0.07)),
        ("noise_sigma", options(|o| o.noise_sigma = -1.0)),
        ("blur_px", options(|o| o.blur_px = 21.0)),
        ("supersample", options(|o| o.supersample = 3)),
        ("supersample", options(|o| o.supersample = 0)),
        ("max_range", options(|o| o.max_range = Some(f64::NAN))),
    ];
    for (key, o) in cases {
        let err = o.validate().unwrap_err();
        assert_eq!(err.key(), Some(key), "{err}");
        assert!(err.to_string().contains(key), "{err}");
        let err = Renderer::new(s.camera.to_camera(), &world, Some(3.0), o, 0).unwrap_err();
        assert_eq!(err.key(), Some(key), "{err}");
    }
    assert!(RenderOptions::default().validate().is_ok());
    // The world: a room needs its height, a valid one.
    let err = Renderer::new(s.camera.to_camera(), &world, None, noise_free(), 0).unwrap_err();
    assert!(matches!(err, SimError::InvalidWorld { .. }), "{err}");
    let err = Renderer::new(s.camera.to_camera(), &world, Some(-1.0), noise_free(), 0).unwrap_err();
    assert_eq!(err.key(), Some("room_height"), "{err}");
    let mut bad = world.clone();
    bad.landmarks[3].position.z = f64::INFINITY;
    let err = Renderer::new(s.camera.to_camera(), &bad, Some(3.0), noise_free(), 0).unwrap_err();
    assert!(matches!(err, SimError::InvalidWorld { .. }), "{err}");
    let mut cam = s.camera.to_camera();
    cam.image.width = 100_000;
    let err = Renderer::new(cam, &world, Some(3.0), noise_free(), 0).unwrap_err();
    assert_eq!(err.key(), Some("camera.width"), "{err}");
}

#[test]
fn odd_views_render_without_panic() {
    let (s, _) = default_world();
    let smooth = options(|o| (o.supersample, o.blur_px) = (2, 1.0));
    let renderer = Renderer::from_scenario(&s, smooth).unwrap();
    let up = PanTilt::new(0.0, f64::to_radians(89.0));
    for (pose, pt) in [
        (Pose2::new(0.0, 0.0, 0.0), up),
        (Pose2::new(0.0, 0.0, 0.0), PanTilt::new(0.0, -1.5)),
        (Pose2::new(50.0, -30.0, 2.5), PanTilt::new(0.3, 0.1)),
        (Pose2::new(-2.0, -2.0, 0.0), PanTilt::new(0.0, 0.0)),
        (Pose2::new(1e5, 1e5, 0.0), PanTilt::new(0.0, 0.0)),
        (Pose2::new(f64::NAN, 0.0, 0.0), PanTilt::new(0.0, 0.0)),
        (Pose2::new(0.0, 0.0, 0.0), PanTilt::new(f64::INFINITY, 0.0)),
    ] {
        let frame = renderer.render(&pose, pt, &mut rng(2));
        assert_eq!(frame.image.dimensions(), (640, 480));
        let _ = renderer.point_under(&frame, &pose, pt, Vector2::new(320.0, 240.0));
    }
    // Looking up: the ceiling, its points at z = 3.
    let frame = renderer.render(&Pose2::identity(), up, &mut rng(2));
    let p = renderer
        .point_under(&frame, &Pose2::identity(), up, Vector2::new(320.0, 240.0))
        .unwrap();
    assert!((p.point.z - 3.0).abs() < 1e-9 && p.landmark.is_none());
    // From outside the room, looking at it: the far walls (one-sided near walls).
    let outside = Pose2::new(-6.0, 2.0, 0.0);
    let frame = renderer.render(&outside, PanTilt::default(), &mut rng(2));
    let centre = Vector2::new(320.0, 240.0);
    let p = renderer
        .point_under(&frame, &outside, PanTilt::default(), centre)
        .unwrap();
    assert!((p.point.x - 8.0).abs() < 1e-9, "{:?}", p.point);
    // A random field: sky and ground, double-sided marks, no room.
    let mut field = s.clone();
    field.world = WorldConfig::Random(vslam_sim::scenario::RandomFieldConfig {
        count: 60,
        x: [2.0, 8.0],
        y: [-3.0, 3.0],
        z: [0.0, 1.5],
    });
    let renderer = Renderer::from_scenario(&field, noise_free()).unwrap();
    let world = world_from_config(&field.world, field.seed).unwrap();
    for pt in [PanTilt::default(), up, PanTilt::new(3.0, -0.5)] {
        let frame = renderer.render(&Pose2::identity(), pt, &mut rng(2));
        assert!(frame.marks.iter().any(|&m| m != u32::MAX) || pt != PanTilt::default());
    }
    // Every field landmark projected (not hidden by a nearer mark) is its own corner.
    let pose = Pose2::new(-1.0, 0.0, 0.0);
    let frame = renderer.render(&pose, PanTilt::default(), &mut rng(2));
    let cam = *renderer.camera();
    let mut seen = 0;
    for l in &world.landmarks {
        let Ok(z) = cam.project(PanTilt::default(), &pose, &l.position) else {
            continue;
        };
        let Some(p) = renderer.point_under(&frame, &pose, PanTilt::default(), z) else {
            continue;
        };
        if p.on_mark == Some(l.id) {
            assert_eq!(p.landmark, Some(l.id));
            seen += 1;
        } else {
            assert!(p.on_mark.is_some(), "landmark {} hidden by nothing", l.id);
        }
    }
    assert!(seen > 20, "{seen}");
}

/// Harris responses det − 0.04·tr² of the structure tensor (Sobel gradients, Gaussian
/// window of σ 1.5 over 7 × 7) of a frame, row-major.
fn harris(frame: &Frame) -> Vec<f64> {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let px = |i: usize, j: usize| f64::from(frame.image.get_pixel(i as u32, j as u32)[0]);
    let mut g = vec![(0.0, 0.0, 0.0); w * h];
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            let gx = px(i + 1, j - 1) + 2.0 * px(i + 1, j) + px(i + 1, j + 1)
                - px(i - 1, j - 1)
                - 2.0 * px(i - 1, j)
                - px(i - 1, j + 1);
            let gy = px(i - 1, j + 1) + 2.0 * px(i, j + 1) + px(i + 1, j + 1)
                - px(i - 1, j - 1)
                - 2.0 * px(i, j - 1)
                - px(i + 1, j - 1);
            g[j * w + i] = (gx * gx / 64.0, gy * gy / 64.0, gx * gy / 64.0);
        }
    }
    let k: Vec<f64> = (-3..=3)
        .map(|x: i32| (-f64::from(x * x) / 4.5).exp())
        .collect();
    let mut r = vec![0.0; w * h];
    for j in 4..h - 4 {
        for i in 4..w - 4 {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for (dj, kj) in k.iter().enumerate() {
                for (di, ki) in k.iter().enumerate() {
                    let (x, y, z) = g[(j + dj - 3) * w + i + di - 3];
                    a += ki * kj * x;
                    b += ki * kj * y;
                    c += ki * kj * z;
                }
            }
            r[j * w + i] = a * b - c * c - 0.04 * (a + b) * (a + b);
        }
    }
    r
}

/// The angle between a mark's normal and the ray from the camera centre to its
/// landmark \[deg\].
fn incidence_deg(renderer: &Renderer, id: u64, pose: &Pose2, pt: PanTilt, p: &Vector3<f64>) -> f64 {
    let c = renderer
        .camera()
        .mount
        .world_from_camera(pose, pt)
        .translation();
    let cos = renderer.mark_normal(id).unwrap().dot(&(c - p).normalize());
    cos.abs().acos().to_degrees()
}

/// Views of the east wall (x = 8) from 1.4 to 7.9 m, level and tilted.
fn east_wall_views() -> Vec<(Pose2, PanTilt)> {
    let tilts = [0.0f64, 15.0, 30.0].map(f64::to_radians);
    let pose = |x| Pose2::new(x, 2.0, 0.0);
    let at = move |x| tilts.map(move |t| (pose(x), PanTilt::new(0.0, t)));
    [0.0, 3.0, 5.0, 6.5].into_iter().flat_map(at).collect()
}

/// The Harris corners of noisy frames fire on the landmarks' junctions, not on the room
/// (walls, floor, ceiling, their edges and corners) nor elsewhere on the marks: every
/// local maximum above 2 % of the strongest (8 px or more inside) is within 2.5 px of a landmark's projection
/// (most within 1 px; the X of a mark seen obliquely is sheared, and a sheared X splits
/// into two peaks either side of its centre), or 4 px for a mark seen so obliquely that its
/// image is narrower than 4 px. The sub-pixel peaks (3 × 3 quadratic fit) of marks seen
/// within 20° of their normal are at the projection on average (the pattern is
/// point-symmetric about the junction: no bias), scattered by the detector's own pixel
/// locking.
#[test]
#[allow(clippy::print_stderr)]
fn harris_fires_on_the_junctions_not_on_the_room() {
    let (s, world) = default_world();
    let renderer = Renderer::from_scenario(&s, RenderOptions::default()).unwrap();
    let close = (Pose2::new(6.6, 2.0, 0.0), PanTilt::new(0.0, 0.35));
    let corner = (Pose2::new(5.0, 3.0, 0.6), PanTilt::new(0.0, 0.17));
    let (mut total, mut within_1px, mut errors) = (0, 0, Vec::new());
    let all_views = views()
        .into_iter()
        .chain([close, corner])
        .chain(east_wall_views());
    for (pose, pt) in all_views {
        let frame = renderer.render(&pose, pt, &mut rng(3));
        let r = harris(&frame);
        let (w, h) = (frame.width() as usize, frame.height() as usize);
        let max = r.iter().cloned().fold(0.0, f64::max);
        let projections = projected(&renderer, &world, &pose, pt, 0.0);
        let mut wrong = Vec::new();
        // (A mark cut by the image's border makes corners there: a margin of 8 px.)
        for j in 8..h - 8 {
            for i in 8..w - 8 {
                let v = r[j * w + i];
                let is_max = v > 0.02 * max
                    && (j - 2..=j + 2)
                        .all(|y| (i - 2..=i + 2).all(|x| (x, y) == (i, j) || r[y * w + x] < v));
                if !is_max {
                    continue;
                }
                let p = Vector2::new(i as f64, j as f64);
                let nearest = projections
                    .iter()
                    .min_by(|a, b| (a.1 - p).norm().total_cmp(&(b.1 - p).norm()));
                let Some(&(id, z, minor)) = nearest else {
                    wrong.push((i, j, v / max));
                    continue;
                };
                let d = (z - p).norm();
                if !(d <= 2.5 || (minor < 4.0 && d <= 4.0)) {
                    wrong.push((i, j, v / max));
                    continue;
                }
                total += 1;
                within_1px += usize::from(d <= 1.0);
                let l = world.get(id).unwrap();
                if incidence_deg(&renderer, id, &pose, pt, &l.position) < 20.0 && d < 1.5 {
                    let at = |di: usize, dj: usize| r[(j + dj - 1) * w + i + di - 1];
                    let fit = |m: f64, c: f64, p: f64| 0.5 * (m - p) / (m - 2.0 * c + p);
                    let sub = Vector2::new(
                        fit(at(0, 1), at(1, 1), at(2, 1)),
                        fit(at(1, 0), at(1, 1), at(1, 2)),
                    );
                    errors.push(p + sub - z);
                }
            }
        }
        assert!(wrong.is_empty(), "{pose:?} {pt:?}: (i, j, R/max) {wrong:?}");
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<Vector2<f64>>() / n;
    let rms = (errors.iter().map(|e| e.norm_squared()).sum::<f64>() / n).sqrt();
    eprintln!(
        "{total} maxima, all at junctions, {within_1px} within 1 px; {n} frontal: sub-pixel \
         mean error {:?}, rms {rms:.3} px",
        mean.as_slice()
    );
    assert!(
        total >= 100 && within_1px * 10 >= total * 7,
        "{within_1px} of {total}"
    );
    assert!(
        n >= 30.0 && mean.norm() < 0.05 && rms < 0.25,
        "{n} {mean:?} {rms}"
    );
}

/// At any angle, the rendered patch around a projected landmark is point-symmetric about
/// the projection: the centre minimizing Σ (I(c + δ) − I(c − δ))² over a disc of a third
/// of the mark's image is within 0.1 px of it (noise-free).
#[test]
#[allow(clippy::print_stderr)]
fn each_mark_image_is_symmetric_about_its_projection() {
    let (s, world) = default_world();
    let renderer = Renderer::from_scenario(&s, noise_free()).unwrap();
    let (mut n, mut worst) = (0, 0.0f64);
    for (pose, pt) in views().into_iter().chain(east_wall_views()) {
        let frame = renderer.render(&pose, pt, &mut rng(0));
        for (_, z, minor) in projected(&renderer, &world, &pose, pt, 20.0) {
            if minor < 8.0 {
                continue;
            }
            let reach = (minor / 3.0).min(8.0);
            let asymmetry = |c: Vector2<f64>| {
                let mut sum = 0.0;
                let steps = (reach / 0.5) as i32;
                for a in -steps..=steps {
                    for b in 0..=steps {
                        let d = Vector2::new(f64::from(a), f64::from(b)) * 0.5;
                        if d.norm() <= reach && (b > 0 || a > 0) {
                            let e = sample(&frame, c.x + d.x, c.y + d.y)
                                - sample(&frame, c.x - d.x, c.y - d.y);
                            sum += e * e;
                        }
                    }
                }
                sum
            };
            // Coarse-to-fine search of the symmetry centre within ±1 px.
            let mut best = z;
            for step in [0.25, 0.05, 0.01] {
                let centre = best;
                let mut value = asymmetry(centre);
                for a in -4..=4 {
                    for b in -4..=4 {
                        let c = centre + Vector2::new(f64::from(a), f64::from(b)) * step;
                        let v = asymmetry(c);
                        if v < value {
                            (value, best) = (v, c);
                        }
                    }
                }
            }
            worst = worst.max((best - z).norm());
            n += 1;
        }
    }
    eprintln!("{n} marks: worst symmetry-centre error {worst:.3} px");
    assert!(n >= 40 && worst < 0.1, "{n} {worst}");
}

/// Neighbouring marks look different: the normalized cross-correlation of the 11 × 11
/// patches around the projections of two landmarks within 200 px of each other in a view
/// (resampled at the sub-pixel projection, noise-free, marks imaged wider than 8 px) stays
/// below 0.9, and below 0.6 for consecutive ids (the next mark along a wall), while one
/// junction's patch correlates highly across two nearby views.
#[test]
#[allow(clippy::print_stderr)]
fn patches_of_neighbouring_marks_differ() {
    let (s, world) = default_world();
    let renderer = Renderer::from_scenario(&s, noise_free()).unwrap();
    let cam = *renderer.camera();
    let patch = |frame: &Frame, z: Vector2<f64>| -> Vec<f64> {
        let mut p: Vec<f64> = (-5..=5)
            .flat_map(|b| (-5..=5).map(move |a| (a, b)))
            .map(|(a, b)| sample(frame, z.x + f64::from(a), z.y + f64::from(b)))
            .collect();
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        p.iter_mut().for_each(|x| *x -= mean);
        let norm = p.iter().map(|x| x * x).sum::<f64>().sqrt();
        p.iter_mut().for_each(|x| *x /= norm);
        p
    };
    let ncc = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (mut pairs, mut worst, mut worst_any) = (0, (-1.0f64, 0, 0), -1.0f64);
    let (mut next_pairs, mut worst_next) = (0, -1.0f64);
    for (pose, pt) in views().into_iter().chain(east_wall_views()) {
        let frame = renderer.render(&pose, pt, &mut rng(0));
        let seen: Vec<(u64, Vector2<f64>, Vec<f64>)> = projected(&renderer, &world, &pose, pt, 8.0)
            .into_iter()
            .filter(|p| p.2 > 8.0)
            .map(|(id, z, _)| (id, z, patch(&frame, z)))
            .collect();
        for (k, (a, za, pa)) in seen.iter().enumerate() {
            for (b, zb, pb) in &seen[k + 1..] {
                let c = ncc(pa, pb);
                worst_any = worst_any.max(c);
                if a.abs_diff(*b) == 1 {
                    next_pairs += 1;
                    worst_next = worst_next.max(c);
                }
                if (za - zb).norm() < 200.0 {
                    pairs += 1;
                    if c > worst.0 {
                        worst = (c, *a, *b);
                    }
                }
            }
        }
    }
    eprintln!(
        "{pairs} neighbouring pairs: highest NCC {worst:?}; {next_pairs} consecutive: \
         {worst_next:.3}; any pair: {worst_any:.3}"
    );
    assert!(pairs >= 50 && worst.0 < 0.9, "{pairs} {worst:?}");
    assert!(
        next_pairs >= 20 && worst_next < 0.6,
        "{next_pairs} {worst_next}"
    );
    // The same junction from two nearby views correlates.
    let l = world.get(28).unwrap();
    let (pose_a, pose_b) = (Pose2::new(5.0, 2.0, 0.0), Pose2::new(5.1, 2.05, 0.02));
    let pt = PanTilt::new(0.0, 0.2);
    let za = cam.project(pt, &pose_a, &l.position).unwrap();
    let zb = cam.project(pt, &pose_b, &l.position).unwrap();
    let pa = patch(&renderer.render(&pose_a, pt, &mut rng(0)), za);
    let pb = patch(&renderer.render(&pose_b, pt, &mut rng(0)), zb);
    assert!(ncc(&pa, &pb) > 0.95, "{}", ncc(&pa, &pb));
}

/// The images' tracking depths are refused, naming the key, when the nearest one is not
/// below the camera's range (no depth would be left to search).
#[test]
fn a_track_depth_beyond_the_range_is_refused_naming_the_key() {
    let mut s = vslam_sim::Scenario::default_scenario();
    s.images = Some(vslam_sim::scenario::ImagesConfig {
        min_track_depth_m: s.camera.max_range + 1.0,
        ..Default::default()
    });
    let err = vslam_sim::ImageSource::new(&s, vslam_vision::FrontEndOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("images.min_track_depth_m"), "{err}");
    s.images = Some(vslam_sim::scenario::ImagesConfig::default());
    assert!(vslam_sim::ImageSource::new(&s, vslam_vision::FrontEndOptions::default()).is_ok());
}
