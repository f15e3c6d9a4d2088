//! Loading camera images: 8-bit grayscale PNG files, refused (never converted) when they
//! are anything else, with errors that name the file.

use crate::error::{ImageSize, VisionError};
use image::{ExtendedColorType, GrayImage, ImageDecoder, ImageReader};
use std::path::Path;

/// Reads an 8-bit grayscale image (PNG, or another format the `image` crate was built
/// with, recognized by content).
///
/// The colour type is checked from the header, before decoding: an RGB, RGBA, grey +
/// alpha or 16-bit image is refused with [`VisionError::NotGray8`] naming what was found
/// (e.g. `Rgb8`, `L16`), rather than converted: a silent conversion would hide a wrong
/// file or camera setting. (The PNG decoder reports a palette image as the RGB it expands
/// to, and expands 1-, 2- and 4-bit grey losslessly to 8 bits, which is accepted.)
///
/// Errors, each naming the path: [`VisionError::FileNotFound`], [`VisionError::Read`]
/// (any other I/O error when opening), [`VisionError::Corrupt`] (not an image, truncated,
/// otherwise undecodable, or claiming more than 512 MiB of pixels),
/// [`VisionError::NotGray8`].
pub fn load_gray(path: impl AsRef<Path>) -> Result<GrayImage, VisionError> {
    let path = path.as_ref();
    let reader = ImageReader::open(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => VisionError::FileNotFound {
            path: path.to_path_buf(),
        },
        _ => VisionError::Read {
            path: path.to_path_buf(),
            source,
        },
    })?;
    let corrupt = |e: &dyn std::fmt::Display| VisionError::Corrupt {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let reader = reader.with_guessed_format().map_err(|e| corrupt(&e))?;
    let decoder = reader.into_decoder().map_err(|e| corrupt(&e))?;
    let found = decoder.original_color_type();
    if found != ExtendedColorType::L8 {
        return Err(VisionError::NotGray8 {
            path: path.to_path_buf(),
            found: format!("{found:?}"),
        });
    }
    let (width, height) = decoder.dimensions();
    // The header's size is not trusted: the image crate's default limit (512 MiB) bounds
    // the allocation.
    let bytes = decoder.total_bytes();
    image::Limits::default()
        .reserve(bytes)
        .map_err(|e| corrupt(&e))?;
    let len = usize::try_from(bytes).map_err(|e| corrupt(&e))?;
    let mut buf = vec![0u8; len];
    decoder.read_image(&mut buf).map_err(|e| corrupt(&e))?;
    GrayImage::from_raw(width, height, buf).ok_or_else(|| VisionError::Corrupt {
        path: path.to_path_buf(),
        message: format!("the decoder's buffer does not hold {width}×{height} pixels"),
    })
}

/// Checks that an image loaded from `path` has the expected size (the camera's).
///
/// Errors: [`VisionError::WrongSize`], naming the path and both sizes.
pub fn check_size(
    img: &GrayImage,
    width: u32,
    height: u32,
    path: impl AsRef<Path>,
) -> Result<(), VisionError> {
    let found = ImageSize {
        width: img.width(),
        height: img.height(),
    };
    let expected = ImageSize { width, height };
    if found == expected {
        Ok(())
    } else {
        Err(VisionError::WrongSize {
            path: path.as_ref().to_path_buf(),
            expected,
            found,
        })
    }
}
