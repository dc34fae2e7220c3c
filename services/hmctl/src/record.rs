//! `hmctl record` and `hmctl replay`: every topic's samples to a file (hmctr-record) and back.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::{Ipc, TopicPublisher, TopicSubscriber};
use hmctr_record::{sample_from_bytes, Recording, Sample, Writer};
use shared_types::*;

/// One topic being recorded.
trait Tap {
    fn name(&self) -> &'static str;
    /// Writes what arrived; returns how many samples.
    fn drain(&mut self, w: &mut Writer, t_ns: u64) -> anyhow::Result<usize>;
    /// Samples lost between the ones recorded (gaps in `seq`).
    fn missed(&self) -> u64;
}

struct TopicTap<T: Sample> {
    sub: TopicSubscriber<T>,
    last_seq: u64,
    missed: u64,
}

impl<T: Sample> Tap for TopicTap<T> {
    fn name(&self) -> &'static str {
        T::NAME
    }

    fn drain(&mut self, w: &mut Writer, t_ns: u64) -> anyhow::Result<usize> {
        let mut err = None;
        let (last, missed) = (&mut self.last_seq, &mut self.missed);
        let n = self.sub.drain_ref(|s| {
            let seq = s.seq();
            // A restarted publisher starts again at 1: not a gap.
            if *last != 0 && seq > *last + 1 {
                *missed += seq - *last - 1;
            }
            *last = seq;
            if let Err(e) = w.write(t_ns, s) {
                err = Some(e.to_string());
            }
        });
        match err {
            Some(e) => Err(anyhow!(e)),
            None => Ok(n),
        }
    }

    fn missed(&self) -> u64 {
        self.missed
    }
}

fn tap<T: Sample>(ipc: &Ipc) -> anyhow::Result<Box<dyn Tap>> {
    Ok(Box::new(TopicTap::<T> {
        sub: ipc
            .recording_subscriber()
            .map_err(|e| anyhow!("{}: {e}", T::NAME))?,
        last_seq: 0,
        missed: 0,
    }))
}

/// A tap for every topic of the contract table that is among `topics`.
fn taps(ipc: &Ipc, topics: &[TopicInfo]) -> anyhow::Result<Vec<Box<dyn Tap>>> {
    let mut taps = Vec::new();
    macro_rules! add {
        ($i:expr, $t:ty) => {
            if topics.iter().any(|t| t.name == <$t as Topic>::NAME) {
                taps.push(tap::<$t>(ipc)?);
            }
        };
    }
    shared_types::for_each_topic!(add);
    Ok(taps)
}

/// Records every topic (the stereo stream only with `stereo`) until Ctrl-C or `duration`.
pub fn record(
    ipc: &Ipc,
    path: &Path,
    duration: Option<Duration>,
    stereo: bool,
) -> anyhow::Result<()> {
    let mut topics: Vec<TopicInfo> = topic_table().into_iter().collect();
    if !stereo {
        topics.retain(|t| t.name != <StereoFrame as Topic>::NAME);
    }
    let mut taps = taps(ipc, &topics)?;
    let mut w = Writer::create(path, ipc.instance(), &topics)?;
    let start = Instant::now();
    let mut counts = vec![0usize; taps.len()];
    eprintln!(
        "recording {} topics to {} ({})",
        taps.len(),
        path.display(),
        match duration {
            Some(d) => format!("for {:.1} s", d.as_secs_f64()),
            None => "Ctrl-C stops".into(),
        }
    );
    while !hmctr_runtime::signals::stop_requested() && duration.is_none_or(|d| start.elapsed() < d)
    {
        let t = start.elapsed().as_nanos() as u64;
        for (tap, n) in taps.iter_mut().zip(&mut counts) {
            *n += tap.drain(&mut w, t)?;
        }
        // The servo publishes at 1 kHz into a buffer of a few samples: poll faster than
        // the buffer fills.
        std::thread::sleep(Duration::from_micros(500));
    }
    let records = w.records;
    w.finish()?;
    println!(
        "{records} samples in {:.1} s to {}",
        start.elapsed().as_secs_f64(),
        path.display()
    );
    for (tap, n) in taps.iter().zip(&counts) {
        if *n > 0 || tap.missed() > 0 {
            println!(
                "  {:<26} {n:>8}{}",
                tap.name(),
                if tap.missed() > 0 {
                    format!("  ({} missed: the recorder fell behind)", tap.missed())
                } else {
                    String::new()
                }
            );
        }
    }
    Ok(())
}

/// One topic being replayed.
trait Tape {
    fn publish(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
}

struct TopicTape<T: Sample> {
    publisher: TopicPublisher<T>,
}

impl<T: Sample> Tape for TopicTape<T> {
    fn publish(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        // The recording's header matched this type version and size (`open_tape` through
        // `topic_index`); any bytes of the right length are a valid sample (zerocopy).
        let Some(s) = sample_from_bytes::<T>(bytes) else {
            return Err(anyhow!("{}: record of {} bytes", T::NAME, bytes.len()));
        };
        self.publisher
            .publish(s)
            .map(drop)
            .map_err(|e| anyhow!("{}: {e:?}", T::NAME))
    }
}

fn open_tape<T: Sample>(ipc: &Ipc, rec: &Recording, tapes: &mut Tapes) -> anyhow::Result<()> {
    let Some(i) = rec.topic_index::<T>()? else {
        return Ok(());
    };
    if !rec.records.iter().any(|r| r.topic == i) {
        return Ok(());
    }
    let publisher = ipc.publisher::<T>().map_err(|e| {
        anyhow!(
            "cannot publish {}: {e} (is a lab running in this instance? replay into an \
             instance of its own: HMCTR_INSTANCE=replay hmctl replay …)",
            T::NAME
        )
    })?;
    tapes.push((i, Box::new(TopicTape::<T> { publisher })));
    Ok(())
}

/// A topic's index in a recording's header and the publisher that replays it.
type Tapes = Vec<(u16, Box<dyn Tape>)>;

/// A tape for every topic of the contract table that has samples in `rec`.
fn open_tapes(ipc: &Ipc, rec: &Recording) -> anyhow::Result<Tapes> {
    let mut tapes = Vec::new();
    macro_rules! add {
        ($i:expr, $t:ty) => {
            open_tape::<$t>(ipc, rec, &mut tapes)?;
        };
    }
    shared_types::for_each_topic!(add);
    Ok(tapes)
}

/// Publishes a recording's samples again with their timing (`speed` × faster).
pub fn replay(ipc: &Ipc, path: &Path, speed: f64) -> anyhow::Result<()> {
    let rec = Recording::load(path)?;
    if rec.truncated {
        eprintln!(
            "{}: cut short; replaying the complete samples",
            path.display()
        );
    }
    let mut tapes = open_tapes(ipc, &rec)?;
    let span = rec.records.last().map_or(0, |r| r.t_ns);
    eprintln!(
        "replaying {} samples over {:.1} s",
        rec.records.len(),
        span as f64 / 1e9 / speed
    );
    let start = Instant::now();
    let mut sent = 0u64;
    for r in &rec.records {
        if hmctr_runtime::signals::stop_requested() {
            break;
        }
        let due = Duration::from_secs_f64(r.t_ns as f64 / 1e9 / speed);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if let Some((_, tape)) = tapes.iter_mut().find(|(i, _)| *i == r.topic) {
            tape.publish(&r.bytes)?;
            sent += 1;
        }
    }
    println!(
        "replayed {sent} samples in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node in an instance of the test's own, and the guard that removes its files (drop
    /// order: the node first).
    fn lab(tag: &str) -> (Ipc, hmctr_ipc::InstanceFiles) {
        let instance = format!("hmctl{tag}{}", std::process::id());
        let files = hmctr_ipc::InstanceFiles::new(&instance);
        (Ipc::open_instance("hmctl_test", &instance).unwrap(), files)
    }

    #[test]
    fn record_taps_every_topic_of_the_table() {
        let (ipc, _files) = lab("rectaps");
        let table = topic_table();
        let taps = taps(&ipc, &table).unwrap();
        let names: Vec<&str> = taps.iter().map(|t| t.name()).collect();
        let want: Vec<&str> = table.iter().map(|t| t.name).collect();
        assert_eq!(names, want);
        assert_eq!(taps.len(), TOPIC_COUNT);
    }

    #[test]
    fn replay_plays_every_topic_of_the_table() {
        let (ipc, _files) = lab("replaytapes");
        let path = std::env::temp_dir().join(format!("hmctl-replay-{}.rec", std::process::id()));
        let table = topic_table();
        let mut w = Writer::create(&path, "test", &table).unwrap();
        macro_rules! one {
            ($i:expr, $t:ty) => {{
                // On the heap: a stereo pair is too big for a test thread's stack.
                let s: Box<$t> = zerocopy::FromZeros::new_box_zeroed().unwrap();
                w.write($i as u64, &*s).unwrap();
            }};
        }
        shared_types::for_each_topic!(one);
        w.finish().unwrap();
        let rec = Recording::load(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut played: Vec<u16> = open_tapes(&ipc, &rec)
            .unwrap()
            .iter()
            .map(|t| t.0)
            .collect();
        played.sort();
        assert_eq!(played, (0..table.len() as u16).collect::<Vec<_>>());
    }
}
