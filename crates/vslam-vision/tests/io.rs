//! Loading images: each kind of bad file gets its own error, naming the file.

use image::{GrayImage, ImageBuffer, Luma, LumaA, Rgb, RgbImage};
use std::path::{Path, PathBuf};
use vslam_vision::{ImageSize, VisionError, check_size, load_gray};

/// A fresh directory under the system's temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("vslam-vision-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn gray(w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |i, j| Luma([(i * 13 + j * 7) as u8]))
}

/// The error's text names the file.
fn names(err: &VisionError, path: &Path) {
    let text = err.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
}

#[test]
fn a_gray_png_loads_exactly() {
    let dir = TempDir::new("ok");
    let path = dir.file("frame.png");
    let img = gray(32, 24);
    img.save(&path).unwrap();
    let back = load_gray(&path).unwrap();
    assert_eq!(back, img);
    check_size(&back, 32, 24, &path).unwrap();
}

#[test]
fn a_missing_file_is_not_found() {
    let dir = TempDir::new("missing");
    let path = dir.file("nothing-here.png");
    let err = load_gray(&path).unwrap_err();
    assert!(
        matches!(&err, VisionError::FileNotFound { path: p } if p == &path),
        "{err}"
    );
    names(&err, &path);
}

#[test]
fn a_truncated_png_is_corrupt() {
    let dir = TempDir::new("truncated");
    let path = dir.file("cut.png");
    gray(64, 48).save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Cut in the image data (after the header), and in the header itself.
    for keep in [bytes.len() * 2 / 3, 20] {
        std::fs::write(&path, &bytes[..keep]).unwrap();
        let err = load_gray(&path).unwrap_err();
        assert!(
            matches!(err, VisionError::Corrupt { .. }),
            "{keep} bytes: {err}"
        );
        names(&err, &path);
    }
    // Not an image at all.
    std::fs::write(&path, b"this is not a PNG").unwrap();
    let err = load_gray(&path).unwrap_err();
    assert!(matches!(err, VisionError::Corrupt { .. }), "{err}");
    names(&err, &path);
}

#[test]
fn colour_and_16_bit_images_are_refused_by_their_colour_type() {
    let dir = TempDir::new("colour");
    let rgb_path = dir.file("rgb.png");
    RgbImage::from_pixel(8, 8, Rgb([1, 2, 3]))
        .save(&rgb_path)
        .unwrap();
    let deep_path = dir.file("deep.png");
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(8, 8, Luma([40_000]))
        .save(&deep_path)
        .unwrap();
    let alpha_path = dir.file("alpha.png");
    ImageBuffer::<LumaA<u8>, Vec<u8>>::from_pixel(8, 8, LumaA([9, 255]))
        .save(&alpha_path)
        .unwrap();
    for (path, found) in [
        (&rgb_path, "Rgb8"),
        (&deep_path, "L16"),
        (&alpha_path, "La8"),
    ] {
        let err = load_gray(path).unwrap_err();
        assert!(
            matches!(&err, VisionError::NotGray8 { found: f, .. } if f == found),
            "{err}"
        );
        names(&err, path);
        assert!(err.to_string().contains(found), "{err}");
    }
}

#[test]
fn a_wrong_size_names_both_sizes_and_the_file() {
    let path = Path::new("/data/cam0/000123.png");
    let err = check_size(&gray(320, 240), 640, 480, path).unwrap_err();
    assert!(
        matches!(
            err,
            VisionError::WrongSize {
                expected: ImageSize {
                    width: 640,
                    height: 480
                },
                found: ImageSize {
                    width: 320,
                    height: 240
                },
                ..
            }
        ),
        "{err}"
    );
    names(&err, path);
    let text = err.to_string();
    assert!(
        text.contains("320×240") && text.contains("640×480"),
        "{text}"
    );
}

/// CRC-32 (IEEE) of PNG chunks.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut out = (data.len() as u32).to_be_bytes().to_vec();
    let body = [kind.as_slice(), data].concat();
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32(&body).to_be_bytes());
    out
}

#[test]
fn a_header_claiming_a_huge_image_is_refused_without_allocating_it() {
    // A valid 8-bit grey PNG header of 100 000 × 100 000 pixels (10 GB), then junk.
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    let png = [
        b"\x89PNG\r\n\x1a\n".to_vec(),
        chunk(b"IHDR", &ihdr),
        chunk(b"IDAT", &[0x78, 0x9c, 0, 0]),
        chunk(b"IEND", &[]),
    ]
    .concat();
    let dir = TempDir::new("huge");
    let path = dir.file("huge.png");
    std::fs::write(&path, png).unwrap();
    let err = load_gray(&path).unwrap_err();
    assert!(matches!(err, VisionError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("limit"), "{err}");
    names(&err, &path);
}
