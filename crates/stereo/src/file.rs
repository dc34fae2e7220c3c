//! Image pairs on disk: binary PGM (P5, 8-bit) files `NNNN-left.pgm` / `NNNN-right.pgm`.
//!
//! [`write_pgm`] saves a rendered or captured image (tests, operators); [`FileSource`] plays
//! a directory of pairs back as a [`StereoSource`], in the order of their numbers, looping or
//! once. Errors name the file and what is wrong with it.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::source::{check_buffers, now_ns, CaptureError, CaptureInfo, StereoSource};

/// Longest header read (comments included) before the pixels.
const MAX_HEADER: usize = 4096;

/// An 8-bit grey image, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GreyImage {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

/// What is wrong with an image file or directory (the path is in [`CaptureError::File`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FileProblem {
    /// The OS refused: `action` is `read`, `write` or `list`; `error` the OS error's text.
    #[error("cannot {action}: {error}")]
    Io { action: &'static str, error: String },
    /// [`write_pgm`] was given the wrong number of pixels.
    #[error("{len} bytes of pixels for a {width}×{height} image")]
    PixelCount {
        len: usize,
        width: usize,
        height: usize,
    },
    /// The file does not start with `P5`; `start` is what it starts with.
    #[error(
        "not a binary PGM: starts with {start:?}, expected \"P5\"{}",
        not_pgm_hint(start)
    )]
    NotBinaryPgm { start: String },
    /// A header `field` (width, height, maxval) is not where it should be; `found` is the
    /// byte there (`None`: the end of the file).
    #[error("header: {field} expected, found {}", found_text(*found))]
    HeaderField {
        field: &'static str,
        found: Option<u8>,
    },
    #[error("header: {field} is too large")]
    HeaderFieldTooLarge { field: &'static str },
    #[error("header: image is {width}×{height}")]
    EmptyImage { width: usize, height: usize },
    #[error("maxval {0}: only 8-bit images (maxval 1 … 255) are read")]
    Maxval(usize),
    #[error("header: no whitespace after maxval")]
    NoWhitespaceAfterMaxval,
    #[error("truncated: {found} of {needed} pixel bytes")]
    Truncated { found: usize, needed: usize },
    #[error("image is {width}×{height}, expected {expected_width}×{expected_height}")]
    WrongSize {
        width: usize,
        height: usize,
        expected_width: usize,
        expected_height: usize,
    },
    /// A second file for one side of pair `number`.
    #[error("pair {number} already has {}", other.display())]
    SideTwice { number: u64, other: PathBuf },
    /// One side of a pair without the other (`side` is the one missing: `left`, `right`).
    #[error("no {side} image ({} is missing)", missing.display())]
    Unpaired {
        side: &'static str,
        missing: PathBuf,
    },
    #[error("no image pairs (NNNN-left.pgm and NNNN-right.pgm)")]
    NoPairs,
}

fn not_pgm_hint(start: &str) -> &'static str {
    match start {
        "P2" => " (ASCII PGM: save as binary)",
        "P6" | "P3" => " (colour PPM: the camera is monochrome)",
        _ => "",
    }
}

fn found_text(found: Option<u8>) -> String {
    found.map_or("the end of the file".to_string(), |b| {
        format!("{:?}", char::from(b))
    })
}

fn file_error(path: &Path, problem: FileProblem) -> CaptureError {
    CaptureError::File {
        path: path.to_path_buf(),
        problem,
    }
}

/// `cannot <action>: <error>` for `path`.
fn io_error<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl Fn(std::io::Error) -> CaptureError + 'a {
    move |e| {
        file_error(
            path,
            FileProblem::Io {
                action,
                error: e.to_string(),
            },
        )
    }
}

/// Writes `pixels` (`width` × `height`, 8-bit) as a binary PGM.
pub fn write_pgm(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    pixels: &[u8],
) -> Result<(), CaptureError> {
    let path = path.as_ref();
    if pixels.len() != width * height {
        return Err(file_error(
            path,
            FileProblem::PixelCount {
                len: pixels.len(),
                width,
                height,
            },
        ));
    }
    let write = || -> std::io::Result<()> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        write!(f, "P5\n{width} {height}\n255\n")?;
        f.write_all(pixels)?;
        f.into_inner().map_err(|e| e.into_error())?.sync_all()
    };
    write().map_err(io_error(path, "write"))
}

/// Reads a binary PGM of any size.
pub fn read_pgm(path: impl AsRef<Path>) -> Result<GreyImage, CaptureError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(io_error(path, "read"))?;
    let header = parse_header(&bytes).map_err(|m| file_error(path, m))?;
    let mut pixels = vec![0; header.width * header.height];
    header
        .copy_pixels(&bytes, &mut pixels)
        .map_err(|m| file_error(path, m))?;
    Ok(GreyImage {
        width: header.width,
        height: header.height,
        pixels,
    })
}

/// Reads a binary PGM that must be `width` × `height` into `out`; `scratch` holds the file
/// (kept by the caller so a stream of images reuses its allocation).
pub fn read_pgm_into(
    path: &Path,
    width: usize,
    height: usize,
    out: &mut [u8],
    scratch: &mut Vec<u8>,
) -> Result<(), CaptureError> {
    scratch.clear();
    // Read no more than a header and the image (and one byte to see there is no more).
    let limit = (MAX_HEADER + width * height) as u64;
    std::fs::File::open(path)
        .and_then(|f| f.take(limit).read_to_end(scratch))
        .map_err(io_error(path, "read"))?;
    let header = parse_header(scratch).map_err(|m| file_error(path, m))?;
    if (header.width, header.height) != (width, height) {
        return Err(file_error(
            path,
            FileProblem::WrongSize {
                width: header.width,
                height: header.height,
                expected_width: width,
                expected_height: height,
            },
        ));
    }
    header
        .copy_pixels(scratch, out)
        .map_err(|m| file_error(path, m))
}

struct Header {
    width: usize,
    height: usize,
    maxval: usize,
    /// Where the pixels start.
    offset: usize,
}

impl Header {
    fn copy_pixels(&self, bytes: &[u8], out: &mut [u8]) -> Result<(), FileProblem> {
        let n = self.width * self.height;
        let data = &bytes[self.offset..];
        if data.len() < n {
            return Err(FileProblem::Truncated {
                found: data.len(),
                needed: n,
            });
        }
        out[..n].copy_from_slice(&data[..n]);
        if self.maxval != 255 {
            // Rescale to full 8-bit range; values above maxval are invalid, clamp them.
            for p in &mut out[..n] {
                *p = ((usize::from(*p).min(self.maxval) * 255 + self.maxval / 2) / self.maxval)
                    as u8;
            }
        }
        Ok(())
    }
}

/// Parses "P5 <ws> width <ws> height <ws> maxval <one ws>", with `#` comments in the
/// whitespace (the Netpbm format).
fn parse_header(bytes: &[u8]) -> Result<Header, FileProblem> {
    if bytes.len() < 2 || &bytes[..2] != b"P5" {
        let start = String::from_utf8_lossy(&bytes[..bytes.len().min(2)]).into_owned();
        return Err(FileProblem::NotBinaryPgm { start });
    }
    let mut at = 2;
    let mut field = |field: &'static str| -> Result<usize, FileProblem> {
        let start_ws = at;
        loop {
            match bytes.get(at) {
                Some(b'#') => {
                    while bytes.get(at).is_some_and(|&b| b != b'\n') {
                        at += 1;
                    }
                }
                Some(b) if b.is_ascii_whitespace() => at += 1,
                _ => break,
            }
        }
        let digits = bytes[at..]
            .iter()
            .take_while(|b| b.is_ascii_digit())
            .count();
        let text = &bytes[at..at + digits];
        if at == start_ws || digits == 0 {
            return Err(FileProblem::HeaderField {
                field,
                found: bytes.get(at).copied(),
            });
        }
        at += digits;
        std::str::from_utf8(text)
            .ok()
            .and_then(|t| t.parse().ok())
            .ok_or(FileProblem::HeaderFieldTooLarge { field })
    };
    let width = field("width")?;
    let height = field("height")?;
    let maxval = field("maxval")?;
    if width == 0 || height == 0 {
        return Err(FileProblem::EmptyImage { width, height });
    }
    if !(1..=255).contains(&maxval) {
        return Err(FileProblem::Maxval(maxval));
    }
    match bytes.get(at) {
        Some(b) if b.is_ascii_whitespace() => Ok(Header {
            width,
            height,
            maxval,
            offset: at + 1,
        }),
        _ => Err(FileProblem::NoWhitespaceAfterMaxval),
    }
}

/// What a [`FileSource`] does after its last pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Playback {
    /// Start again with the first pair.
    #[default]
    Loop,
    /// Report [`CaptureError::Ended`].
    Once,
}

/// The file names of pair `number` in `dir`: `NNNN-left.pgm`, `NNNN-right.pgm`.
pub fn pair_paths(dir: impl AsRef<Path>, number: u64) -> (PathBuf, PathBuf) {
    let dir = dir.as_ref();
    (
        dir.join(format!("{number:04}-left.pgm")),
        dir.join(format!("{number:04}-right.pgm")),
    )
}

/// Writes a stereo pair as pair `number` in `dir`.
pub fn write_pair(
    dir: impl AsRef<Path>,
    number: u64,
    width: usize,
    height: usize,
    left: &[u8],
    right: &[u8],
) -> Result<(), CaptureError> {
    let (l, r) = pair_paths(dir, number);
    write_pgm(l, width, height, left)?;
    write_pgm(r, width, height, right)
}

/// One pair of files.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Pair {
    number: u64,
    left: PathBuf,
    right: PathBuf,
}

/// A [`StereoSource`] playing back a directory of PGM pairs.
#[derive(Debug)]
pub struct FileSource {
    pairs: Vec<Pair>,
    next: usize,
    playback: Playback,
    width: usize,
    height: usize,
    scratch: Vec<u8>,
}

impl FileSource {
    /// Finds the pairs in `dir` (other files are ignored); every image must be
    /// `width` × `height` (checked as each is read).
    pub fn open(
        dir: impl AsRef<Path>,
        playback: Playback,
        width: usize,
        height: usize,
    ) -> Result<Self, CaptureError> {
        let dir = dir.as_ref();
        let entries = std::fs::read_dir(dir).map_err(io_error(dir, "list"))?;
        // number → (left, right)
        let mut found: BTreeMap<u64, [Option<PathBuf>; 2]> = BTreeMap::new();
        for entry in entries {
            let entry = entry.map_err(io_error(dir, "list"))?;
            let name = entry.file_name();
            let Some((number, side)) = name.to_str().and_then(parse_pair_name) else {
                continue;
            };
            let slot = &mut found.entry(number).or_default()[side];
            if let Some(other) = slot {
                return Err(file_error(
                    &entry.path(),
                    FileProblem::SideTwice {
                        number,
                        other: other.clone(),
                    },
                ));
            }
            *slot = Some(entry.path());
        }
        let mut pairs = Vec::with_capacity(found.len());
        for (number, [left, right]) in found {
            let (left, right) = match (left, right) {
                (Some(l), Some(r)) => (l, r),
                (Some(l), None) => {
                    let missing = pair_paths(dir, number).1;
                    return Err(file_error(
                        &l,
                        FileProblem::Unpaired {
                            side: "right",
                            missing,
                        },
                    ));
                }
                (None, Some(r)) => {
                    let missing = pair_paths(dir, number).0;
                    return Err(file_error(
                        &r,
                        FileProblem::Unpaired {
                            side: "left",
                            missing,
                        },
                    ));
                }
                (None, None) => unreachable!("an entry is made with one side"),
            };
            pairs.push(Pair {
                number,
                left,
                right,
            });
        }
        if pairs.is_empty() {
            return Err(file_error(dir, FileProblem::NoPairs));
        }
        Ok(Self {
            pairs,
            next: 0,
            playback,
            width,
            height,
            scratch: Vec::new(),
        })
    }

    /// How many pairs the directory holds.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

/// "0012-left.pgm" → (12, 0); "0012-right.pgm" → (12, 1).
fn parse_pair_name(name: &str) -> Option<(u64, usize)> {
    let (digits, rest) = name.split_once('-')?;
    let side = match rest {
        "left.pgm" => 0,
        "right.pgm" => 1,
        _ => return None,
    };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((digits.parse().ok()?, side))
}

impl StereoSource for FileSource {
    /// The next pair. A bad file is reported and skipped: the next call reads the next pair.
    fn capture(&mut self, left: &mut [u8], right: &mut [u8]) -> Result<CaptureInfo, CaptureError> {
        check_buffers(left, right, self.width * self.height)?;
        if self.next == self.pairs.len() {
            match self.playback {
                Playback::Once => {
                    return Err(CaptureError::Ended {
                        pairs: self.pairs.len(),
                    })
                }
                Playback::Loop => self.next = 0,
            }
        }
        let pair = &self.pairs[self.next];
        self.next += 1;
        let stamp_ns = now_ns();
        let (w, h) = (self.width, self.height);
        read_pgm_into(&pair.left, w, h, left, &mut self.scratch)?;
        read_pgm_into(&pair.right, w, h, right, &mut self.scratch)?;
        Ok(CaptureInfo {
            frame: pair.number,
            stamp_ns,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hmctr-stereo-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn pattern(w: usize, h: usize, salt: u8) -> Vec<u8> {
        (0..w * h)
            .map(|i| (i as u8).wrapping_mul(31).wrapping_add(salt))
            .collect()
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = temp_dir("round-trip");
        let img = pattern(7, 5, 3);
        let path = dir.join("a.pgm");
        write_pgm(&path, 7, 5, &img).unwrap();
        let back = read_pgm(&path).unwrap();
        assert_eq!((back.width, back.height), (7, 5));
        assert_eq!(back.pixels, img);
        // The bytes are a standard P5 file.
        let raw = std::fs::read(&path).unwrap();
        assert!(raw.starts_with(b"P5\n7 5\n255\n"));
        assert_eq!(raw.len(), 11 + 35);
    }

    #[test]
    fn headers_with_comments_and_small_maxval_are_read() {
        let dir = temp_dir("comments");
        let path = dir.join("c.pgm");
        let mut bytes = b"P5 # made by hand\n# another\n2\t2\r\n15\n".to_vec();
        bytes.extend([0, 15, 5, 20]);
        std::fs::write(&path, &bytes).unwrap();
        let img = read_pgm(&path).unwrap();
        // Scaled from 0…15 to 0…255; above maxval clamps.
        assert_eq!(img.pixels, vec![0, 255, 85, 255]);
    }

    fn error_of(bytes: &[u8], w: usize, h: usize) -> String {
        let dir = temp_dir("errors");
        let path = dir.join("bad.pgm");
        std::fs::write(&path, bytes).unwrap();
        let mut out = vec![0; w * h];
        let e = read_pgm_into(&path, w, h, &mut out, &mut Vec::new()).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("bad.pgm"), "names the file: {text}");
        text
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let mut ascii = b"P2\n2 2\n255\n".to_vec();
        ascii.extend(b"0 1 2 3\n");
        let e = error_of(&ascii, 2, 2);
        assert!(
            e.contains("not a binary PGM") && e.contains("\"P2\""),
            "{e}"
        );

        let mut wide = b"P5\n641 480\n255\n".to_vec();
        wide.resize(wide.len() + 641 * 480, 7);
        let e = error_of(&wide, 640, 480);
        assert!(e.contains("image is 641×480, expected 640×480"), "{e}");

        let mut short = b"P5\n640 480\n255\n".to_vec();
        short.resize(short.len() + 640 * 480 - 1, 7);
        let e = error_of(&short, 640, 480);
        assert!(e.contains("truncated: 307199 of 307200 pixel bytes"), "{e}");

        let e = error_of(b"P5\n2 2\n65535\n\0\0\0\0\0\0\0\0", 2, 2);
        assert!(e.contains("maxval 65535"), "{e}");

        let e = error_of(b"P5\n2 x\n255\n\0\0\0\0", 2, 2);
        assert!(e.contains("height expected, found 'x'"), "{e}");

        let e = error_of(b"P5\n2 2\n255", 2, 2);
        assert!(e.contains("no whitespace after maxval"), "{e}");

        let e = error_of(b"", 2, 2);
        assert!(e.contains("not a binary PGM"), "{e}");

        let missing = read_pgm(temp_dir("missing").join("none.pgm")).unwrap_err();
        assert!(
            missing.to_string().contains("none.pgm: cannot read"),
            "{missing}"
        );
    }

    #[test]
    fn file_source_plays_pairs_in_order_and_loops() {
        let dir = temp_dir("loop");
        let (w, h) = (6, 4);
        // Written out of order, with a gap and an unrelated file.
        for n in [7u64, 2, 3] {
            write_pair(
                &dir,
                n,
                w,
                h,
                &pattern(w, h, n as u8),
                &pattern(w, h, 100 + n as u8),
            )
            .unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
        let mut src = FileSource::open(&dir, Playback::Loop, w, h).unwrap();
        assert_eq!(src.len(), 3);
        let (mut l, mut r) = (vec![0; w * h], vec![0; w * h]);
        let mut seen = Vec::new();
        for _ in 0..5 {
            let info = src.capture(&mut l, &mut r).unwrap();
            assert_eq!(l, pattern(w, h, info.frame as u8));
            assert_eq!(r, pattern(w, h, 100 + info.frame as u8));
            assert!(info.stamp_ns > 0);
            seen.push(info.frame);
        }
        assert_eq!(seen, [2, 3, 7, 2, 3]);
    }

    #[test]
    fn file_source_once_ends_and_reports_bad_pairs() {
        let dir = temp_dir("once");
        let (w, h) = (4, 3);
        write_pair(&dir, 0, w, h, &pattern(w, h, 0), &pattern(w, h, 1)).unwrap();
        // Pair 1's right image is the wrong size.
        write_pair(&dir, 1, w, h, &pattern(w, h, 0), &pattern(w, h, 1)).unwrap();
        write_pgm(pair_paths(&dir, 1).1, w + 1, h, &pattern(w + 1, h, 1)).unwrap();
        let mut src = FileSource::open(&dir, Playback::Once, w, h).unwrap();
        let (mut l, mut r) = (vec![0; w * h], vec![0; w * h]);
        assert_eq!(src.capture(&mut l, &mut r).unwrap().frame, 0);
        let e = src.capture(&mut l, &mut r).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("0001-right.pgm") && text.contains("image is 5×3, expected 4×3"),
            "{text}"
        );
        assert_eq!(
            src.capture(&mut l, &mut r),
            Err(CaptureError::Ended { pairs: 2 })
        );
        // Buffers of the wrong size are refused before any file is read.
        let e = src.capture(&mut l[1..], &mut r).unwrap_err();
        assert_eq!(
            e,
            CaptureError::Buffer {
                which: "left",
                len: w * h - 1,
                expected: w * h
            }
        );
    }

    #[test]
    fn file_source_directory_errors() {
        let dir = temp_dir("lonely");
        let e = FileSource::open(&dir, Playback::Loop, 4, 3).unwrap_err();
        assert!(e.to_string().contains("no image pairs"), "{e}");
        write_pgm(pair_paths(&dir, 4).0, 4, 3, &pattern(4, 3, 0)).unwrap();
        let e = FileSource::open(&dir, Playback::Loop, 4, 3).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("0004-left.pgm: no right image")
                && text.contains("0004-right.pgm is missing"),
            "{text}"
        );
        write_pgm(pair_paths(&dir, 4).1, 4, 3, &pattern(4, 3, 0)).unwrap();
        write_pgm(dir.join("4-left.pgm"), 4, 3, &pattern(4, 3, 0)).unwrap();
        let e = FileSource::open(&dir, Playback::Loop, 4, 3).unwrap_err();
        assert!(e.to_string().contains("pair 4 already has"), "{e}");
        let e = FileSource::open(dir.join("absent"), Playback::Loop, 4, 3).unwrap_err();
        assert!(e.to_string().contains("cannot list"), "{e}");
    }

    #[test]
    fn playback_reads_from_config_text() {
        #[derive(Deserialize)]
        struct C {
            at_end: Playback,
        }
        let c: C = toml::from_str("at_end = \"once\"").unwrap();
        assert_eq!(c.at_end, Playback::Once);
        assert!(toml::from_str::<C>("at_end = \"rewind\"").is_err());
    }
}
