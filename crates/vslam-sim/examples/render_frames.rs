//! Writes rendered views of the default scenario to look at: its first frame (t = 0, pan
//! 0, tilt 15°) as `render_default.png`, and a few views from the room as
//! `render_viewK.png`, in the folder given (default: the system's temporary folder).
//!
//! `cargo run --release -p vslam-sim --example render_frames -- /tmp`

#![allow(clippy::print_stdout)]

use rand::SeedableRng;
use vslam_geometry::{PanTilt, Pose2};
use vslam_sim::{RenderOptions, Renderer, Scenario, Simulator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(std::env::temp_dir, std::path::PathBuf::from);
    let s = Scenario::default_scenario();
    let renderer = Renderer::from_scenario(&s, RenderOptions::default())?;
    let sim = Simulator::ptz(&s)?;
    let rng = || rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let first = renderer.render(&sim.start_pose(), sim.schedule().open_loop(0.0), &mut rng());
    let path = dir.join("render_default.png");
    first.image.save(&path)?;
    println!("{}", path.display());
    let views = [
        (0.0, 0.0, 0.0, 0.0, 15.0),
        (3.0, 0.2, 0.3, -50.0, 5.0),
        (6.0, 2.0, 1.5, 40.0, 25.0),
        (1.0, 4.0, 3.0, -20.0, -10.0),
        (5.5, 3.5, -2.2, 70.0, 15.0),
        (6.6, 2.0, 0.0, 0.0, 20.0),
    ];
    for (k, (x, y, th, pan, tilt)) in views.into_iter().enumerate() {
        let pt = PanTilt::new(f64::to_radians(pan), f64::to_radians(tilt));
        let path = dir.join(format!("render_view{k}.png"));
        renderer
            .render(&Pose2::new(x, y, th), pt, &mut rng())
            .image
            .save(&path)?;
        println!("{}", path.display());
    }
    Ok(())
}
