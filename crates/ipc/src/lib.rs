//! The one place that calls the iceoryx2 API.
//!
//! - [`Ipc::open`] makes a node in this lab's instance (`HMCTR_INSTANCE`) and removes what
//!   dead processes of the same instance left behind, so a process restarted after its peer
//!   was SIGKILLed comes back without manual cleaning.
//! - [`TopicPublisher`] / [`TopicSubscriber`] are typed by a [`Topic`] of `shared_types`, so the
//!   name and the QoS can never disagree between processes.
//! - [`TopicSubscriber::latest`] gives pollers (the servo) the newest sample and its age
//!   without ever waiting; [`TopicWaiter`] lets event-driven processes sleep until a publisher
//!   notifies or a deadline passes.
//!
//! - Every node registers its process in the lab ([`members`]) until it stops; [`liveness`]
//!   tells from that and the live nodes which of the lab's processes are down.
//!
//! Safe overflow is on for every topic and publishers discard rather than wait: a dead, stopped
//! or slow subscriber must never block a publisher (DESIGN.md §6 measured a 2 s stall without).

pub mod liveness;

use core::marker::PhantomData;
use core::time::Duration;
use std::fmt;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared_types::{monotonic_ns, Stamped, Topic};

/// The iceoryx2 service variant every HMCTR process uses (inter-process, shared memory).
pub type Svc = ipc::Service;

/// Environment variable that separates labs and tests on one host.
pub const INSTANCE_ENV: &str = "HMCTR_INSTANCE";

/// The iceoryx2 version this build links: the workspace pins `iceoryx2 = "=0.10.0"`, and a test
/// checks this against what iceoryx2 writes into the services it creates. A process refuses a
/// lab whose services another version created ([`foreign_services`], DESIGN.md §6).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Something went wrong setting up or using IPC. Built only at setup, never per cycle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcError {
    /// What was being done ("open node", "open topic hmctr/servo/state", …).
    pub context: String,
    /// iceoryx2's reason.
    pub reason: String,
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.reason)
    }
}
impl std::error::Error for IpcError {}

fn err(context: impl Into<String>, reason: impl fmt::Debug) -> IpcError {
    IpcError {
        context: context.into(),
        reason: format!("{reason:?}"),
    }
}

/// The instance name from `HMCTR_INSTANCE`, reduced to `[A-Za-z0-9]` (it becomes part of file
/// names); empty means the default lab.
pub fn instance() -> String {
    std::env::var(INSTANCE_ENV)
        .unwrap_or_default()
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .take(32)
        .collect()
}

/// The iceoryx2 config of an instance: its own file prefix, so labs never meet.
pub fn instance_config(instance: &str) -> Result<Config, IpcError> {
    let mut config = Config::default();
    let prefix = format!("hmctr{instance}_");
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| err(format!("instance prefix {prefix}"), e))?;
    Ok(config)
}

/// Why this user cannot join the lab of `instance`, if that is the problem: iceoryx2 keeps its
/// files owner-only, so only the lab's own user (`hmctr` on a lab host) can reach it. A
/// message for the operator, naming the directory, its owner and what to do.
pub fn access_problem(instance: &str) -> Option<String> {
    use nix::unistd::{access, AccessFlags, Uid, User};
    use std::os::unix::fs::MetadataExt;
    let config = instance_config(instance).ok()?;
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    let meta = std::fs::metadata(&root).ok()?;
    if access(&root, AccessFlags::W_OK | AccessFlags::X_OK).is_ok() {
        return None;
    }
    let name = |uid: u32| {
        User::from_uid(Uid::from_raw(uid))
            .ok()
            .flatten()
            .map_or(uid.to_string(), |u| u.name)
    };
    Some(format!(
        "permission denied: the lab's shared memory ({}, mode {:o}) belongs to user {}, and {} \
         may not use it. Run hmctl as the lab's user: members of the hmctr group may \
         `sudo -u {} hmctl …` (scripts/install.sh sets that up)",
        root.display(),
        meta.mode() & 0o7777,
        name(meta.uid()),
        name(Uid::current().as_raw()),
        name(meta.uid()),
    ))
}

/// A process's connection to the lab.
pub struct Ipc {
    node: Node<Svc>,
    instance: String,
    /// After the node: the registration goes once the node has.
    _member: Membership,
}

impl Ipc {
    /// Opens a node named `name` in the instance from `HMCTR_INSTANCE`.
    pub fn open(name: &str) -> Result<Self, IpcError> {
        Self::open_instance(name, &instance())
    }

    /// Opens a node named `name` in an explicit instance.
    pub fn open_instance(name: &str, instance: &str) -> Result<Self, IpcError> {
        let config = instance_config(instance)?;
        let removed = remove_dead_nodes(&config);
        if removed > 0 {
            tracing::info!(removed, "removed resources of dead processes");
        }
        let foreign = foreign_services(&config);
        if !foreign.is_empty() {
            return Err(IpcError {
                context: format!("open node {name} in lab {instance:?}"),
                reason: foreign_message(&foreign),
            });
        }
        let node_name = NodeName::new(name).map_err(|e| err(format!("node name {name}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            // Each process decides what SIGTERM means (hmctr_runtime::signals).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| err(format!("create node {name}"), e))?;
        Ok(Self {
            node,
            instance: instance.to_string(),
            _member: Membership::register(&config, name),
        })
    }

    /// This connection's instance name.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    fn pubsub<T: Topic>(
        &self,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError>
    {
        let q = T::QOS;
        self.refuse_other_versions(T::NAME, "open topic")?;
        self.node
            .service_builder(&service_name(T::NAME)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .history_size(q.history)
            .subscriber_max_buffer_size(q.buffer.max(q.record_buffer))
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .open_or_create()
            .map_err(|e| err(format!("open topic {}", T::NAME), e))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        self.refuse_other_versions(name, "open event")?;
        self.node
            .service_builder(&service_name(name)?)
            .event()
            .max_notifiers(shared_types::EVENT_QOS.max_notifiers)
            .max_listeners(shared_types::EVENT_QOS.max_listeners)
            .max_nodes(shared_types::EVENT_QOS.max_nodes)
            .open_or_create()
            .map_err(|e| err(format!("open event {name}"), e))
    }

    /// A publisher for `T`; it also notifies `T`'s event service if the topic has one.
    pub fn publisher<T: Topic>(&self) -> Result<TopicPublisher<T>, IpcError> {
        let service = self.pubsub::<T>()?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| err(format!("create publisher {}", T::NAME), e))?;
        let notifier = if T::QOS.event {
            Some(
                self.event(T::NAME)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| err(format!("create notifier {}", T::NAME), e))?,
            )
        } else {
            None
        };
        Ok(TopicPublisher {
            service,
            publisher,
            notifier,
            seq: 0,
        })
    }

    /// A subscriber for `T`.
    pub fn subscriber<T: Topic>(&self) -> Result<TopicSubscriber<T>, IpcError> {
        self.subscriber_buffering(T::QOS.buffer)
    }

    /// A subscriber for `T` with a recorder's deep buffer ([`shared_types::TopicQos::record_buffer`]).
    pub fn recording_subscriber<T: Topic>(&self) -> Result<TopicSubscriber<T>, IpcError> {
        self.subscriber_buffering(T::QOS.buffer.max(T::QOS.record_buffer))
    }

    fn subscriber_buffering<T: Topic>(
        &self,
        buffer: usize,
    ) -> Result<TopicSubscriber<T>, IpcError> {
        let subscriber = self
            .pubsub::<T>()?
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| err(format!("create subscriber {}", T::NAME), e))?;
        Ok(TopicSubscriber {
            subscriber,
            buffer,
            latest: None,
            received: 0,
        })
    }

    /// A waiter that sleeps until a publisher of `T` notifies (or a deadline passes).
    pub fn waiter<T: Topic>(&self) -> Result<TopicWaiter<T>, IpcError> {
        if !T::QOS.event {
            return Err(err(
                format!("create listener {}", T::NAME),
                "topic has no event service: poll it",
            ));
        }
        let listener = self
            .event(T::NAME)?
            .listener_builder()
            .create()
            .map_err(|e| err(format!("create listener {}", T::NAME), e))?;
        Ok(TopicWaiter {
            listener,
            _topic: PhantomData,
        })
    }
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| err(format!("service name {name}"), e))
}

/// A process's node in an instance, as the node registry sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The name the process gave its node (`hmctr_servo`, `hmctl`, …).
    pub name: String,
    pub state: NodeLiveness,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeLiveness {
    Alive,
    /// The process died without cleaning up.
    Dead,
    /// This user may not look (another user's node: the `hmctr` group's resources).
    Inaccessible,
}

/// Every node of `instance`, alive or not (names of dead and inaccessible nodes are often
/// unreadable: they come back empty).
pub fn nodes(instance: &str) -> Result<Vec<NodeInfo>, IpcError> {
    let config = instance_config(instance)?;
    let mut out = Vec::new();
    let name_of = |d: Option<&iceoryx2::node::NodeDetails>| {
        d.map(|d| d.name().as_str().to_string()).unwrap_or_default()
    };
    Node::<Svc>::list(&config, |state| {
        match &state {
            NodeState::Alive(view) => out.push(NodeInfo {
                name: name_of(view.details().as_ref()),
                state: NodeLiveness::Alive,
            }),
            NodeState::Dead(view) => out.push(NodeInfo {
                name: name_of(view.details().as_ref()),
                state: NodeLiveness::Dead,
            }),
            NodeState::Inaccessible(_) => out.push(NodeInfo {
                name: String::new(),
                state: NodeLiveness::Inaccessible,
            }),
            NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("list nodes", e))?;
    Ok(out)
}

/// A process's registration in its lab: the file `<root>/<prefix>member_<node name>`, made
/// when it opens its node and removed when it stops (its [`Ipc`] dropped). A process that was
/// killed or panicked leaves it behind. That is what tells a process that died from one that
/// never ran here: iceoryx2 removes a dead node as soon as any process of the lab opens a
/// node or a service, so the dead node itself is gone within moments.
struct Membership(Option<std::path::PathBuf>);

impl Membership {
    fn register(config: &Config, name: &str) -> Membership {
        let path = member_dir(config).join(format!("{}{name}", member_prefix(config)));
        // Best effort: without it this process is only less well reported, never stopped.
        match std::fs::write(&path, std::process::id().to_string()) {
            Ok(()) => Membership(Some(path)),
            Err(e) => {
                tracing::debug!("cannot register {}: {e}", path.display());
                Membership(None)
            }
        }
    }
}

impl Drop for Membership {
    fn drop(&mut self) {
        // A panic is a crash: the lab must go on knowing this process is missing.
        if let (Some(path), false) = (&self.0, std::thread::panicking()) {
            let _ = std::fs::remove_file(path);
        }
    }
}

fn member_dir(config: &Config) -> std::path::PathBuf {
    config.global.root_path().to_string().into()
}

fn member_prefix(config: &Config) -> String {
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes());
    format!("{prefix}member_")
}

/// The node names registered in `instance`: its processes that run now, and those that died
/// without stopping (killed, crashed). A process that stopped by itself is not among them.
pub fn members(instance: &str) -> Result<Vec<String>, IpcError> {
    let config = instance_config(instance)?;
    let prefix = member_prefix(&config);
    let dir = member_dir(&config);
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        // No lab has ever run on this host: nothing is registered.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(err(format!("list members in {}", dir.display()), e)),
    };
    Ok(entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix(&prefix).map(str::to_string)
        })
        .collect())
}

/// Removes the stale resources of every dead node of this instance; returns how many.
pub fn remove_dead_nodes(config: &Config) -> usize {
    let mut removed = 0;
    let _ = Node::<Svc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    });
    removed
}

/// Where POSIX shared memory lives on Linux (iceoryx2's data segments and management).
const SHM_DIR: &str = "/dev/shm";

/// Removes every iceoryx2 file of `instance` — its shared memory, service, node and event
/// files, all named with the instance's prefix — and the node directories left empty. For
/// an instance none of whose processes is alive (a finished test, a stopped lab): a live
/// process loses its services. Returns how many files were removed.
pub fn remove_instance_files(instance: &str) -> usize {
    let prefix = format!("hmctr{instance}_");
    let root = instance_config(instance)
        .map(|c| std::path::PathBuf::from(c.global.root_path().to_string()))
        .unwrap_or_else(|_| std::path::PathBuf::from("/tmp/iceoryx2"));
    let mut removed = 0;
    remove_prefixed(std::path::Path::new(SHM_DIR), &prefix, false, &mut removed);
    remove_prefixed(&root, &prefix, true, &mut removed);
    removed
}

/// Removes an instance's iceoryx2 files when dropped. A test holds one for its instance,
/// declared before everything that uses the instance (locals drop in reverse order; in a
/// struct, make it the last field), so the files go once its processes and nodes are gone.
#[derive(Debug)]
pub struct InstanceFiles(String);

impl InstanceFiles {
    pub fn new(instance: &str) -> Self {
        Self(instance.to_owned())
    }
}

impl Drop for InstanceFiles {
    fn drop(&mut self) {
        remove_instance_files(&self.0);
    }
}

/// Files of `instance` left in shared memory and the iceoryx2 directory.
pub fn instance_files(instance: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("hmctr{instance}_");
    let mut found = Vec::new();
    let mut todo = vec![std::path::PathBuf::from(SHM_DIR)];
    if let Ok(c) = instance_config(instance) {
        todo.push(c.global.root_path().to_string().into());
    }
    while let Some(dir) = todo.pop() {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                if !dir.starts_with(SHM_DIR) {
                    todo.push(e.path());
                }
            } else if e.file_name().to_string_lossy().starts_with(&prefix) {
                found.push(e.path());
            }
        }
    }
    found
}

/// Removes files starting with `prefix` in `dir` (and below it with `recurse`, removing
/// directories that end up empty). Errors are skipped: another process may clean at once.
fn remove_prefixed(dir: &std::path::Path, prefix: &str, recurse: bool, removed: &mut usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let Ok(kind) = e.file_type() else { continue };
        if kind.is_dir() {
            if recurse {
                remove_prefixed(&path, prefix, true, removed);
                // Only succeeds when empty; a directory of another instance stays.
                if e.file_name()
                    .to_string_lossy()
                    .bytes()
                    .all(|b| b.is_ascii_digit())
                {
                    let _ = std::fs::remove_dir(&path);
                }
            }
        } else if e.file_name().to_string_lossy().starts_with(prefix)
            && std::fs::remove_file(&path).is_ok()
        {
            *removed += 1;
        }
    }
}

/// Why a publish failed. Small and allocation-free: it is built inside the servo's cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublishError {
    /// No sample could be loaned (all in use by slow subscribers).
    Loan,
    /// The sample could not be delivered.
    Send,
}

/// A typed publisher that stamps `seq` and `stamp_ns`.
pub struct TopicPublisher<T: Topic> {
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>,
    publisher: Publisher<Svc, T, ()>,
    notifier: Option<Notifier<Svc>>,
    seq: u64,
}

impl<T: Topic> TopicPublisher<T> {
    /// Stamps `value` with the next sequence number and the current time, and sends it.
    pub fn publish(&mut self, mut value: T) -> Result<u64, PublishError> {
        self.seq += 1;
        value.set_header(self.seq, monotonic_ns());
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|_| PublishError::Loan)?;
        sample
            .write_payload(value)
            .send()
            .map_err(|_| PublishError::Send)?;
        self.notify();
        Ok(self.seq)
    }

    /// Fills a default-initialised sample in shared memory (for payloads too large for the
    /// stack, such as stereo frames), stamps and sends it.
    pub fn publish_in_place(&mut self, fill: impl FnOnce(&mut T)) -> Result<u64, PublishError>
    where
        T: PlacementDefault,
    {
        self.seq += 1;
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|_| PublishError::Loan)?;
        // SAFETY: placement_default initialises every byte of the loaned payload in place.
        let mut sample = unsafe {
            T::placement_default(sample.payload_mut().as_mut_ptr());
            sample.assume_init()
        };
        let payload = sample.payload_mut();
        fill(payload);
        payload.set_header(self.seq, monotonic_ns());
        sample.send().map_err(|_| PublishError::Send)?;
        self.notify();
        Ok(self.seq)
    }

    fn notify(&self) {
        if let Some(n) = &self.notifier {
            // A missing listener is not an error; a failed notify only delays a waiter until
            // its deadline.
            let _ = n.notify();
        }
    }

    /// The sequence number of the last sample sent (0 before the first).
    pub fn last_seq(&self) -> u64 {
        self.seq
    }

    /// Hands the topic's history (its last samples) to subscribers that arrived since the last
    /// send: iceoryx2 connects new subscribers only when the publisher sends or updates its
    /// connections, so a latched topic's publisher calls this in its loop.
    pub fn deliver_history(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        // A failed update only delays a late subscriber until the next call.
        let _ = self.publisher.update_connections();
    }

    /// How many subscribers the topic has now, in any process: a producer of costly samples
    /// (stereo pairs) makes them only while someone listens.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// A typed subscriber that keeps the newest sample for pollers.
pub struct TopicSubscriber<T: Topic> {
    subscriber: Subscriber<Svc, T, ()>,
    /// Samples it buffers: a drain takes at most these (and one more that came meanwhile).
    buffer: usize,
    latest: Option<T>,
    received: u64,
}

/// The newest sample of a topic and how old it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latest<T> {
    pub sample: T,
    /// `now - stamp_ns`, ns (0 if the stamp is in the future).
    pub age_ns: u64,
    /// Whether this sample arrived in this call (false: kept from an earlier call).
    pub fresh: bool,
}

impl<T: Topic + Copy> TopicSubscriber<T> {
    /// Takes every waiting sample without blocking and returns the newest one seen so far, with
    /// its age at `now_ns`. Never waits; the caller decides what "too old" means.
    pub fn latest(&mut self, now_ns: u64) -> Option<Latest<T>> {
        let mut fresh = false;
        // A bounded drain: the buffer holds at most `buffer` samples.
        for _ in 0..=self.buffer {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    self.latest = Some(*sample);
                    self.received += 1;
                    fresh = true;
                }
                _ => break,
            }
        }
        self.latest.map(|sample| Latest {
            sample,
            age_ns: now_ns.saturating_sub(sample.stamp_ns()),
            fresh,
        })
    }

    /// Takes every waiting sample without blocking and hands each to `f` in order (for topics
    /// where every sample matters, such as e-stop requests). Returns how many.
    pub fn drain(&mut self, mut f: impl FnMut(&T)) -> usize {
        let mut n = 0;
        for _ in 0..=self.buffer {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(&sample);
                    self.latest = Some(*sample);
                    self.received += 1;
                    n += 1;
                }
                _ => break,
            }
        }
        n
    }

    /// Samples received since this subscriber was made.
    pub fn received(&self) -> u64 {
        self.received
    }
}

impl<T: Topic> TopicSubscriber<T> {
    /// Borrows each waiting sample in turn without copying it (for large payloads).
    pub fn drain_ref(&mut self, mut f: impl FnMut(&T)) -> usize {
        let mut n = 0;
        while let Ok(Some(sample)) = self.subscriber.receive() {
            f(&sample);
            self.received += 1;
            n += 1;
        }
        n
    }
}

/// Sleeps until a publisher of `T` notifies; see [`Ipc::waiter`].
pub struct TopicWaiter<T: Topic> {
    listener: Listener<Svc>,
    _topic: PhantomData<T>,
}

impl<T: Topic> TopicWaiter<T> {
    /// Blocks for at most `timeout`; true if a publisher notified. Never spins.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        let mut notified = false;
        self.listener
            .timed_wait(|_| notified = true, timeout)
            .map_err(|e| err(format!("wait on {}", T::NAME), e))?;
        Ok(notified)
    }
}

// ---------------------------------------------------------------------------------------------
// Request-response (operator intent: stimuli, plans, model commands). Never on the servo path.
// ---------------------------------------------------------------------------------------------

use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use shared_types::RequestService;

/// Why a request got no answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RequestError {
    /// No server is running for the service.
    NoServer(&'static str),
    /// The server did not answer within the timeout.
    Timeout(&'static str, Duration),
    /// iceoryx2 failed to send or receive.
    Ipc(String),
}

impl fmt::Display for RequestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RequestError::NoServer(s) => write!(f, "no process serves {s} (is it running?)"),
            RequestError::Timeout(s, d) => write!(f, "{s} did not answer within {d:?}"),
            RequestError::Ipc(e) => write!(f, "{e}"),
        }
    }
}
impl std::error::Error for RequestError {}

type RrFactory<S> = iceoryx2::service::port_factory::request_response::PortFactory<
    Svc,
    <S as RequestService>::Request,
    (),
    <S as RequestService>::Response,
    (),
>;

impl Ipc {
    fn request_response<S: RequestService>(&self) -> Result<RrFactory<S>, IpcError> {
        self.refuse_other_versions(S::NAME, "open service")?;
        self.node
            .service_builder(&service_name(S::NAME)?)
            .request_response::<S::Request, S::Response>()
            .max_clients(S::QOS.max_clients)
            .max_servers(S::QOS.max_servers)
            .max_nodes(S::QOS.max_nodes)
            .max_active_requests_per_client(S::QOS.max_active_requests_per_client)
            .max_response_buffer_size(S::QOS.max_response_buffer_size)
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            .open_or_create()
            .map_err(|e| err(format!("open service {}", S::NAME), e))
    }

    /// A client of the request service `S`.
    pub fn client<S: RequestService>(&self) -> Result<ServiceClient<S>, IpcError> {
        let client = self
            .request_response::<S>()?
            .client_builder()
            .create()
            .map_err(|e| err(format!("create client {}", S::NAME), e))?;
        Ok(ServiceClient { client, seq: 0 })
    }

    /// The server of the request service `S`.
    pub fn server<S: RequestService>(&self) -> Result<ServiceServer<S>, IpcError> {
        let server = self
            .request_response::<S>()?
            .server_builder()
            .create()
            .map_err(|e| err(format!("create server {}", S::NAME), e))?;
        Ok(ServiceServer { server })
    }
}

/// Sends requests and waits (bounded) for their answers.
pub struct ServiceClient<S: RequestService> {
    client: Client<Svc, S::Request, (), S::Response, ()>,
    seq: u64,
}

impl<S: RequestService> ServiceClient<S> {
    /// Sends `request` (stamped) and waits up to `timeout` for the first answer.
    pub fn request(
        &mut self,
        mut request: S::Request,
        timeout: Duration,
    ) -> Result<S::Response, RequestError> {
        self.seq += 1;
        request.set_header(self.seq, monotonic_ns());
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| RequestError::Ipc(format!("send to {}: {e:?}", S::NAME)))?;
        let deadline = std::time::Instant::now() + timeout;
        loop {
            match pending.receive() {
                Ok(Some(response)) => return Ok(*response),
                Ok(None) => {}
                Err(e) => {
                    return Err(RequestError::Ipc(format!(
                        "receive from {}: {e:?}",
                        S::NAME
                    )))
                }
            }
            if std::time::Instant::now() >= deadline {
                return Err(if pending.number_of_server_connections() == 0 {
                    RequestError::NoServer(S::NAME)
                } else {
                    RequestError::Timeout(S::NAME, timeout)
                });
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

/// Answers requests; polled by its owner's loop.
pub struct ServiceServer<S: RequestService> {
    server: Server<Svc, S::Request, (), S::Response, ()>,
}

impl<S: RequestService> ServiceServer<S> {
    /// Answers every waiting request with `handle`; returns how many. Never waits.
    pub fn serve(&self, mut handle: impl FnMut(&S::Request) -> S::Response) -> usize {
        let mut n = 0;
        while let Ok(Some(active)) = self.server.receive() {
            let mut response = handle(&active);
            // The answer carries the request's sequence number.
            response.set_header(active.seq(), monotonic_ns());
            if let Err(e) = active.send_copy(response) {
                tracing::warn!("{}: answer not delivered: {e:?}", S::NAME);
            }
            n += 1;
        }
        n
    }
}

// ---------------------------------------------------------------------------------------------
// The iceoryx2 version check (DESIGN.md §6). iceoryx2 writes its version into every service's
// static config file (`<root>/services/<prefix><hash>.service`, TOML) and refuses to open a
// service of another version, but only with `VersionMismatch`. Worse, the version is part of
// other resources' names (the node-management segment), so a build whose files are named or
// laid out differently would silently create services of its own and never meet its peers.
// So the files are read here directly, by service name, independent of iceoryx2's own parser.
// ---------------------------------------------------------------------------------------------

/// A service of a lab created by a process built with another iceoryx2 version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ForeignService {
    /// The service name (`hmctr/servo/state`).
    pub name: String,
    /// The iceoryx2 version that created it (`0.9.3`).
    pub version: String,
    /// Its static config file.
    pub file: std::path::PathBuf,
}

/// The services of the lab of `config` (its file prefix) that another iceoryx2 version
/// created. Unreadable files (being created, another user's) are left to iceoryx2.
pub fn foreign_services(config: &Config) -> Vec<ForeignService> {
    let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
    let suffix = String::from_utf8_lossy(
        config
            .global
            .service
            .static_config_storage_suffix
            .as_bytes(),
    )
    .into_owned();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut out: Vec<ForeignService> = entries
        .flatten()
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with(&prefix) && n.ends_with(&suffix)
        })
        .filter_map(|e| {
            let text = std::fs::read_to_string(e.path()).ok()?;
            let (name, version) = service_file_version(&text)?;
            (version != ICEORYX2_VERSION).then(|| ForeignService {
                name,
                version,
                file: e.path(),
            })
        })
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// `(service name, iceoryx2 version)` from a service's static config file.
fn service_file_version(text: &str) -> Option<(String, String)> {
    let (mut name, mut major, mut minor, mut patch) = (None, None, None, None);
    let mut table = String::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            table = line.to_string();
            continue;
        }
        let Some((key, value)) = line.split_once('=') else {
            continue;
        };
        let (key, value) = (key.trim(), value.trim());
        match (table.as_str(), key) {
            ("", "service_name") => name = Some(value.trim_matches('"').to_string()),
            ("[iceoryx2_version]", "major") => major = value.parse::<u16>().ok(),
            ("[iceoryx2_version]", "minor") => minor = value.parse::<u16>().ok(),
            ("[iceoryx2_version]", "patch") => patch = value.parse::<u16>().ok(),
            _ => {}
        }
    }
    Some((name?, format!("{}.{}.{}", major?, minor?, patch?)))
}

/// What an operator reads when services of another iceoryx2 version are in the lab.
fn foreign_message(foreign: &[ForeignService]) -> String {
    let mut versions: Vec<&str> = foreign.iter().map(|f| f.version.as_str()).collect();
    versions.sort_unstable();
    versions.dedup();
    let names: Vec<&str> = foreign.iter().map(|f| f.name.as_str()).take(4).collect();
    let more = foreign.len().saturating_sub(names.len());
    let files: Vec<String> = foreign
        .iter()
        .take(4)
        .map(|f| f.file.display().to_string())
        .collect();
    format!(
        "{} {}{} created by a process built with iceoryx2 {}; this process is built with \
         iceoryx2 {ICEORYX2_VERSION}, and processes of different iceoryx2 versions never \
         meet. Build every process of the lab from one workspace (one iceoryx2 pin); if no \
         such process runs any more, remove {}",
        if foreign.len() == 1 {
            "service"
        } else {
            "services"
        },
        names.join(", "),
        if more > 0 {
            format!(" and {more} more were")
        } else if foreign.len() == 1 {
            " was".into()
        } else {
            " were".into()
        },
        versions.join(" and "),
        files.join(" "),
    )
}

impl Ipc {
    /// Refuses `name` if a process of another iceoryx2 version created it.
    fn refuse_other_versions(&self, name: &str, what: &str) -> Result<(), IpcError> {
        let foreign: Vec<ForeignService> = foreign_services(self.node.config())
            .into_iter()
            .filter(|f| f.name == name)
            .collect();
        if foreign.is_empty() {
            return Ok(());
        }
        Err(IpcError {
            context: format!("{what} {name}"),
            reason: foreign_message(&foreign),
        })
    }
}

#[cfg(test)]
mod version_tests {
    use super::*;
    use shared_types::{ExecutiveControl, MasterState, RequestService, ServoState};

    /// Removes a planted file even when an assertion fails.
    struct Planted(std::path::PathBuf);
    impl Drop for Planted {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    fn service_file(config: &Config, name: &str) -> (std::path::PathBuf, String) {
        let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
        let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
        std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .filter_map(|e| Some((e.path(), std::fs::read_to_string(e.path()).ok()?)))
            .find(|(_, t)| service_file_version(t).is_some_and(|(n, _)| n == name))
            .unwrap_or_else(|| panic!("no service file for {name}"))
    }

    #[test]
    fn the_version_const_is_what_iceoryx2_writes() {
        let instance = format!("ipcverconst{}", std::process::id());
        let _files = InstanceFiles::new(&instance);
        let ipc = Ipc::open_instance("ver_const", &instance).unwrap();
        let _p = ipc.publisher::<MasterState>().unwrap();
        let (_, text) = service_file(&instance_config(&instance).unwrap(), MasterState::NAME);
        assert_eq!(
            service_file_version(&text),
            Some((MasterState::NAME.to_string(), ICEORYX2_VERSION.to_string()))
        );
        assert!(foreign_services(&instance_config(&instance).unwrap()).is_empty());
    }

    #[test]
    fn services_of_another_iceoryx2_version_are_refused_naming_both_versions() {
        let instance = format!("ipcver{}", std::process::id());
        let _files = InstanceFiles::new(&instance);
        let config = instance_config(&instance).unwrap();
        let ipc = Ipc::open_instance("ver_a", &instance).unwrap();
        let _p = ipc.publisher::<MasterState>().unwrap();
        let (_, real) = service_file(&config, MasterState::NAME);
        let dir = std::path::PathBuf::from(config.global.service_dir().to_string());

        // A peer built with iceoryx2 0.9.3 made hmctr/servo/state; its file name (hash) is not
        // the one this version computes, so iceoryx2 alone would silently create a second
        // service and the two processes would never meet.
        let planted = Planted(dir.join(format!("hmctr{instance}_{}.service", "0".repeat(40))));
        let fake = real
            .replace(MasterState::NAME, ServoState::NAME)
            .replace("minor = 10", "minor = 9")
            .replace("patch = 0", "patch = 3");
        assert_ne!(fake, real);
        std::fs::write(&planted.0, fake).unwrap();

        let e = ipc.subscriber::<ServoState>().err().expect("refused");
        let msg = e.to_string();
        assert!(msg.contains("open topic hmctr/servo/state"), "{msg}");
        assert!(msg.contains("iceoryx2 0.9.3"), "{msg}");
        assert!(
            msg.contains(&format!("iceoryx2 {ICEORYX2_VERSION}")),
            "{msg}"
        );
        assert!(msg.contains(&planted.0.display().to_string()), "{msg}");
        // Its topics of this version still open; a request service is checked the same way.
        assert!(ipc.subscriber::<MasterState>().is_ok());
        assert!(ipc.client::<ExecutiveControl>().is_ok());
        // A process that joins this lab now is refused at once, naming the same.
        let e = Ipc::open_instance("ver_b", &instance)
            .err()
            .expect("refused at open");
        let msg = e.to_string();
        assert!(
            msg.contains("hmctr/servo/state") && msg.contains("0.9.3"),
            "{msg}"
        );
        assert!(msg.contains(ICEORYX2_VERSION), "{msg}");

        // The same for a request service, with the version iceoryx2 itself would reject.
        let planted_rr = Planted(dir.join(format!("hmctr{instance}_{}.service", "1".repeat(40))));
        std::fs::write(
            &planted_rr.0,
            real.replace(MasterState::NAME, ExecutiveControl::NAME)
                .replace("patch = 0", "patch = 1"),
        )
        .unwrap();
        let e = ipc.client::<ExecutiveControl>().err().expect("refused");
        let msg = e.to_string();
        assert!(
            msg.contains("open service hmctr/executive/control") && msg.contains("0.10.1"),
            "{msg}"
        );

        drop((planted, planted_rr));
        assert!(Ipc::open_instance("ver_c", &instance).is_ok());
        assert!(ipc.subscriber::<ServoState>().is_ok());
    }

    #[test]
    fn the_service_file_parser_reads_name_and_version() {
        let text = "service_hash = \"ab\"\nservice_name = \"hmctr/x\"\nattributes = []\n\n\
                    [iceoryx2_version]\nmajor = 1\nminor = 2\npatch = 3\n\n\
                    [messaging_pattern.Event]\nmax_nodes = 24\n";
        assert_eq!(
            service_file_version(text),
            Some(("hmctr/x".into(), "1.2.3".into()))
        );
        // Half-written: no verdict.
        assert_eq!(
            service_file_version("service_name = \"hmctr/x\"\n[iceoryx2_version]\nmajor = 1\n"),
            None
        );
    }
}
