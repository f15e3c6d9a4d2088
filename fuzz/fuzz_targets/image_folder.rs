//! Fuzzes the image folder reader: `ImageFolder::load` on a folder whose text files
//! (`camera.toml`, `frames.txt`, `odometry.txt`, the optional `truth.tum`) and one PNG
//! (`0000.png`) come from the input, then its `ImageFolderSource` through every frame:
//! decoding the image, checking its size, and the front end measuring it.
//!
//! Input: the four text files and the PNG in that order, separated by NUL bytes (the PNG
//! last, so it may hold NULs itself; an empty truth part means no `truth.tum`). The
//! folder is a directory of this process under the system's temporary directory,
//! rewritten for every input.
//!
//! The reader may refuse the folder with an error, never panic. A folder it accepts must
//! have frames in strictly increasing time with finite pan–tilt angles and odometry in
//! non-decreasing time; its source must give one step per frame, at the frame's time,
//! with a non-negative interval, skipping (with `skip_bad_frames`) rather than failing
//! on an image it cannot use, and measuring finite pixels.
//!
//! Bounds of the harness, not of the reader: images must be inside the folder (an
//! accepted folder whose `frames.txt` names a file elsewhere is not stepped through, so
//! the fuzzer never reads files outside its own directory), a PNG whose header claims
//! more than 2¹⁶ pixels is not written (decoding a huge image only costs time), and the
//! front end runs only for a camera of at most 2¹⁶ pixels.

#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use vslam_datasets::{ImageFolder, ImageFolderSource};
use vslam_geometry::{PanTilt, Pose2};
use vslam_map::{MapError, PredictedObservation, Predictor, StepSource};
use vslam_vision::FrontEndOptions;

/// The most pixels an image (or the camera) may have for the harness to decode it.
const MAX_PIXELS: u64 = 1 << 16;

/// A map with no landmarks: the front end gets no predictions, only the pose.
struct EmptyMap(Pose2);

impl Predictor<PanTilt, 2> for EmptyMap {
    fn predict(&self, _: &PanTilt) -> Result<Vec<PredictedObservation<2>>, MapError> {
        Ok(Vec::new())
    }

    fn pose(&self) -> Result<Pose2, MapError> {
        Ok(self.0)
    }
}

fn folder() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir =
            std::env::temp_dir().join(format!("vslam-fuzz-image-folder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("the fuzz folder can be created");
        dir
    })
}

/// The (width, height) a PNG's header claims, if it has one.
fn png_size(png: &[u8]) -> Option<(u64, u64)> {
    if png.len() < 24 || &png[..8] != b"\x89PNG\r\n\x1a\n" {
        return None;
    }
    let be = |at: usize| u64::from(u32::from_be_bytes(png[at..at + 4].try_into().unwrap()));
    Some((be(16), be(20)))
}

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::write(dir.join(name), bytes).expect("the fuzz folder is writable");
}

fuzz_target!(|data: &[u8]| {
    let mut parts = data.splitn(5, |&b| b == 0);
    let mut next = || parts.next().unwrap_or(&[]);
    let (camera, frames, odometry, truth, png) = (next(), next(), next(), next(), next());
    if png_size(png).is_some_and(|(w, h)| w * h > MAX_PIXELS) {
        return;
    }
    let dir = folder();
    write(dir, "camera.toml", camera);
    write(dir, "frames.txt", frames);
    write(dir, "odometry.txt", odometry);
    write(dir, "0000.png", png);
    if truth.is_empty() {
        let _ = std::fs::remove_file(dir.join("truth.tum"));
    } else {
        write(dir, "truth.tum", truth);
    }

    let Ok(loaded) = ImageFolder::load(dir) else {
        return;
    };
    assert!(!loaded.frames.is_empty());
    for w in loaded.frames.windows(2) {
        assert!(w[1].t > w[0].t, "frame times increase strictly");
    }
    for f in &loaded.frames {
        assert!(f.t.is_finite() && f.pan_tilt.pan.is_finite() && f.pan_tilt.tilt.is_finite());
    }
    assert!(loaded.odometry.windows(2).all(|w| w[1].t >= w[0].t));
    if loaded.frames.iter().any(|f| f.image.parent() != Some(dir)) {
        return;
    }
    let camera = loaded.camera;
    let small = u64::from(camera.width) * u64::from(camera.height) <= MAX_PIXELS;
    let frames: Vec<f64> = loaded.frames.iter().map(|f| f.t).collect();
    let Ok(mut source) = ImageFolderSource::new(loaded, FrontEndOptions::default(), true) else {
        return;
    };
    let mut given = 0;
    loop {
        let mut step = match source.next_step(None) {
            Ok(Some(step)) => step,
            Ok(None) => break,
            Err(e) => panic!("with skip_bad_frames a frame is skipped, not an error: {e}"),
        };
        assert_eq!(step.t, frames[given], "the step is at its frame's time");
        assert!(step.dt >= 0.0, "dt {}", step.dt);
        given += 1;
        if !small {
            continue;
        }
        let predictor = EmptyMap(step.truth.unwrap_or_default());
        if source.measure(&mut step, &predictor).is_ok() {
            for m in &step.measurements {
                assert!(m.z.iter().all(|v| v.is_finite()), "pixel {:?}", m.z);
            }
        }
        let _ = source.ended_features();
    }
    assert_eq!(given, frames.len(), "one step per frame");
    for s in source.skipped() {
        assert!(s.index < frames.len());
    }
});
