//! The resource limits of every reader here, enforced where the input enters: the length
//! of a line, the size of a text file, the pixels of an image. Each is far above what a
//! real data set needs (see the constants), so only a wrong or hostile file meets one,
//! and it is refused with an error naming the file (and line) and the limit, before the
//! reader allocates for it.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use crate::DatasetError;

/// The longest line a text file may hold, in bytes, its line ending (`\n` or `\r\n`)
/// excluded: 64 KiB.
///
/// A data line of the formats here is under 200 bytes (a KITTI pose line of 12 numbers
/// is about 130, an MRCLAM line under 60), so no real file meets it. A longer line, such
/// as a file that is one endless line (`/dev/zero`), is refused with
/// [`DatasetError::LineTooLong`] after at most this many bytes of it are read, and no
/// more than this is held in memory for it.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// The largest text file a reader accepts, in bytes: 1 GiB.
///
/// MRCLAM's largest file (a robot's ground truth) is tens of MB, a KITTI `poses.txt`
/// about 0.6 MB, so no real file meets it. A regular file over it is refused from its
/// size ([`DatasetError::FileTooLarge`]) before a byte is read; a stream or a device
/// (a pipe, `/dev/urandom`) is refused once more than this many bytes have come from it.
pub const MAX_TEXT_FILE_BYTES: u64 = 1 << 30;

/// The most pixels (width × height) an image may have: 2²⁸ = 268 435 456, e.g.
/// 16384 × 16384.
///
/// A KITTI image is 1241 × 376 (0.47 Mpx), a camera's full frame tens of Mpx, so no real
/// image meets it. An image folder's `camera.toml` asking for more is
/// [`DatasetError::Malformed`], a KITTI sequence whose first image's header claims more
/// is [`DatasetError::ImageTooLarge`]; both are refused from the header, before a pixel
/// is decoded. Every later image of a sequence must have the first one's (or the
/// camera's) size, checked from its header before it is decoded.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 28;

/// The limits a [`LineReader`] enforces (the constants above, smaller in tests).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    /// [`MAX_LINE_BYTES`].
    pub(crate) line_bytes: usize,
    /// [`MAX_TEXT_FILE_BYTES`].
    pub(crate) file_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            line_bytes: MAX_LINE_BYTES,
            file_bytes: MAX_TEXT_FILE_BYTES,
        }
    }
}

/// Reads a text stream line by line within [`Limits`]: a line longer than the limit, or
/// more bytes in all than the limit, is an error naming `file` (and the line), raised as
/// soon as the limit is passed; a line's buffer never grows beyond the limit + 2 bytes.
pub(crate) struct LineReader<'a, R> {
    reader: R,
    file: &'a Path,
    limits: Limits,
    line: usize,
    total: u64,
}

impl<'a, R: BufRead> LineReader<'a, R> {
    /// A reader of `reader`, whose errors name `file`.
    pub(crate) fn new(reader: R, file: &'a Path, limits: Limits) -> Self {
        Self {
            reader,
            file,
            limits,
            line: 0,
            total: 0,
        }
    }

    /// Reads the next line into `buf` (cleared first), line ending included as it is in
    /// the stream; returns its 1-based number, or `None` at the end of the stream.
    pub(crate) fn next_line(&mut self, buf: &mut Vec<u8>) -> Result<Option<usize>, DatasetError> {
        buf.clear();
        // Room for the longest allowed line and its "\r\n".
        let cap = self.limits.line_bytes.saturating_add(2);
        let number = self.line + 1;
        loop {
            let available = match self.reader.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(DatasetError::Io {
                        path: self.file.to_path_buf(),
                        source,
                    });
                }
            };
            if available.is_empty() {
                if buf.is_empty() {
                    return Ok(None);
                }
                break;
            }
            let (ends, wanted) = match available.iter().position(|&b| b == b'\n') {
                Some(i) => (true, i + 1),
                None => (false, available.len()),
            };
            let take = wanted.min(cap - buf.len());
            buf.extend_from_slice(&available[..take]);
            self.reader.consume(take);
            self.total = self.total.saturating_add(take as u64);
            if self.total > self.limits.file_bytes {
                return Err(DatasetError::FileTooLarge {
                    path: self.file.to_path_buf(),
                    limit: self.limits.file_bytes,
                });
            }
            if ends && take == wanted {
                break;
            }
            if buf.len() >= cap {
                return Err(self.too_long(number));
            }
        }
        let mut content = buf.as_slice();
        if let Some(rest) = content.strip_suffix(b"\n") {
            content = rest.strip_suffix(b"\r").unwrap_or(rest);
        }
        if content.len() > self.limits.line_bytes {
            return Err(self.too_long(number));
        }
        self.line = number;
        Ok(Some(number))
    }

    fn too_long(&self, line: usize) -> DatasetError {
        DatasetError::LineTooLong {
            file: self.file.to_path_buf(),
            line,
            limit: self.limits.line_bytes,
        }
    }
}

/// Opens `path` for buffered reading as a text file: a missing file is
/// [`DatasetError::MissingFile`], a directory [`DatasetError::IsADirectory`], a regular
/// file larger than [`MAX_TEXT_FILE_BYTES`] [`DatasetError::FileTooLarge`] (from its
/// size, before reading); other I/O errors are [`DatasetError::Io`].
pub(crate) fn open_text(path: &Path) -> Result<BufReader<File>, DatasetError> {
    let file = open_file(path)?;
    let meta = file.metadata().map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if meta.is_file() && meta.len() > MAX_TEXT_FILE_BYTES {
        return Err(DatasetError::FileTooLarge {
            path: path.to_path_buf(),
            limit: MAX_TEXT_FILE_BYTES,
        });
    }
    Ok(BufReader::new(file))
}

/// Opens `path` for reading: a missing file is [`DatasetError::MissingFile`], a
/// directory [`DatasetError::IsADirectory`].
pub(crate) fn open_file(path: &Path) -> Result<File, DatasetError> {
    let io = |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DatasetError::MissingFile {
                path: path.to_path_buf(),
            });
        }
        Err(e) if e.kind() == std::io::ErrorKind::IsADirectory => {
            return Err(DatasetError::IsADirectory {
                path: path.to_path_buf(),
            });
        }
        Err(source) => return Err(io(source)),
    };
    // On Unix a directory opens; it fails only when read.
    if file.metadata().map_err(io)?.is_dir() {
        return Err(DatasetError::IsADirectory {
            path: path.to_path_buf(),
        });
    }
    Ok(file)
}

/// Reads the whole text file at `path` within the limits (its size, each line's length)
/// as UTF-8: for a small configuration file such as `camera.toml`.
pub(crate) fn read_text(path: &Path) -> Result<String, DatasetError> {
    let mut lines = LineReader::new(open_text(path)?, path, Limits::default());
    let mut text = String::new();
    let mut buf = Vec::new();
    while let Some(line) = lines.next_line(&mut buf)? {
        let s = std::str::from_utf8(&buf).map_err(|e| DatasetError::Malformed {
            file: path.to_path_buf(),
            line,
            reason: format!("not valid UTF-8 ({e})"),
        })?;
        text.push_str(s);
    }
    Ok(text)
}

/// Checks that `dir`, when it exists, is a directory ([`DatasetError::NotADirectory`]
/// otherwise). A missing `dir` is left to the reader of its first file, whose
/// [`DatasetError::MissingFile`] names that file.
pub(crate) fn check_dir(dir: &Path) -> Result<(), DatasetError> {
    match std::fs::metadata(dir) {
        Ok(meta) if !meta.is_dir() => Err(DatasetError::NotADirectory {
            path: dir.to_path_buf(),
        }),
        _ => Ok(()),
    }
}

/// The (width, height) an image file's header claims, read without decoding a pixel, or
/// `None` when the header cannot be read (the decoder then says why).
pub(crate) fn header_size(path: &Path) -> Option<(u32, u32)> {
    let file = open_file(path).ok()?;
    image::ImageReader::new(BufReader::new(file))
        .with_guessed_format()
        .ok()?
        .into_dimensions()
        .ok()
}

/// The (width, height) of the image at `path` from its header, refused when over
/// [`MAX_IMAGE_PIXELS`] ([`DatasetError::ImageTooLarge`]); an unreadable header is
/// [`DatasetError::Image`].
pub(crate) fn image_size(path: &Path) -> Result<(u32, u32), DatasetError> {
    let image_error = |source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    };
    let file = open_file(path)?;
    let (width, height) = image::ImageReader::new(BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| image_error(image::ImageError::IoError(e)))?
        .into_dimensions()
        .map_err(image_error)?;
    if u64::from(width) * u64::from(height) > MAX_IMAGE_PIXELS {
        return Err(DatasetError::ImageTooLarge {
            path: path.to_path_buf(),
            width,
            height,
            limit: MAX_IMAGE_PIXELS,
        });
    }
    Ok((width, height))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(
        bytes: &[u8],
        line_bytes: usize,
        file_bytes: u64,
    ) -> Result<Vec<Vec<u8>>, DatasetError> {
        let mut r = LineReader::new(
            bytes,
            Path::new("t.dat"),
            Limits {
                line_bytes,
                file_bytes,
            },
        );
        let mut out = Vec::new();
        let mut buf = Vec::new();
        while r.next_line(&mut buf)?.is_some() {
            out.push(buf.clone());
        }
        Ok(out)
    }

    #[test]
    fn lines_up_to_the_limit_pass_with_either_ending() {
        let got = lines(b"abcd\nabcd\r\nabcd", 4, 100).unwrap();
        assert_eq!(
            got,
            [b"abcd\n".to_vec(), b"abcd\r\n".to_vec(), b"abcd".to_vec()]
        );
        assert!(lines(b"", 4, 100).unwrap().is_empty());
    }

    #[test]
    fn a_line_over_the_limit_names_its_line() {
        for text in [
            &b"ab\nabcde\n"[..],
            b"ab\nabcde",
            b"ab\nabcd\r\r\n",
            b"ab\nabcdef\n",
        ] {
            match lines(text, 4, 100).unwrap_err() {
                DatasetError::LineTooLong { line, limit, file } => {
                    assert_eq!((line, limit), (2, 4), "{text:?}");
                    assert_eq!(file, Path::new("t.dat"));
                }
                other => panic!("{text:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn an_endless_line_is_refused_after_the_limit() {
        // A reader that never ends and never sends a newline, like /dev/zero.
        let mut zeros = std::io::BufReader::new(std::io::repeat(0));
        let mut r = LineReader::new(&mut zeros, Path::new("zero"), Limits::default());
        let mut buf = Vec::new();
        let e = r.next_line(&mut buf).unwrap_err();
        assert!(
            matches!(e, DatasetError::LineTooLong { line: 1, .. }),
            "{e:?}"
        );
        assert!(buf.len() <= MAX_LINE_BYTES + 2, "{}", buf.len());
        assert!(
            buf.capacity() <= 2 * (MAX_LINE_BYTES + 2),
            "{}",
            buf.capacity()
        );
    }

    #[test]
    fn a_stream_over_the_file_limit_is_refused() {
        let text = "1 2\n".repeat(30);
        assert_eq!(lines(text.as_bytes(), 10, 120).unwrap().len(), 30);
        match lines(text.as_bytes(), 10, 119).unwrap_err() {
            DatasetError::FileTooLarge { path, limit } => {
                assert_eq!((path.as_path(), limit), (Path::new("t.dat"), 119));
            }
            other => panic!("{other:?}"),
        }
    }
}
