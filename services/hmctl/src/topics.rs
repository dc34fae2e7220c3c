//! `hmctl topics`, `echo`, `hz`: the topic table, decoded samples, rate and age — what
//! operators know from `ros2 topic list/echo/hz`.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::{Ipc, TopicSubscriber};
use shared_types::{monotonic_ns, topic_table, StereoFrame, Topic};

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

/// Whether a topic has a sample younger than `fresh` right now.
fn live<T: Topic + Copy>(ipc: &Ipc, fresh: Duration) -> anyhow::Result<Option<u64>> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber()?;
    let end = Instant::now() + Duration::from_millis(150);
    while Instant::now() < end {
        if let Some(l) = sub.latest(monotonic_ns()) {
            if l.age_ns <= fresh.as_nanos() as u64 {
                return Ok(Some(l.age_ns));
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(None)
}

pub fn list(ipc: &Ipc) -> anyhow::Result<()> {
    println!(
        "{:<26} {:<26} {:>8}  {:>7} {:>6}  now",
        "topic", "type", "bytes", "history", "buffer"
    );
    for t in topic_table() {
        let age = if t.name == <StereoFrame as Topic>::NAME {
            None // too large to poll just to say "live"; use `hmctl hz`
        } else {
            by_name!(t.name, live, (ipc, Duration::from_secs(2)), Ok(None))?
        };
        let now = match age {
            Some(a) => format!("live (last sample {:.1} ms old)", a as f64 / 1e6),
            None => "-".into(),
        };
        println!(
            "{:<26} {:<26} {:>8}  {:>7} {:>6}  {now}",
            t.name, t.type_name, t.size, t.qos.history, t.qos.buffer
        );
    }
    Ok(())
}

fn echo_typed<T: Topic + Copy + std::fmt::Debug>(ipc: &Ipc, count: usize) -> anyhow::Result<()> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber()?;
    let mut seen = 0;
    while seen < count && !hmctr_runtime::signals::stop_requested() {
        sub.drain(|s| {
            if seen < count {
                println!("{s:#?}");
                seen += 1;
            }
        });
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Prints `count` decoded samples of `name` as they arrive.
pub fn echo(ipc: &Ipc, name: &str, count: usize) -> anyhow::Result<()> {
    if name == <StereoFrame as Topic>::NAME {
        let mut sub: TopicSubscriber<StereoFrame> = ipc.subscriber()?;
        let mut seen = 0;
        while seen < count && !hmctr_runtime::signals::stop_requested() {
            sub.drain_ref(|f| {
                let mean = f.left.iter().map(|&p| p as u64).sum::<u64>() / f.left.len() as u64;
                println!("StereoFrame seq {} stamp {} pan {:.4} rad tilt {:.4} rad, left mean grey {mean}", f.seq, f.stamp_ns, f.pan, f.tilt);
                seen += 1;
            });
            std::thread::sleep(Duration::from_millis(5));
        }
        return Ok(());
    }
    by_name!(name, echo_typed, (ipc, count), Err(unknown(name)))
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
}
