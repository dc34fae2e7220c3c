//! PLY files (Turk 1994), the exchange format of MeshLab, CloudCompare and Open3D: binary
//! little endian, vertices as `float x y z nx ny nz`, faces as `list uchar int
//! vertex_indices`. The reader takes back what the writers write (and the same layout from
//! elsewhere), with an error naming what is wrong otherwise.
//!
//! Functions take a `Write` or a `Read` and never open files; wrap files in `BufWriter` /
//! `BufReader` (the reader reads the header a byte at a time so that it never consumes
//! bytes past the file's end).

use std::io::{self, Read, Write};

use nalgebra::{Point3, Unit, Vector3};

use crate::Mesh;

/// Why a PLY file cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("PLY i/o: {0}")]
    Io(#[from] io::Error),
    #[error("not a PLY file: it does not start with the line \"ply\"")]
    NotPly,
    #[error("PLY header line {line}: {reason}")]
    Header { line: usize, reason: String },
    #[error("PLY layout not supported: {0}")]
    Unsupported(String),
    #[error("PLY file ends inside its {0}")]
    Truncated(&'static str),
    #[error("PLY data: {0}")]
    Data(String),
    #[error("{vertices} vertices but {normals} normals")]
    LengthMismatch { vertices: usize, normals: usize },
    #[error("triangle {triangle} uses vertex {index}, past the {vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertices: usize,
    },
}

/// Bytes of one vertex record and of one triangle record.
const VERTEX_BYTES: usize = 24;
const FACE_BYTES: usize = 13;
/// Records converted per write or read call.
const CHUNK: usize = 4096;
/// A header longer than this is not one of ours (nor anyone's).
const MAX_HEADER_BYTES: usize = 64 << 10;

/// Writes `mesh` with its normals and triangles.
pub fn write_mesh(mesh: &Mesh, out: &mut impl Write) -> Result<(), PlyError> {
    let vertices = mesh.vertices.len();
    for (triangle, t) in mesh.triangles.iter().enumerate() {
        // Indices are written as int: they must also fit in i32.
        if let Some(&index) = t
            .iter()
            .find(|&&i| i as usize >= vertices || i > i32::MAX as u32)
        {
            return Err(PlyError::IndexOutOfRange {
                triangle,
                index,
                vertices,
            });
        }
    }
    write_vertices(
        &mesh.vertices,
        &mesh.normals,
        Some(mesh.triangles.len()),
        out,
    )?;
    let mut buf = Vec::with_capacity(CHUNK * FACE_BYTES);
    for chunk in mesh.triangles.chunks(CHUNK) {
        buf.clear();
        for t in chunk {
            buf.push(3);
            for i in t {
                buf.extend_from_slice(&(*i as i32).to_le_bytes());
            }
        }
        out.write_all(&buf)?;
    }
    Ok(())
}

/// Writes oriented points (no faces), e.g. a range image's points for another tool.
pub fn write_points(
    points: &[Point3<f32>],
    normals: &[Unit<Vector3<f32>>],
    out: &mut impl Write,
) -> Result<(), PlyError> {
    write_vertices(points, normals, None, out)
}

fn write_vertices(
    points: &[Point3<f32>],
    normals: &[Unit<Vector3<f32>>],
    faces: Option<usize>,
    out: &mut impl Write,
) -> Result<(), PlyError> {
    if points.len() != normals.len() {
        return Err(PlyError::LengthMismatch {
            vertices: points.len(),
            normals: normals.len(),
        });
    }
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment hmctr-surface\nelement vertex {}\n",
        points.len()
    );
    for p in ["x", "y", "z", "nx", "ny", "nz"] {
        header += &format!("property float {p}\n");
    }
    if let Some(faces) = faces {
        header += &format!("element face {faces}\nproperty list uchar int vertex_indices\n");
    }
    header += "end_header\n";
    out.write_all(header.as_bytes())?;
    let mut buf = Vec::with_capacity(CHUNK * VERTEX_BYTES);
    for (ps, ns) in points.chunks(CHUNK).zip(normals.chunks(CHUNK)) {
        buf.clear();
        for (p, n) in ps.iter().zip(ns) {
            for v in p.coords.iter().chain(n.iter()) {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.write_all(&buf)?;
    }
    Ok(())
}

/// The layout a header declares: vertex count, face count, whether face indices are
/// unsigned.
struct Layout {
    vertices: usize,
    faces: usize,
    unsigned_indices: bool,
}

/// Reads a mesh in the layout [`write_mesh`] writes; a file without a face element (from
/// [`write_points`]) gives a mesh without triangles.
pub fn read_mesh(input: &mut impl Read) -> Result<Mesh, PlyError> {
    let layout = read_header(input)?;
    let mut mesh = Mesh::default();
    // Counts come from the file: reserve little up front, grow as data really arrives.
    mesh.vertices.reserve(layout.vertices.min(1 << 20));
    mesh.normals.reserve(layout.vertices.min(1 << 20));
    let mut buf = vec![0u8; CHUNK * VERTEX_BYTES];
    let mut left = layout.vertices;
    while left > 0 {
        let n = left.min(CHUNK);
        read_body(input, &mut buf[..n * VERTEX_BYTES], "vertices")?;
        for record in buf[..n * VERTEX_BYTES].chunks_exact(VERTEX_BYTES) {
            let f = |k: usize| {
                let b = &record[4 * k..4 * k + 4];
                f32::from_le_bytes([b[0], b[1], b[2], b[3]])
            };
            let normal = Vector3::new(f(3), f(4), f(5));
            let length = normal.norm();
            if !(length > 0.0 && length.is_finite()) {
                let vertex = mesh.vertices.len();
                return Err(PlyError::Data(format!("vertex {vertex} has no normal")));
            }
            mesh.vertices.push(Point3::new(f(0), f(1), f(2)));
            // Keep our own unit normals bit for bit; scale anyone else's.
            mesh.normals.push(if (length - 1.0).abs() < 1e-4 {
                Unit::new_unchecked(normal)
            } else {
                Unit::new_normalize(normal)
            });
        }
        left -= n;
    }
    mesh.triangles.reserve(layout.faces.min(1 << 20));
    let mut buf = vec![0u8; CHUNK * FACE_BYTES];
    let mut left = layout.faces;
    while left > 0 {
        let n = left.min(CHUNK);
        read_body(input, &mut buf[..n * FACE_BYTES], "faces")?;
        for record in buf[..n * FACE_BYTES].chunks_exact(FACE_BYTES) {
            let triangle = mesh.triangles.len();
            if record[0] != 3 {
                return Err(PlyError::Data(format!(
                    "face {triangle} has {} vertices; only triangles are read",
                    record[0]
                )));
            }
            let mut t = [0u32; 3];
            for (k, slot) in t.iter_mut().enumerate() {
                let b = &record[1 + 4 * k..5 + 4 * k];
                let bytes = [b[0], b[1], b[2], b[3]];
                let index = if layout.unsigned_indices {
                    u32::from_le_bytes(bytes)
                } else {
                    // A negative int is out of range whatever it means.
                    u32::try_from(i32::from_le_bytes(bytes)).unwrap_or(u32::MAX)
                };
                if index as usize >= layout.vertices {
                    return Err(PlyError::IndexOutOfRange {
                        triangle,
                        index,
                        vertices: layout.vertices,
                    });
                }
                *slot = index;
            }
            mesh.triangles.push(t);
        }
        left -= n;
    }
    Ok(mesh)
}

fn read_body(input: &mut impl Read, buf: &mut [u8], what: &'static str) -> Result<(), PlyError> {
    input.read_exact(buf).map_err(|e| match e.kind() {
        io::ErrorKind::UnexpectedEof => PlyError::Truncated(what),
        _ => PlyError::Io(e),
    })
}

fn read_header(input: &mut impl Read) -> Result<Layout, PlyError> {
    let mut read = 0;
    let mut next_line = || -> Result<String, PlyError> {
        let mut line = Vec::new();
        let mut byte = [0u8];
        loop {
            if read >= MAX_HEADER_BYTES {
                return Err(PlyError::Unsupported(format!(
                    "header longer than {MAX_HEADER_BYTES} bytes"
                )));
            }
            input.read_exact(&mut byte).map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => PlyError::Truncated("header"),
                _ => PlyError::Io(e),
            })?;
            read += 1;
            match byte[0] {
                b'\n' => break,
                b => line.push(b),
            }
        }
        let line = String::from_utf8(line).unwrap_or_default();
        Ok(line.trim_end_matches('\r').to_string())
    };
    if next_line()? != "ply" {
        return Err(PlyError::NotPly);
    }
    // Elements in order: name, count, properties (each as its words after "property").
    let mut elements: Vec<(String, usize, Vec<Vec<String>>)> = Vec::new();
    let mut format = None;
    for line_no in 2.. {
        let line = next_line()?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = |reason: &str| PlyError::Header {
            line: line_no,
            reason: format!("{reason}: \"{line}\""),
        };
        match words.as_slice() {
            ["end_header"] => break,
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, version] => format = Some((kind.to_string(), version.to_string())),
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| bad("element count is not a number"))?;
                elements.push((name.to_string(), count, Vec::new()));
            }
            ["property", rest @ ..] if !rest.is_empty() => elements
                .last_mut()
                .ok_or_else(|| bad("property before any element"))?
                .2
                .push(rest.iter().map(|w| w.to_string()).collect()),
            _ => return Err(bad("not a header line")),
        }
    }
    match format {
        Some((kind, version)) if kind == "binary_little_endian" && version == "1.0" => {}
        Some((kind, version)) => {
            return Err(PlyError::Unsupported(format!("format {kind} {version}")));
        }
        None => return Err(PlyError::Unsupported("header has no format line".into())),
    }
    let mut elements = elements.into_iter();
    let Some((name, vertices, properties)) = elements.next() else {
        return Err(PlyError::Unsupported("no vertex element".into()));
    };
    let expected: Vec<Vec<String>> = ["x", "y", "z", "nx", "ny", "nz"]
        .iter()
        .map(|p| vec!["float".to_string(), p.to_string()])
        .collect();
    let float32 = |p: &Vec<String>| {
        let mut p = p.clone();
        if p.first().is_some_and(|t| t == "float32") {
            p[0] = "float".into();
        }
        p
    };
    if name != "vertex" || properties.iter().map(float32).collect::<Vec<_>>() != expected {
        return Err(PlyError::Unsupported(format!(
            "the first element must be \"vertex\" with float x y z nx ny nz, not \"{name}\" with {properties:?}"
        )));
    }
    let (faces, unsigned_indices) = match elements.next() {
        None => (0, false),
        Some((name, count, properties)) => {
            let words: Vec<Vec<&str>> = properties
                .iter()
                .map(|p| p.iter().map(String::as_str).collect())
                .collect();
            let unsigned = match words.as_slice() {
                [p] if name == "face" => match p.as_slice() {
                    ["list", "uchar" | "uint8", index, "vertex_indices" | "vertex_index"] => {
                        match *index {
                            "int" | "int32" => Some(false),
                            "uint" | "uint32" => Some(true),
                            _ => None,
                        }
                    }
                    _ => None,
                },
                _ => None,
            };
            let unsigned = unsigned.ok_or_else(|| {
                PlyError::Unsupported(format!(
                    "the second element must be \"face\" with list uchar int vertex_indices, not \"{name}\" with {properties:?}"
                ))
            })?;
            (count, unsigned)
        }
    };
    if let Some((name, ..)) = elements.next() {
        return Err(PlyError::Unsupported(format!("a third element \"{name}\"")));
    }
    if vertices > u32::MAX as usize {
        return Err(PlyError::Unsupported(format!("{vertices} vertices")));
    }
    Ok(Layout {
        vertices,
        faces,
        unsigned_indices,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pyramid() -> Mesh {
        Mesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(0.25, 0.25, -0.5),
            ],
            normals: [
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.6, 0.0, -0.8],
            ]
            .map(|n| Unit::new_normalize(Vector3::from(n)))
            .to_vec(),
            triangles: vec![[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]],
        }
    }

    fn bytes_of(mesh: &Mesh) -> Vec<u8> {
        let mut out = Vec::new();
        write_mesh(mesh, &mut out).unwrap();
        out
    }

    /// A file with this header text and `body` after it.
    fn file(header: &str, body: &[u8]) -> Vec<u8> {
        let mut f = header.as_bytes().to_vec();
        f.extend_from_slice(body);
        f
    }

    const HEADER: &str = "ply\nformat binary_little_endian 1.0\ncomment hmctr-surface\n\
        element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        property float nx\nproperty float ny\nproperty float nz\n\
        element face 4\nproperty list uchar int vertex_indices\nend_header\n";

    #[test]
    fn the_mesh_file_has_the_documented_layout() {
        let bytes = bytes_of(&pyramid());
        assert!(bytes.starts_with(HEADER.as_bytes()));
        assert_eq!(bytes.len(), HEADER.len() + 4 * 24 + 4 * 13);
        // The fourth vertex's x and the second face, as laid out by hand.
        let v3 = HEADER.len() + 3 * 24;
        assert_eq!(&bytes[v3..v3 + 4], &0.25f32.to_le_bytes());
        let f1 = HEADER.len() + 4 * 24 + 13;
        assert_eq!(bytes[f1], 3);
        assert_eq!(
            &bytes[f1 + 1..f1 + 13],
            &[0, 0, 0, 0, 3, 0, 0, 0, 1, 0, 0, 0]
        );
    }

    #[test]
    fn meshes_and_points_round_trip_exactly() {
        let mesh = pyramid();
        assert_eq!(read_mesh(&mut bytes_of(&mesh).as_slice()).unwrap(), mesh);
        assert_eq!(
            read_mesh(&mut bytes_of(&Mesh::default()).as_slice()).unwrap(),
            Mesh::default()
        );
        let mut out = Vec::new();
        write_points(&mesh.vertices, &mesh.normals, &mut out).unwrap();
        let points = read_mesh(&mut out.as_slice()).unwrap();
        assert_eq!(points.vertices, mesh.vertices);
        assert_eq!(points.normals, mesh.normals);
        assert!(points.triangles.is_empty());
        // Nothing is read past the file: what follows stays in the stream.
        let mut two = bytes_of(&mesh);
        two.extend_from_slice(b"after");
        let mut rest = two.as_slice();
        read_mesh(&mut rest).unwrap();
        assert_eq!(rest, b"after");
    }

    #[test]
    fn writing_refuses_inconsistent_meshes() {
        let mut m = pyramid();
        m.normals.pop();
        assert!(matches!(
            write_mesh(&m, &mut Vec::new()),
            Err(PlyError::LengthMismatch {
                vertices: 4,
                normals: 3
            })
        ));
        let mut m = pyramid();
        m.triangles[2][1] = 4;
        assert!(matches!(
            write_mesh(&m, &mut Vec::new()),
            Err(PlyError::IndexOutOfRange {
                triangle: 2,
                index: 4,
                vertices: 4
            })
        ));
    }

    #[test]
    fn malformed_files_say_what_is_wrong() {
        let good = bytes_of(&pyramid());
        let body = &good[HEADER.len()..];
        let read = |bytes: Vec<u8>| read_mesh(&mut bytes.as_slice()).unwrap_err();
        assert!(matches!(read(b"PLY\n".to_vec()), PlyError::NotPly));
        assert!(matches!(read(Vec::new()), PlyError::Truncated("header")));
        let ascii = HEADER.replace("binary_little_endian", "ascii");
        assert!(
            matches!(read(file(&ascii, body)), PlyError::Unsupported(s) if s == "format ascii 1.0")
        );
        let count = HEADER.replace("vertex 4", "vertex four");
        assert!(matches!(
            read(file(&count, body)),
            PlyError::Header { line: 4, .. }
        ));
        let junk = HEADER.replace("comment hmctr-surface", "colour red");
        assert!(matches!(
            read(file(&junk, body)),
            PlyError::Header { line: 3, .. }
        ));
        let no_normals = HEADER.replace("property float nz\n", "");
        assert!(matches!(
            read(file(&no_normals, body)),
            PlyError::Unsupported(_)
        ));
        let quads = HEADER.replace("element face", "element edge");
        assert!(matches!(read(file(&quads, body)), PlyError::Unsupported(_)));
        let endless = format!("ply\n{}", "comment x\n".repeat(10_000));
        assert!(matches!(
            read(endless.into_bytes()),
            PlyError::Unsupported(_)
        ));
        // Data problems.
        assert!(matches!(
            read(good[..good.len() - 1].to_vec()),
            PlyError::Truncated("faces")
        ));
        assert!(matches!(
            read(good[..HEADER.len() + 30].to_vec()),
            PlyError::Truncated("vertices")
        ));
        let mut quad = good.clone();
        quad[HEADER.len() + 4 * 24] = 4;
        assert!(matches!(read(quad), PlyError::Data(_)));
        let mut far = good.clone();
        far[HEADER.len() + 4 * 24 + 1] = 9;
        assert!(matches!(
            read(far),
            PlyError::IndexOutOfRange {
                triangle: 0,
                index: 9,
                ..
            }
        ));
        let mut negative = good.clone();
        negative[HEADER.len() + 4 * 24 + 4] = 0xff;
        assert!(matches!(
            read(negative),
            PlyError::IndexOutOfRange { triangle: 0, .. }
        ));
        let mut zero_normal = good;
        zero_normal[HEADER.len() + 12..HEADER.len() + 24].fill(0);
        assert!(matches!(read(zero_normal), PlyError::Data(s) if s.contains("vertex 0")));
    }

    proptest! {
        /// Arbitrary bytes after any prefix of a good file never panic.
        #[test]
        fn reading_garbage_never_panics(cut in 0usize..300, tail in proptest::collection::vec(any::<u8>(), 0..200)) {
            let mut bytes = bytes_of(&pyramid());
            bytes.truncate(cut);
            bytes.extend_from_slice(&tail);
            let _ = read_mesh(&mut bytes.as_slice());
        }
    }
}
