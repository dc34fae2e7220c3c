//! The contract table: every service name, its payload's pinned layout and its quality of
//! service, in one list ([`contract!`] below).
//!
//! iceoryx2 treats the QoS given to `open_or_create` as minimum requirements, so every process
//! must ask for the same values; they come from here and nowhere else. Everything that walks
//! the topics (the `Topic` impls, [`topic_table`], [`LAYOUTS`], [`for_each_topic!`] and through
//! it `hmctl echo/hz/record/replay` and the contract tests) is generated from that one list, so
//! a topic added there is recorded, echoed and tested without another edit.

use crate::samples::*;
use iceoryx2::prelude::ZeroCopySend;

/// Quality of service of a publish-subscribe topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    /// Samples a late subscriber receives on connecting (1 = latched last value).
    pub history: usize,
    /// Samples a subscriber buffers; the oldest is overwritten (safe overflow is always on).
    pub buffer: usize,
    /// Samples a recorder (`hmctl record`, not real-time) buffers: enough for the recorder to
    /// be descheduled for a second on a loaded host without a gap in the recording. The
    /// service's largest subscriber buffer.
    pub record_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    /// Whether publishers also notify the event service of the same name (QoS
    /// [`EVENT_QOS`]), so waiters can sleep instead of polling (DESIGN.md §6: a subscriber
    /// cannot join a WaitSet).
    pub event: bool,
    /// How often samples come (DESIGN.md §3's rate column): what "live" means for it.
    pub cadence: Cadence,
}

/// How a topic's samples come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cadence {
    /// Steadily while its publisher runs: never more than this many ms apart.
    Stream { max_gap_ms: u32 },
    /// On change, latched: the last sample stays for late subscribers however old it is.
    Latched,
    /// Events (e-stop requests): nothing is sent while nothing happens.
    Event,
}

impl TopicQos {
    /// What a row of the table leaves out: room for every service, hmctl's
    /// echo/record/watch and tests.
    pub const DEFAULT: TopicQos = TopicQos {
        history: 0,
        buffer: 2,
        record_buffer: 64,
        max_publishers: 1,
        max_subscribers: 16,
        max_nodes: 24,
        event: false,
        cadence: Cadence::Stream { max_gap_ms: 1000 },
    };
}

/// Quality of service of an event service (the one paired with each topic whose
/// [`TopicQos::event`] is set).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
}

/// Quality of service of a request-response service. Safe overflow is on for requests and
/// responses alike: a stopped client never blocks a server.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestQos {
    pub max_clients: usize,
    pub max_servers: usize,
    pub max_nodes: usize,
    /// Requests one client may have in flight.
    pub max_active_requests_per_client: usize,
    /// Responses a client buffers per request.
    pub max_response_buffer_size: usize,
}

/// A sample with the common header: `seq` and `stamp_ns`.
pub trait Stamped {
    /// Sequence number of this sample.
    fn seq(&self) -> u64;
    /// CLOCK_MONOTONIC stamp of this sample, ns.
    fn stamp_ns(&self) -> u64;
    /// Sets sequence number and stamp before sending.
    fn set_header(&mut self, seq: u64, stamp_ns: u64);
}

/// A topic of DESIGN.md §3: one sample type bound to one name and one QoS.
pub trait Topic: Stamped + ZeroCopySend + core::fmt::Debug + Sized + 'static {
    /// The iceoryx2 service name.
    const NAME: &'static str;
    /// The QoS every process uses for it.
    const QOS: TopicQos;
}

/// A request-response service of DESIGN.md §3: its name, its two payloads and its QoS.
pub trait RequestService: 'static {
    const NAME: &'static str;
    /// The QoS every process uses for it.
    const QOS: RequestQos;
    type Request: Stamped + ZeroCopySend + core::fmt::Debug + Copy + 'static;
    type Response: Stamped + ZeroCopySend + core::fmt::Debug + Copy + 'static;
}

/// Implements [`Stamped`] for a type with `seq: u64` and `stamp_ns: u64` fields.
#[macro_export]
macro_rules! impl_stamped {
    ($t:ty) => {
        impl $crate::Stamped for $t {
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn set_header(&mut self, seq: u64, stamp_ns: u64) {
                self.seq = seq;
                self.stamp_ns = stamp_ns;
            }
        }
    };
}

/// Binds a sample type to a topic name and QoS outside the contract table (tests use it for
/// impostor layouts). The type needs `seq: u64` and `stamp_ns: u64` fields.
#[macro_export]
macro_rules! impl_topic {
    ($t:ty, $name:expr, $qos:expr) => {
        impl $crate::Topic for $t {
            const NAME: &'static str = $name;
            const QOS: $crate::TopicQos = $qos;
        }
        $crate::impl_stamped!($t);
    };
}

/// Generates the whole contract from one list (invoked once, below). A topic row is
/// `Type => "name" { QoS fields } pinned("type name", size, align)`: QoS fields a row leaves
/// out come from [`TopicQos::DEFAULT`]; the pin is written by hand and compared with the
/// compiled layout by the `layout_is_pinned` test, so a struct change without a version bump
/// fails. A request row names the marker type, its two payloads with their pins, and its QoS.
macro_rules! contract {
    (
        topics {
            $(
                $topic:ident => $tname:literal { $($tq:ident : $tv:expr),* $(,)? }
                    pinned($tpin:literal, $tsize:literal, $talign:literal)
            ),* $(,)?
        }
        events { $($eq:ident : $ev:expr),* $(,)? }
        requests {
            $(
                $(#[$smeta:meta])*
                $svc:ident => $sname:literal {
                    request: $req:ident pinned($qpin:literal, $qsize:literal, $qalign:literal),
                    response: $resp:ident pinned($rpin:literal, $rsize:literal, $ralign:literal),
                    qos: { $($sq:ident : $sv:expr),* $(,)? } $(,)?
                }
            ),* $(,)?
        }
    ) => {
        $(
            impl Topic for $topic {
                const NAME: &'static str = $tname;
                const QOS: TopicQos = TopicQos { $($tq: $tv,)* ..TopicQos::DEFAULT };
            }
            crate::impl_stamped!($topic);
        )*

        /// The QoS of the event service paired with every topic whose `event` is set.
        pub const EVENT_QOS: EventQos = EventQos { $($eq: $ev),* };

        $(
            $(#[$smeta])*
            pub struct $svc;
            impl RequestService for $svc {
                const NAME: &'static str = $sname;
                const QOS: RequestQos = RequestQos { $($sq: $sv),* };
                type Request = $req;
                type Response = $resp;
            }
            crate::impl_stamped!($req);
            crate::impl_stamped!($resp);
        )*

        /// Position of each topic in [`topic_table`] (the index [`for_each_topic!`] passes).
        #[doc(hidden)]
        #[allow(non_camel_case_types, clippy::enum_variant_names)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum TopicIndex { $($topic),* }

        /// How many topics the contract has.
        pub const TOPIC_COUNT: usize = [$(TopicIndex::$topic),*].len();

        /// Every topic of DESIGN.md §3, in table order.
        pub fn topic_table() -> [TopicInfo; TOPIC_COUNT] {
            [$(topic_info::<$topic>()),*]
        }

        /// Every request-response service of DESIGN.md §3, in table order.
        pub fn request_table() -> [RequestInfo; [$($sname),*].len()] {
            [$(request_info::<$svc>()),*]
        }

        /// The pinned layout of each type version, `(type name, size, align)`: the topics'
        /// samples in table order, then each request service's request and response. Written
        /// by hand in the table; a struct change that keeps its version fails the
        /// `layout_is_pinned` test: bump the version (and the pin) instead.
        pub const LAYOUTS: &[(&str, usize, usize)] = &[
            $(($tpin, $tsize, $talign),)*
            $(($qpin, $qsize, $qalign), ($rpin, $rsize, $ralign),)*
        ];

        /// The compiled layouts in [`LAYOUTS`] order.
        #[cfg(test)]
        fn compiled_layouts() -> Vec<(&'static str, usize, usize)> {
            vec![
                $(layout_of::<$topic>(),)*
                $(layout_of::<$req>(), layout_of::<$resp>(),)*
            ]
        }

        /// Calls `$m!(index, Type)` for every topic of the contract, in [`topic_table`] order
        /// (`index` is a `usize` constant expression). Tools use it to dispatch by topic
        /// without a list of their own.
        #[macro_export]
        macro_rules! for_each_topic {
            ($m:ident) => {
                $( $m!($crate::TopicIndex::$topic as usize, $crate::$topic); )*
            };
        }
    };
}

// The one list. Streams keep a short buffer (pollers take the latest); latched topics keep
// history 1 so a process that starts late sees the current value at once.
contract! {
    topics {
        MasterState => "hmctr/master/state" {
            history: 1, buffer: 4, max_publishers: 2, event: true,
            cadence: Cadence::Stream { max_gap_ms: 100 },
        } pinned("hmctr.MasterState.v2", 144, 8),
        AssistedTwist => "hmctr/assist/twist" {
            history: 1, buffer: 4, max_publishers: 2, event: true,
            cadence: Cadence::Stream { max_gap_ms: 100 },
        } pinned("hmctr.AssistedTwist.v2", 144, 8),
        AssistConfig => "hmctr/assist/config" {
            history: 1, buffer: 4, max_publishers: 4, event: true, cadence: Cadence::Latched,
        } pinned("hmctr.AssistConfig.v2", 184, 8),
        ExecutiveMode => "hmctr/executive/mode" {
            history: 1, buffer: 4, max_publishers: 4, event: true,
            cadence: Cadence::Stream { max_gap_ms: 500 },
        } pinned("hmctr.ExecutiveMode.v1", 32, 8),
        Segment => "hmctr/executive/segment" {
            history: 1, buffer: 4, max_publishers: 4, event: true, cadence: Cadence::Latched,
        } pinned("hmctr.Segment.v1", 96, 8),
        // The servo publishes every cycle and never notifies: no extra syscall in the
        // hard-real-time loop. Its readers poll (at 1 kHz there is always a fresh sample).
        ServoState => "hmctr/servo/state" {
            history: 1, buffer: 8, record_buffer: 1000, max_publishers: 1, event: false,
            cadence: Cadence::Stream { max_gap_ms: 100 },
        } pinned("hmctr.ServoState.v2", 376, 8),
        // E-stop buffers deep so no request is overwritten between two servo cycles, and
        // allows several publishers (master, hmctl, executive).
        EstopRequest => "hmctr/safety/estop" {
            history: 0, buffer: 16, max_publishers: 8, event: true, cadence: Cadence::Event,
        } pinned("hmctr.EstopRequest.v1", 72, 8),
        SensorHeadState => "hmctr/sensor_head/state" {
            history: 1, buffer: 4, max_publishers: 1, event: true,
        } pinned("hmctr.SensorHeadState.v1", 72, 8),
        // 600 kB a pair: a recorder gets no deeper buffer than anyone. Pairs are made only
        // while someone subscribes, at 2 fps: the first may take a while.
        StereoFrame => "hmctr/sensor_head/stereo" {
            history: 0, buffer: 2, record_buffer: 2, max_publishers: 1, event: true,
            cadence: Cadence::Stream { max_gap_ms: 2000 },
        } pinned("hmctr.StereoFrame.v2", 614_496, 8),
        PartList => "hmctr/autoscan/parts" {
            history: 1, buffer: 2, max_publishers: 1, event: true, cadence: Cadence::Latched,
        } pinned("hmctr.PartList.v2", 3_104, 8),
        AutoscanState => "hmctr/autoscan/state" {
            history: 1, buffer: 4, max_publishers: 1, event: true,
        } pinned("hmctr.AutoscanState.v1", 320, 8),
    }
    // No event-only service exists: every event service is a topic's notification channel.
    events {
        max_notifiers: 16, max_listeners: 16, max_nodes: 24,
    }
    requests {
        /// `hmctr/executive/control`: stimuli, plans, status.
        ExecutiveControl => "hmctr/executive/control" {
            request: ExecutiveRequest pinned("hmctr.ExecutiveRequest.v3", 8_320, 8),
            response: ExecutiveReply pinned("hmctr.ExecutiveReply.v2", 10_552, 8),
            qos: {
                max_clients: 16, max_servers: 2, max_nodes: 24,
                max_active_requests_per_client: 4, max_response_buffer_size: 4,
            },
        },
        /// `hmctr/sensor_head/control`: point, range, model parts, the part list, calibrate.
        SensorHeadControl => "hmctr/sensor_head/control" {
            request: SensorHeadRequest pinned("hmctr.SensorHeadRequest.v3", 336, 8),
            response: SensorHeadReply pinned("hmctr.SensorHeadReply.v2", 8_456, 8),
            qos: {
                max_clients: 16, max_servers: 2, max_nodes: 24,
                max_active_requests_per_client: 4, max_response_buffer_size: 4,
            },
        },
        /// `hmctr/autoscan/control`: start, cancel and query scans.
        AutoscanControl => "hmctr/autoscan/control" {
            request: AutoscanRequest pinned("hmctr.AutoscanRequest.v1", 560, 8),
            response: AutoscanReply pinned("hmctr.AutoscanReply.v1", 1_056, 8),
            qos: {
                max_clients: 16, max_servers: 2, max_nodes: 24,
                max_active_requests_per_client: 4, max_response_buffer_size: 4,
            },
        },
    }
}

/// Names of the request services.
pub mod request_service {
    use super::RequestService;
    pub const EXECUTIVE_CONTROL: &str = <super::ExecutiveControl as RequestService>::NAME;
    pub const SENSOR_HEAD_CONTROL: &str = <super::SensorHeadControl as RequestService>::NAME;
    pub const AUTOSCAN_CONTROL: &str = <super::AutoscanControl as RequestService>::NAME;
}

/// One row of the topic table, for tools (`hmctl topics`) and tests.
#[derive(Debug, Clone, Copy)]
pub struct TopicInfo {
    pub name: &'static str,
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub qos: TopicQos,
}

/// The table entry of one topic type.
pub fn topic_info<T: Topic>() -> TopicInfo {
    let (type_name, size, align) = layout_of::<T>();
    TopicInfo {
        name: T::NAME,
        type_name,
        size,
        align,
        qos: T::QOS,
    }
}

/// One row of the request-response table.
#[derive(Debug, Clone, Copy)]
pub struct RequestInfo {
    pub name: &'static str,
    /// `(type name, size, align)` of the request payload.
    pub request: (&'static str, usize, usize),
    /// `(type name, size, align)` of the response payload.
    pub response: (&'static str, usize, usize),
    pub qos: RequestQos,
}

/// The table entry of one request service.
pub fn request_info<S: RequestService>() -> RequestInfo {
    RequestInfo {
        name: S::NAME,
        request: layout_of::<S::Request>(),
        response: layout_of::<S::Response>(),
        qos: S::QOS,
    }
}

/// `(type name, size, align)` of a payload as compiled.
fn layout_of<T: ZeroCopySend>() -> (&'static str, usize, usize) {
    (
        // SAFETY: type_name only returns the derive's string; the unsafety is about the
        // caller promising layout equality, which is what the layout table checks.
        unsafe { <T as ZeroCopySend>::type_name() },
        core::mem::size_of::<T>(),
        core::mem::align_of::<T>(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_pinned() {
        let compiled = compiled_layouts();
        assert_eq!(compiled.len(), LAYOUTS.len());
        assert_eq!(
            LAYOUTS.len(),
            topic_table().len() + 2 * request_table().len()
        );
        for ((name, size, align), (pin, pin_size, pin_align)) in compiled.iter().zip(LAYOUTS) {
            assert_eq!(name, pin, "type name differs from its pin");
            assert_eq!(
                (size, align),
                (pin_size, pin_align),
                "{name} changed layout without a version bump"
            );
            assert!(name
                .rsplit_once(".v")
                .is_some_and(|(_, v)| v.parse::<u32>().is_ok()));
        }
    }

    #[test]
    fn names_are_unique_and_namespaced() {
        let mut names: Vec<&str> = topic_table().iter().map(|t| t.name).collect();
        names.extend(request_table().iter().map(|s| s.name));
        for (i, a) in names.iter().enumerate() {
            assert!(a.starts_with("hmctr/"), "{a}");
            assert!(!names[i + 1..].contains(a), "{a} twice");
        }
        let types: Vec<&str> = LAYOUTS.iter().map(|l| l.0).collect();
        for (i, a) in types.iter().enumerate() {
            assert!(!types[i + 1..].contains(a), "{a} twice");
        }
    }

    #[test]
    fn for_each_topic_walks_the_table_in_order() {
        let table = topic_table();
        let mut seen = Vec::new();
        macro_rules! visit {
            ($i:expr, $t:ty) => {
                seen.push(($i, <$t as Topic>::NAME));
            };
        }
        for_each_topic!(visit);
        assert_eq!(seen.len(), TOPIC_COUNT);
        for (k, (i, name)) in seen.iter().enumerate() {
            assert_eq!((*i, *name), (k, table[k].name));
        }
    }

    #[test]
    fn qos_rows_keep_their_values() {
        // Spot checks that the struct-literal rows mean what the old positional ones did.
        assert_eq!(
            ServoState::QOS,
            TopicQos {
                history: 1,
                buffer: 8,
                record_buffer: 1000,
                max_publishers: 1,
                max_subscribers: 16,
                max_nodes: 24,
                event: false,
                cadence: Cadence::Stream { max_gap_ms: 100 },
            }
        );
        assert_eq!(EstopRequest::QOS.buffer, 16);
        assert_eq!(EstopRequest::QOS.max_publishers, 8);
        assert_eq!(ExecutiveControl::QOS.max_servers, 2);
    }

    #[test]
    fn wire_enums_decode_only_known_values() {
        for m in ControllerMode::ALL {
            assert_eq!(ControllerMode::from_u8(m.as_u8()), Some(*m));
        }
        assert_eq!(ControllerMode::from_u8(4), None);
        assert_eq!(EstopAction::from_u8(0), None);
        assert_eq!(FsmState::from_u8(255), None);
    }

    #[test]
    fn text_cuts_at_char_boundary_and_survives_garbage() {
        let t = Text::<4>::new("aéé");
        assert_eq!(t.as_str(), "aé");
        let mut raw = Text::<4>::new("ab");
        // A peer wrote invalid UTF-8 after valid bytes.
        unsafe { (&mut raw as *mut Text<4> as *mut u8).add(2).write(0xff) };
        assert_eq!(raw.as_str(), "ab");
    }
}
