//! `hmctl topics`, `echo`, `hz`: the topic table, decoded samples, rate and age — what
//! operators know from `ros2 topic list/echo/hz`.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::{Ipc, TopicSubscriber};
use shared_types::{monotonic_ns, topic_table, Cadence, StereoFrame, Topic};

use crate::echo::Echo;

/// Calls `$f::<Type>($args)` for the topic named `$name`, or evaluates `$none`. The topics
/// come from the contract table (`shared_types::for_each_topic!`): a new topic is echoable
/// without an edit here.
macro_rules! by_name {
    ($name:expr, $f:ident, ($($args:expr),*), $none:expr) => {'found: {
        let name: &str = $name;
        macro_rules! arm {
            ($i:expr, $t:ty) => {
                if name == <$t as shared_types::Topic>::NAME {
                    break 'found $f::<$t>($($args),*);
                }
            };
        }
        shared_types::for_each_topic!(arm);
        $none
    }};
}

fn unknown(name: &str) -> anyhow::Error {
    let names: Vec<&str> = topic_table().iter().map(|t| t.name).collect();
    anyhow!("no topic {name:?}; the topics are: {}", names.join(", "))
}

/// The age of the newest sample of `T` that arrives within `wait` (a latched topic's last
/// sample arrives at once on connecting; a stream's next one within its gap).
fn newest_age<T: Topic>(ipc: &Ipc, wait: Duration) -> anyhow::Result<Option<u64>> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber()?;
    let end = Instant::now() + wait;
    loop {
        // By reference: a stereo pair is 600 kB.
        let mut age = None;
        sub.drain_ref(|s| age = Some(monotonic_ns().saturating_sub(s.stamp_ns())));
        if age.is_some() || Instant::now() >= end {
            return Ok(age);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// What `topics` says of a topic now, by its cadence: a stream is live while samples come
/// within its gap; a latched topic holds its last sample however old; events come when they
/// happen.
fn now_text(cadence: Cadence, age_ns: Option<u64>) -> String {
    let ms = |a: u64| a as f64 / 1e6;
    match (cadence, age_ns) {
        (Cadence::Stream { max_gap_ms }, Some(a)) if ms(a) <= max_gap_ms as f64 => {
            format!("live (last sample {:.1} ms old)", ms(a))
        }
        (Cadence::Stream { max_gap_ms }, Some(a)) => {
            format!(
                "stale (last sample {:.1} s old, expected every {max_gap_ms} ms)",
                ms(a) / 1e3
            )
        }
        (Cadence::Latched, Some(a)) => format!("latched (last sample {:.1} s old)", ms(a) / 1e3),
        (Cadence::Event, _) => "events only".into(),
        (_, None) => "-".into(),
    }
}

fn probe<T: Topic>(ipc: &Ipc) -> anyhow::Result<String> {
    let wait = match T::QOS.cadence {
        // Pairs are made only while someone subscribes: allow for the first.
        Cadence::Stream { max_gap_ms } => Duration::from_millis(u64::from(max_gap_ms) + 150),
        Cadence::Latched => Duration::from_millis(150),
        Cadence::Event => return Ok(now_text(Cadence::Event, None)),
    };
    Ok(now_text(T::QOS.cadence, newest_age::<T>(ipc, wait)?))
}

pub fn list(ipc: &Ipc) -> anyhow::Result<()> {
    println!(
        "{:<26} {:<26} {:>8}  {:>7} {:>6}  now",
        "topic", "type", "bytes", "history", "buffer"
    );
    for t in topic_table() {
        let now = by_name!(t.name, probe, (ipc), Ok("-".to_string()))?;
        println!(
            "{:<26} {:<26} {:>8}  {:>7} {:>6}  {now}",
            t.name, t.type_name, t.size, t.qos.history, t.qos.buffer
        );
    }
    Ok(())
}

fn echo_typed<T: Topic + Echo>(ipc: &Ipc, count: usize, json: bool) -> anyhow::Result<()> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber()?;
    let mut seen = 0;
    while seen < count && !hmctr_runtime::signals::stop_requested() {
        // By reference: a stereo pair is 600 kB.
        sub.drain_ref(|s| {
            if seen < count {
                let v = s.echo();
                if json {
                    println!("{v}");
                } else {
                    print!("{}", crate::echo::text(T::NAME, &v));
                }
                seen += 1;
            }
        });
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Prints `count` decoded samples of `name` as they arrive: `key: value` lines, or one JSON
/// object a line.
pub fn echo(ipc: &Ipc, name: &str, count: usize, json: bool) -> anyhow::Result<()> {
    by_name!(name, echo_typed, (ipc, count, json), Err(unknown(name)))
}

fn hz_typed<T: Topic>(ipc: &Ipc, window: Duration) -> anyhow::Result<(usize, f64, f64)> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber()?;
    let start = Instant::now();
    let (mut n, mut age_sum, mut age_max) = (0usize, 0.0, 0.0f64);
    while start.elapsed() < window && !hmctr_runtime::signals::stop_requested() {
        sub.drain_ref(|s| {
            let age = monotonic_ns().saturating_sub(s.stamp_ns()) as f64 / 1e6;
            age_sum += age;
            age_max = age_max.max(age);
            n += 1;
        });
        std::thread::sleep(Duration::from_micros(500));
    }
    Ok((n, if n > 0 { age_sum / n as f64 } else { 0.0 }, age_max))
}

/// Measures a topic's rate and the age of its samples on arrival over `window`.
pub fn hz(ipc: &Ipc, name: &str, window: Duration) -> anyhow::Result<bool> {
    let r = if name == <StereoFrame as Topic>::NAME {
        hz_typed::<StereoFrame>(ipc, window)
    } else {
        by_name!(name, hz_typed, (ipc, window), Err(unknown(name)))
    };
    let (n, mean_age, max_age) = r?;
    let rate = n as f64 / window.as_secs_f64();
    // A poller samples faster topics (the servo's 1 kHz) below their rate: say so.
    println!("{name}: {n} samples in {:.1} s = {rate:.1} Hz; age on arrival mean {mean_age:.2} ms, max {max_age:.2} ms", window.as_secs_f64());
    Ok(n > 0)
}

#[cfg(test)]
mod tests {
    use shared_types::{topic_table, Topic};

    fn name_of<T: Topic>() -> Option<&'static str> {
        Some(T::NAME)
    }

    #[test]
    fn every_topic_of_the_table_is_echoable() {
        for t in topic_table() {
            assert_eq!(by_name!(t.name, name_of, (), None), Some(t.name));
        }
        assert_eq!(by_name!("hmctr/no/such", name_of, (), None), None);
    }

    use super::{now_text, Cadence};

    /// Issue #17: `topics` called the stereo stream (2 Hz) and the latched assist definition
    /// dead. Each is judged by its own cadence.
    #[test]
    fn live_means_what_the_topics_cadence_says() {
        let ms = 1_000_000;
        let stereo = Cadence::Stream { max_gap_ms: 2000 };
        assert!(now_text(stereo, Some(450 * ms)).starts_with("live"));
        assert!(now_text(stereo, Some(5000 * ms)).starts_with("stale"));
        assert!(now_text(Cadence::Latched, Some(120_000 * ms)).starts_with("latched"));
        assert_eq!(now_text(Cadence::Latched, None), "-");
        assert_eq!(now_text(Cadence::Event, None), "events only");
    }
}
