//! Recordings of a run: every topic's samples with their arrival times, in one file
//! (`hmctl record`, `replay`, `plot`).
//!
//! Format (version 1): the line `HMCTR-REC\n`, then length-prefixed frames (u32 little-endian
//! byte count, then postcard): first a [`Header`] naming each recorded topic with its type
//! version and size, then one [`Record`] per sample. A sample is stored as its raw
//! `#[repr(C)]` bytes — exactly what crossed shared memory — so a record reads back only into
//! the same type version; the header's type names make a mismatch a clear error, never a
//! misread.
//!
//! The byte views are zerocopy's, not hand-written: every sample derives `IntoBytes`,
//! `FromBytes` and `Immutable` in shared_types, so the compiler proves what the old
//! `unsafe` blocks only claimed — no implicit padding (every byte of a sample is
//! initialised) and any bytes a valid value (a record read back cannot make an invalid
//! sample, even from a corrupt file). [`Sample`] names those bounds.

#![forbid(unsafe_code)]

use std::io::{BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use shared_types::{topic_info, Topic, TopicInfo};
use zerocopy::{FromBytes, Immutable, IntoBytes};

/// A topic sample as bytes and back, without `unsafe`: what every topic of the contract is.
pub trait Sample: Topic + Copy + FromBytes + IntoBytes + Immutable {}

impl<T: Topic + Copy + FromBytes + IntoBytes + Immutable> Sample for T {}

/// A sample from exactly its bytes (`None` when `bytes` is not `size_of::<T>()` long).
/// Any bytes of the right length make a valid sample; whether they mean one is what the
/// recording's header (type version and size) is for.
pub fn sample_from_bytes<T: Sample>(bytes: &[u8]) -> Option<T> {
    // Filled in place rather than `read_from_bytes`, whose copies through `Unalign` put
    // several stereo pairs (600 KiB each) on the stack of an unoptimised build.
    let mut s = T::new_zeroed();
    fill(&mut s, bytes)?;
    Some(s)
}

/// Copies exactly `size_of::<T>()` bytes into `s`; `None` for another length.
fn fill<T: Sample>(s: &mut T, bytes: &[u8]) -> Option<()> {
    let to = s.as_mut_bytes();
    (to.len() == bytes.len()).then(|| to.copy_from_slice(bytes))
}

const MAGIC: &[u8] = b"HMCTR-REC\n";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// A frame longer than this is corruption, not a sample (the largest, a stereo pair, is
/// about 600 KiB).
const MAX_FRAME: usize = 8 << 20;

/// One recorded topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicEntry {
    pub name: String,
    pub type_name: String,
    pub size: u32,
}

/// What the file holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub version: u32,
    /// Wall-clock start, ms since the Unix epoch (for the reader's orientation only).
    pub started_unix_ms: u64,
    /// The `HMCTR_INSTANCE` recorded.
    pub instance: String,
    pub topics: Vec<TopicEntry>,
}

/// One sample.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    /// Index into [`Header::topics`].
    pub topic: u16,
    /// Arrival time since the recording started, ns.
    pub t_ns: u64,
    /// The sample's bytes.
    pub bytes: Vec<u8>,
}

/// A recording that cannot be read or written, and where (`file` is the path as given).
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{file}: cannot create: {error}")]
    Create { file: String, error: std::io::Error },
    #[error("{file}: write: {error}")]
    Write { file: String, error: std::io::Error },
    /// A header or record could not be encoded.
    #[error("{0}")]
    Encode(postcard::Error),
    /// [`Writer::write`] of a topic the writer was not created for.
    #[error("{0} is not among this recording's topics")]
    NotRecorded(&'static str),
    #[error("{file}: {error}")]
    Read { file: String, error: std::io::Error },
    #[error("{file}: not an HMCTR recording (no HMCTR-REC line)")]
    NotARecording { file: String },
    #[error("{file}: no header")]
    NoHeader { file: String },
    /// The header's frame is cut short or corrupt.
    #[error("{file}: header {frame}")]
    HeaderFrame { file: String, frame: FrameError },
    #[error("{file}: header: {error}")]
    Header {
        file: String,
        error: postcard::Error,
    },
    #[error("{file}: format version {version} (this build reads {VERSION})")]
    Version { file: String, version: u32 },
    /// Record `record` (1-based), starting at byte `offset`, does not decode.
    #[error("{file}: record {record} (byte {offset}): {error}")]
    Record {
        file: String,
        record: usize,
        offset: usize,
        error: postcard::Error,
    },
    /// Record `record` (1-based) names topic `topic` of a header with `topics`.
    #[error("{file}: record {record} names topic #{topic} of {topics}")]
    UnknownTopic {
        file: String,
        record: usize,
        topic: u16,
        topics: usize,
    },
    /// Record `record` (1-based) of `topic` has `len` bytes, the header says `size`.
    #[error("{file}: record {record} of {topic} has {len} bytes, not {size}")]
    SampleSize {
        file: String,
        record: usize,
        topic: String,
        len: usize,
        size: u32,
    },
    /// `topic` was recorded with another type version (or size) than this build's.
    #[error(
        "{topic} was recorded as {recorded} ({recorded_size} bytes); this build reads \
         {type_name} ({size} bytes)"
    )]
    TypeVersion {
        topic: String,
        recorded: String,
        recorded_size: u32,
        type_name: &'static str,
        size: usize,
    },
}

/// A length-prefixed frame that cannot be taken from the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The file ends inside the frame that starts at this byte.
    #[error("cut short at byte {0}")]
    CutShort(usize),
    /// The frame at byte `offset` claims `len` bytes, more than any sample.
    #[error("frame of {len} bytes at byte {offset}: corrupt")]
    TooLong { len: usize, offset: usize },
}

fn entry(t: &TopicInfo) -> TopicEntry {
    TopicEntry {
        name: t.name.into(),
        type_name: t.type_name.into(),
        size: t.size as u32,
    }
}

/// Writes a recording.
pub struct Writer {
    out: BufWriter<std::fs::File>,
    topics: Vec<TopicEntry>,
    path: String,
    pub records: u64,
}

impl Writer {
    /// Creates `path` for these topics (as in `shared_types::topic_table()`).
    pub fn create(path: &Path, instance: &str, topics: &[TopicInfo]) -> Result<Self, RecordError> {
        let name = path.display().to_string();
        let file = std::fs::File::create(path).map_err(|error| RecordError::Create {
            file: name.clone(),
            error,
        })?;
        let mut w = Self {
            out: BufWriter::new(file),
            topics: topics.iter().map(entry).collect(),
            path: name,
            records: 0,
        };
        let header = Header {
            version: VERSION,
            started_unix_ms: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_millis() as u64)
                .unwrap_or(0),
            instance: instance.into(),
            topics: w.topics.clone(),
        };
        w.raw(MAGIC)?;
        let bytes = postcard::to_stdvec(&header).map_err(RecordError::Encode)?;
        w.frame(&bytes)?;
        Ok(w)
    }

    fn raw(&mut self, b: &[u8]) -> Result<(), RecordError> {
        self.out.write_all(b).map_err(|error| RecordError::Write {
            file: self.path.clone(),
            error,
        })
    }

    fn frame(&mut self, b: &[u8]) -> Result<(), RecordError> {
        self.raw(&(b.len() as u32).to_le_bytes())?;
        self.raw(b)
    }

    /// Appends one sample of `T`, received `t_ns` after the start.
    pub fn write<T: Sample>(&mut self, t_ns: u64, sample: &T) -> Result<(), RecordError> {
        let Some(i) = self.topics.iter().position(|e| e.name == T::NAME) else {
            return Err(RecordError::NotRecorded(T::NAME));
        };
        let r = Record {
            topic: i as u16,
            t_ns,
            bytes: sample.as_bytes().to_vec(),
        };
        let bytes = postcard::to_stdvec(&r).map_err(RecordError::Encode)?;
        self.frame(&bytes)?;
        self.records += 1;
        Ok(())
    }

    /// Flushes everything to the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.out.flush().map_err(|error| RecordError::Write {
            file: self.path.clone(),
            error,
        })
    }
}

/// A whole recording in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub header: Header,
    pub records: Vec<Record>,
    /// True when the file ends inside a record (the recorder was killed mid-write); the
    /// complete records before it are kept.
    pub truncated: bool,
}

impl Recording {
    /// Reads `path`. A file cut short mid-record keeps the records before the cut.
    pub fn load(path: &Path) -> Result<Self, RecordError> {
        let name = path.display().to_string();
        let mut data = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut data))
            .map_err(|error| RecordError::Read {
                file: name.clone(),
                error,
            })?;
        Self::parse(&data, &name)
    }

    /// Parses a recording's bytes; `name` is for messages.
    pub fn parse(data: &[u8], name: &str) -> Result<Self, RecordError> {
        let Some(mut rest) = data.strip_prefix(MAGIC) else {
            return Err(RecordError::NotARecording { file: name.into() });
        };
        let mut offset = MAGIC.len();
        let next = |rest: &mut &[u8], offset: &mut usize| -> Option<Result<Vec<u8>, FrameError>> {
            if rest.is_empty() {
                return None;
            }
            if rest.len() < 4 {
                return Some(Err(FrameError::CutShort(*offset)));
            }
            let n = u32::from_le_bytes(rest[..4].try_into().unwrap()) as usize;
            if n > MAX_FRAME {
                return Some(Err(FrameError::TooLong {
                    len: n,
                    offset: *offset,
                }));
            }
            if rest.len() < 4 + n {
                return Some(Err(FrameError::CutShort(*offset)));
            }
            let frame = rest[4..4 + n].to_vec();
            *rest = &rest[4 + n..];
            *offset += 4 + n;
            Some(Ok(frame))
        };
        let header_bytes = match next(&mut rest, &mut offset) {
            Some(Ok(b)) => b,
            Some(Err(frame)) => {
                return Err(RecordError::HeaderFrame {
                    file: name.into(),
                    frame,
                })
            }
            None => return Err(RecordError::NoHeader { file: name.into() }),
        };
        let header: Header =
            postcard::from_bytes(&header_bytes).map_err(|error| RecordError::Header {
                file: name.into(),
                error,
            })?;
        if header.version != VERSION {
            return Err(RecordError::Version {
                file: name.into(),
                version: header.version,
            });
        }
        let mut records = Vec::new();
        let mut truncated = false;
        while let Some(frame) = next(&mut rest, &mut offset) {
            let at = offset;
            let frame = match frame {
                Ok(f) => f,
                Err(_) => {
                    truncated = true;
                    break;
                }
            };
            let r: Record = postcard::from_bytes(&frame).map_err(|error| RecordError::Record {
                file: name.into(),
                record: records.len() + 1,
                offset: at,
                error,
            })?;
            let Some(t) = header.topics.get(r.topic as usize) else {
                return Err(RecordError::UnknownTopic {
                    file: name.into(),
                    record: records.len() + 1,
                    topic: r.topic,
                    topics: header.topics.len(),
                });
            };
            if r.bytes.len() != t.size as usize {
                return Err(RecordError::SampleSize {
                    file: name.into(),
                    record: records.len() + 1,
                    topic: t.name.clone(),
                    len: r.bytes.len(),
                    size: t.size,
                });
            }
            records.push(r);
        }
        Ok(Self {
            header,
            records,
            truncated,
        })
    }

    /// Index of topic `T` in the header, checking that it was recorded with this build's
    /// type version.
    pub fn topic_index<T: Topic>(&self) -> Result<Option<u16>, RecordError> {
        let want = topic_info::<T>();
        let Some(i) = self.header.topics.iter().position(|e| e.name == want.name) else {
            return Ok(None);
        };
        let e = &self.header.topics[i];
        if e.type_name != want.type_name || e.size as usize != want.size {
            return Err(RecordError::TypeVersion {
                topic: e.name.clone(),
                recorded: e.type_name.clone(),
                recorded_size: e.size,
                type_name: want.type_name,
                size: want.size,
            });
        }
        Ok(Some(i as u16))
    }

    /// Every sample of `T` with its arrival time, in order.
    pub fn samples<T: Sample>(&self) -> Result<Vec<(u64, T)>, RecordError> {
        let Some(i) = self.topic_index::<T>()? else {
            return Ok(Vec::new());
        };
        // The size was checked at load against the header, and the header's against `T` by
        // topic_index; a record of another length (a hand-made `Recording`) is an error.
        // Each sample is filled where it lies in the vector: a stereo pair never sits on the
        // stack more than once.
        let mut out: Vec<(u64, T)> = Vec::new();
        for (k, r) in self
            .records
            .iter()
            .enumerate()
            .filter(|(_, r)| r.topic == i)
        {
            out.push((r.t_ns, T::new_zeroed()));
            let filled = out.last_mut().and_then(|(_, s)| fill(s, &r.bytes));
            if filled.is_none() {
                return Err(RecordError::SampleSize {
                    file: String::from("(in memory)"),
                    record: k + 1,
                    topic: T::NAME.into(),
                    len: r.bytes.len(),
                    size: size_of::<T>() as u32,
                });
            }
        }
        Ok(out)
    }

    /// Per topic: name and number of records.
    pub fn counts(&self) -> Vec<(String, usize)> {
        self.header
            .topics
            .iter()
            .enumerate()
            .map(|(i, t)| {
                (
                    t.name.clone(),
                    self.records
                        .iter()
                        .filter(|r| r.topic as usize == i)
                        .count(),
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{topic_table, AssistedTwist, MasterState, ServoState};

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("hmctr-rec-{}-{name}", std::process::id()))
    }

    fn write_some(path: &Path) -> (MasterState, AssistedTwist) {
        let topics: Vec<TopicInfo> = topic_table().into_iter().collect();
        let mut w = Writer::create(path, "test", &topics).unwrap();
        let m = MasterState {
            seq: 7,
            stamp_ns: 123,
            twist: [0.1, -0.2, 0.3, 0.0, 0.5, -0.6],
            ..Default::default()
        };
        let a = AssistedTwist {
            seq: 3,
            source_master_seq: 7,
            twist: [0.1, -0.2, 0.03, 0.0, 0.05, -0.6],
            scales: [1.0, 1.0, 0.1, 0.1, 0.1, 1.0],
            ..Default::default()
        };
        w.write(1_000, &m).unwrap();
        w.write(2_000, &a).unwrap();
        w.write(3_000, &m).unwrap();
        w.finish().unwrap();
        (m, a)
    }

    #[test]
    fn samples_read_back_exactly() {
        let p = tmp("roundtrip");
        let (m, a) = write_some(&p);
        let r = Recording::load(&p).unwrap();
        assert!(!r.truncated);
        assert_eq!(r.header.instance, "test");
        assert_eq!(
            r.samples::<MasterState>().unwrap(),
            vec![(1_000, m), (3_000, m)]
        );
        assert_eq!(r.samples::<AssistedTwist>().unwrap(), vec![(2_000, a)]);
        assert!(r.samples::<ServoState>().unwrap().is_empty());
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn every_topic_of_the_table_is_recordable() {
        // Walks the contract table itself: a topic added there is covered here.
        let p = tmp("every");
        let table = topic_table();
        let mut w = Writer::create(&p, "test", &table).unwrap();
        macro_rules! write_one {
            ($i:expr, $t:ty) => {{
                // On the heap: a stereo pair is too big for a test thread's stack.
                let mut s: Box<$t> = zerocopy::FromZeros::new_box_zeroed().unwrap();
                shared_types::Stamped::set_header(&mut *s, $i as u64 + 1, 7);
                w.write($i as u64, &*s).unwrap();
            }};
        }
        shared_types::for_each_topic!(write_one);
        w.finish().unwrap();
        let r = Recording::load(&p).unwrap();
        assert_eq!(r.records.len(), table.len());
        macro_rules! read_one {
            ($i:expr, $t:ty) => {{
                let got = r.samples::<$t>().unwrap();
                assert_eq!(got.len(), 1, "{}", <$t as Topic>::NAME);
                assert_eq!(got[0].0, $i as u64);
                assert_eq!(shared_types::Stamped::seq(&got[0].1), $i as u64 + 1);
            }};
        }
        shared_types::for_each_topic!(read_one);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn a_record_of_another_length_is_refused_not_misread() {
        let m = MasterState {
            seq: 9,
            ..Default::default()
        };
        let bytes = m.as_bytes();
        assert_eq!(sample_from_bytes::<MasterState>(bytes), Some(m));
        assert_eq!(sample_from_bytes::<MasterState>(&bytes[1..]), None);
        let mut long = bytes.to_vec();
        long.push(0);
        assert_eq!(sample_from_bytes::<MasterState>(&long), None);
        // A recording put together in memory with a short record: an error naming it.
        let p = tmp("short");
        write_some(&p);
        let mut r = Recording::load(&p).unwrap();
        let i = r.topic_index::<MasterState>().unwrap().unwrap();
        let k = r.records.iter().position(|x| x.topic == i).unwrap();
        r.records[k].bytes.pop();
        let e = r.samples::<MasterState>().unwrap_err();
        assert!(
            matches!(e, RecordError::SampleSize { record, .. } if record == k + 1),
            "{e:?}"
        );
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn a_cut_file_keeps_the_complete_records() {
        let p = tmp("cut");
        write_some(&p);
        let data = std::fs::read(&p).unwrap();
        let r = Recording::parse(&data[..data.len() - 5], "cut.rec").unwrap();
        assert!(r.truncated);
        assert_eq!(r.records.len(), 2);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let e = Recording::parse(b"hello", "x.rec").unwrap_err().to_string();
        assert!(e.contains("x.rec: not an HMCTR recording"), "{e}");
        // A header frame longer than any sample: corrupt, at the byte where it starts.
        let mut huge = MAGIC.to_vec();
        huge.extend(u32::MAX.to_le_bytes());
        let e = Recording::parse(&huge, "h.rec").unwrap_err();
        assert!(
            matches!(
                e,
                RecordError::HeaderFrame {
                    frame: FrameError::TooLong { offset: 10, .. },
                    ..
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "h.rec: header frame of 4294967295 bytes at byte 10: corrupt"
        );
        let p = tmp("bad");
        write_some(&p);
        let mut data = std::fs::read(&p).unwrap();
        // A different type version for MasterState in the header.
        let i = data
            .windows(19)
            .position(|w| w == b"hmctr.MasterState.v")
            .unwrap();
        data[i + 19] = b'9';
        let r = Recording::parse(&data, "v.rec").unwrap();
        let e = r.samples::<MasterState>().unwrap_err().to_string();
        assert!(
            e.contains("hmctr.MasterState.v9") && e.contains("this build reads"),
            "{e}"
        );
        let _ = std::fs::remove_file(p);
    }
}
