//! Service names, limits and the one opener per service that every process uses, so that all
//! processes of a run open each service with identical settings (iceoryx2 fixes a service's
//! settings at creation; an opener asking for more is refused).
//!
//! # Delivery semantics per channel (documented choice, see ARCHITECTURE.md)
//! | service | direction | delivery | why |
//! |---|---|---|---|
//! | `transitions` | actors -> learner | **lossless with bounded backpressure**: no safe overflow, `DiscardData` at the port, and [`crate::TransitionSender`] retries a batch that reached no subscriber until `send_timeout`, then counts it as dropped | a full learner queue slows the actors down instead of silently losing data; a dead or stalled learner can never hang an actor forever; every transition is delivered or counted |
//! | `weights` | learner -> actors | lossy, latest wins (safe overflow, buffer 1, history 1) | only the newest weights matter; a slow or dead actor must never block the learner; late joiners get the latest at once |
//! | `counters` | every process -> inspectors | lossy, latest wins, history 1, buffer 16 | monitoring must never slow the system; the buffer holds a burst of relayed hosts' records |
//! | `control` | launcher -> all | lossy with history 1, buffer 8 | commands are rare and idempotent (sequence numbers); a late joiner still sees the last command |
//! | `acks` | learner -> actors | lossy, latest wins | a cumulative receipt: only the newest matters |
//! | `pace` | learner -> actors | lossy, latest wins | a level, not an event: only the newest matters |
//! | `run_info` | learner -> joiners | history 1 | the join handshake: version, config hash, shapes |

use crate::error::OpenError;
use crate::payload::{
    Acks, Control, Counters, Pace, RunInfo, TransitionBatchHeader, WeightsHeader,
};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::service_hash::ServiceHash;

/// Service names. They are relative: the run prefix (see [`crate::iox_config`]) isolates runs.
pub mod names {
    /// Transition batches, actors -> learner.
    pub const TRANSITIONS: &str = "navfleet/transitions";
    /// Event paired with `TRANSITIONS`: actors notify after each batch so the learner can block.
    pub const TRANSITIONS_EVENT: &str = "navfleet/transitions";
    /// Weights broadcast, learner -> actors.
    pub const WEIGHTS: &str = "navfleet/weights";
    /// Event paired with `WEIGHTS`: the learner notifies after each publication.
    pub const WEIGHTS_EVENT: &str = "navfleet/weights";
    /// Per-process counters.
    pub const COUNTERS: &str = "navfleet/counters";
    /// Launcher commands.
    pub const CONTROL: &str = "navfleet/control";
    /// The learner's receipts of transitions per actor incarnation.
    pub const ACKS: &str = "navfleet/acks";
    /// The learner's pacing signal.
    pub const PACE: &str = "navfleet/pace";
    /// The learner's run announcement (join handshake).
    pub const RUN_INFO: &str = "navfleet/run_info";
}

/// Capacity settings shared by every process of a run. They must be equal in all processes,
/// so they are derived from one number of the resolved run config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest number of concurrently running actors the run's services accept.
    pub max_actors: usize,
    /// Per-publisher queue length of the transitions service, in batches.
    pub transition_queue: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_actors: 64,
            transition_queue: 64,
        }
    }
}

impl Limits {
    /// The limits of a run that admits `max_actors` concurrent actors (`run.max_actors`); every
    /// process of the run derives the same limits from its config.
    pub fn with_max_actors(max_actors: usize) -> Self {
        Self {
            max_actors,
            ..Self::default()
        }
    }
    /// Publisher slots for per-actor services: every actor plus as many restarted ones whose
    /// dead predecessors still hold a slot until dead-node cleanup runs, plus peers and slack.
    pub fn actor_ports(&self) -> usize {
        2 * self.max_actors + 8
    }
    /// Node slots: actors (and their restarts), learner (and restart), launcher, inspectors.
    pub fn nodes(&self) -> usize {
        2 * self.max_actors + 32
    }
    /// Subscriber slots of the broadcast services (weights, control, run info).
    pub fn broadcast_subscribers(&self) -> usize {
        2 * self.max_actors + 16
    }
    /// Slots for the learner-side ports (learner, a restarted learner, a tap or benchmark).
    pub const LEARNER_PORTS: usize = 4;
    /// Publisher slots of the learner-only services (weights, pace, run_info, acks): the
    /// learner and one restarted learner whose dead predecessor still holds its slot until
    /// dead-node cleanup. Anyone else gets iceoryx2's `ExceedsMaxSupportedPublishers` once both
    /// are taken (and its messages fail the MAC before that).
    pub const LEARNER_PUBLISHERS: usize = 2;
    /// Publisher slots of the launcher-only service (control): one launcher per run.
    pub const LAUNCHER_PUBLISHERS: usize = 1;
    /// Slots for inspectors of counters (launcher, `launcher stats`, `iox2`).
    pub const INSPECTORS: usize = 8;
}

/// The transitions service: `[f32]` observations with a [`TransitionBatchHeader`].
pub type TransitionsService<S> = publish_subscribe::PortFactory<S, [f32], TransitionBatchHeader>;
/// The weights service: `[f32]` parameters with a [`WeightsHeader`].
pub type WeightsService<S> = publish_subscribe::PortFactory<S, [f32], WeightsHeader>;
/// The counters service.
pub type CountersService<S> = publish_subscribe::PortFactory<S, Counters, ()>;
/// The control service.
pub type ControlService<S> = publish_subscribe::PortFactory<S, Control, ()>;
/// The run-info service.
pub type RunInfoService<S> = publish_subscribe::PortFactory<S, RunInfo, ()>;
/// The acks service.
pub type AcksService<S> = publish_subscribe::PortFactory<S, Acks, ()>;
/// The pace service.
pub type PaceService<S> = publish_subscribe::PortFactory<S, Pace, ()>;
/// An event service.
pub type EventService<S> = event::PortFactory<S>;

fn service_name(service: &'static str) -> Result<ServiceName, OpenError> {
    ServiceName::new(service).map_err(|source| OpenError::Name { service, source })
}

fn pub_sub_err(
    service: &'static str,
) -> impl FnOnce(PublishSubscribeOpenOrCreateError) -> OpenError {
    move |source| OpenError::PublishSubscribe { service, source }
}

/// The capacity and delivery settings of one publish-subscribe service.
#[derive(Debug, Clone, Copy)]
struct PubSub {
    max_publishers: usize,
    max_subscribers: usize,
    /// Per-subscriber queue length.
    buffer: usize,
    /// Samples a subscriber may hold at once.
    borrowed: usize,
    history: usize,
    safe_overflow: bool,
}

impl PubSub {
    /// A "latest wins" service: history 1 (a late subscriber gets the newest value at once) and
    /// safe overflow (a publisher never blocks).
    fn latest_wins(
        max_publishers: usize,
        max_subscribers: usize,
        buffer: usize,
        borrowed: usize,
    ) -> Self {
        Self {
            max_publishers,
            max_subscribers,
            buffer,
            borrowed,
            history: 1,
            safe_overflow: true,
        }
    }

    /// A value the learner broadcasts to every process, latest wins, one sample at a time (two
    /// may be borrowed: a subscriber holds the newest valid one while it checks the next).
    fn learner_broadcast(limits: &Limits) -> Self {
        Self::latest_wins(
            Limits::LEARNER_PUBLISHERS,
            limits.broadcast_subscribers(),
            1,
            2,
        )
    }

    fn apply<
        S: Service,
        P: core::fmt::Debug + IceoryxSend + ?Sized,
        H: core::fmt::Debug + ZeroCopySend,
    >(
        self,
        limits: &Limits,
        builder: PubSubBuilder<P, H, S>,
    ) -> PubSubBuilder<P, H, S> {
        builder
            .max_publishers(self.max_publishers)
            .max_subscribers(self.max_subscribers)
            .max_nodes(limits.nodes())
            .subscriber_max_buffer_size(self.buffer)
            .subscriber_max_borrowed_samples(self.borrowed)
            .history_size(self.history)
            .enable_safe_overflow(self.safe_overflow)
    }
}

/// Opens (or creates) a service of a fixed-size payload.
fn open_fixed<S: Service, T: core::fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    limits: &Limits,
    name: &'static str,
    settings: PubSub,
) -> Result<publish_subscribe::PortFactory<S, T, ()>, OpenError> {
    let service = service_name(name)?;
    open_recovering(
        node,
        name,
        &service,
        MessagingPattern::PublishSubscribe,
        || {
            let builder = node.service_builder(&service).publish_subscribe::<T>();
            settings
                .apply(limits, builder)
                .open_or_create()
                .map_err(pub_sub_err(name))
        },
    )
}

/// Opens (or creates) a service of `[f32]` slices with a user header `H`.
fn open_f32_slices<S: Service, H: core::fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    limits: &Limits,
    name: &'static str,
    settings: PubSub,
) -> Result<publish_subscribe::PortFactory<S, [f32], H>, OpenError> {
    let service = service_name(name)?;
    open_recovering(
        node,
        name,
        &service,
        MessagingPattern::PublishSubscribe,
        || {
            let builder = node
                .service_builder(&service)
                .publish_subscribe::<[f32]>()
                .user_header::<H>();
            settings
                .apply(limits, builder)
                .open_or_create()
                .map_err(pub_sub_err(name))
        },
    )
}

/// The event service paired with a publish-subscribe service.
fn open_event<S: Service>(
    node: &Node<S>,
    limits: &Limits,
    name: &'static str,
    max_notifiers: usize,
    max_listeners: usize,
) -> Result<EventService<S>, OpenError> {
    let service = service_name(name)?;
    open_recovering(node, name, &service, MessagingPattern::Event, || {
        node.service_builder(&service)
            .event()
            .max_notifiers(max_notifiers)
            .max_listeners(max_listeners)
            .max_nodes(limits.nodes())
            .open_or_create()
            .map_err(|source| OpenError::Event {
                service: name,
                source,
            })
    })
}

/// Runs `open` (an `open_or_create`); when the service stays stuck in creation, recovers it.
///
/// iceoryx2 creates a service in steps: the static config file (first writable, then made
/// read-only once written), then the dynamic config that lets others connect. A process killed
/// between those steps leaves a service nobody can ever open or create again: every opener
/// waits iceoryx2's creation timeout (1 s) and fails, and so would every restarted actor of the
/// run. (A test that kills actors tens of milliseconds after their start hit exactly this.) Such
/// a service has no users: nobody can connect before the dynamic config exists. So after a
/// second full timeout (a creator that is alive but descheduled has had two seconds for
/// microseconds of work; one stopped inside that window for longer would lose its service, a
/// risk accepted here) the service counts as orphaned. One recoverer per service at a time,
/// under a file lock: it looks once more (a recoverer before it may have made the service
/// whole), removes the remains, and `open` runs once more. The recovery is reported on stderr,
/// never silent.
fn open_recovering<S: Service, T>(
    node: &Node<S>,
    name: &'static str,
    service: &ServiceName,
    pattern: MessagingPattern,
    open: impl Fn() -> Result<T, OpenError>,
) -> Result<T, OpenError> {
    for _ in 0..2 {
        match open() {
            Err(e) if e.stuck_in_creation() => {}
            done => return done,
        }
    }
    let config_file = static_config_path(node, service, pattern);
    let _lock = RecoveryLock::take(name, &config_file)?;
    match open() {
        Err(e) if e.stuck_in_creation() => {}
        done => return done,
    }
    // SAFETY: the service has been stuck in creation for three creation timeouts, so no
    // process uses it: nobody can open it before its creator finishes, and that creator is gone
    // (see above); other recoverers wait for the lock.
    let removed = unsafe { node.force_remove_service(service, pattern) }.map_err(|source| {
        OpenError::RemoveOrphan {
            service: name,
            source,
        }
    })?;
    // iceoryx2 takes a static config that was never made read-only for one that does not
    // exist, so it removes the finalized case only; the unfinalized file goes here.
    let removed_file = !removed
        && match std::fs::remove_file(&config_file) {
            Ok(()) => true,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
            Err(source) => {
                return Err(OpenError::RemoveOrphanFile {
                    service: name,
                    path: config_file,
                    source,
                })
            }
        };
    eprintln!(
        "navfleet: warning: service {name:?} was left half-created by a process that died while \
         creating it; {} and created it again",
        match (removed, removed_file) {
            (true, _) => "removed it by force".to_string(),
            (false, true) => format!("removed its unfinished {}", config_file.display()),
            (false, false) => "found nothing left to remove".to_string(),
        }
    );
    open()
}

/// The lock one recoverer of a stuck service holds (`<static config>.recovering` beside the
/// service's static config, under the run's prefix so that a run's cleanup removes a file a
/// killed recoverer leaves). The kernel drops the lock when its holder dies; a holder that
/// keeps it past [`RecoveryLock::WAIT`] is reported as an error, never waited on forever.
struct RecoveryLock {
    file: std::fs::File,
    path: std::path::PathBuf,
}

impl RecoveryLock {
    /// How long a recoverer waits for another one: three creation timeouts and a margin.
    const WAIT: std::time::Duration = std::time::Duration::from_secs(10);

    fn take(service: &'static str, config_file: &std::path::Path) -> Result<Self, OpenError> {
        let mut name = config_file.as_os_str().to_owned();
        name.push(".recovering");
        let path = std::path::PathBuf::from(name);
        let fail = |source| OpenError::RecoveryLock {
            service,
            path: path.clone(),
            source,
        };
        let file = std::fs::File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(fail)?;
        let deadline = std::time::Instant::now() + Self::WAIT;
        loop {
            match file.try_lock() {
                Ok(()) => return Ok(Self { file, path }),
                Err(std::fs::TryLockError::WouldBlock) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(fail(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        format!("another process held it for {} s", Self::WAIT.as_secs()),
                    )))
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(fail(e)),
            }
        }
    }
}

impl Drop for RecoveryLock {
    fn drop(&mut self) {
        // Removed while still held: a waiter that then locks the unlinked file finds the
        // service whole when it looks again, so it never removes anything.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// Where iceoryx2 keeps the static config file of `service` for `node`'s run: the root's
/// service directory, the run prefix, the hash of the pattern and name, and the suffix.
fn static_config_path<S: Service>(
    node: &Node<S>,
    service: &ServiceName,
    pattern: MessagingPattern,
) -> std::path::PathBuf {
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    let global = &node.config().global;
    let hash = ServiceHash::new::<S::ServiceNameHasher>(service, pattern);
    std::path::PathBuf::from(text(global.root_path().as_bytes()))
        .join(text(global.service.directory.as_bytes()))
        .join(format!(
            "{}{}{}",
            text(global.prefix.as_bytes()),
            hash.as_str(),
            text(global.service.static_config_storage_suffix.as_bytes())
        ))
}

/// Opens (or creates) the transitions service.
pub fn open_transitions<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<TransitionsService<S>, OpenError> {
    open_f32_slices(
        node,
        limits,
        names::TRANSITIONS,
        PubSub {
            max_publishers: limits.actor_ports(),
            max_subscribers: Limits::LEARNER_PORTS,
            buffer: limits.transition_queue,
            borrowed: 2,
            history: 0,
            safe_overflow: false,
        },
    )
}

/// Opens (or creates) the event service paired with the transitions service.
pub fn open_transitions_event<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<EventService<S>, OpenError> {
    open_event(
        node,
        limits,
        names::TRANSITIONS_EVENT,
        limits.actor_ports(),
        Limits::LEARNER_PORTS,
    )
}

/// Opens (or creates) the weights broadcast.
pub fn open_weights<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<WeightsService<S>, OpenError> {
    open_f32_slices(
        node,
        limits,
        names::WEIGHTS,
        PubSub::learner_broadcast(limits),
    )
}

/// Opens (or creates) the event service paired with the weights broadcast.
pub fn open_weights_event<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<EventService<S>, OpenError> {
    open_event(
        node,
        limits,
        names::WEIGHTS_EVENT,
        Limits::LEARNER_PORTS,
        limits.broadcast_subscribers(),
    )
}

/// Records a counters subscriber holds per publisher between two reads. Most publishers are one
/// process each, for which 1 would do (latest wins); but the learner host's bridge publishes
/// every remote process's record through one publisher, in bursts as each host's frames
/// arrive, and with a buffer of 1 an inspector reading once a second kept only the last
/// host's: `launcher stats` of a two-host run missed one host's actors for tens of seconds.
/// 16 holds the records of several hosts' bursts (an actor host sends its actors', its
/// bridge's and its launcher's); readers keep the latest per process either way.
pub const COUNTERS_BUFFER: usize = 16;

/// Opens (or creates) the counters service.
pub fn open_counters<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<CountersService<S>, OpenError> {
    open_fixed::<S, Counters>(
        node,
        limits,
        names::COUNTERS,
        PubSub::latest_wins(
            limits.actor_ports() + Limits::LEARNER_PORTS + 2,
            Limits::INSPECTORS,
            COUNTERS_BUFFER,
            1,
        ),
    )
}

/// Opens (or creates) the control service.
pub fn open_control<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<ControlService<S>, OpenError> {
    open_fixed::<S, Control>(
        node,
        limits,
        names::CONTROL,
        PubSub::latest_wins(
            Limits::LAUNCHER_PUBLISHERS,
            limits.broadcast_subscribers(),
            8,
            2,
        ),
    )
}

/// Opens (or creates) the run-info service.
pub fn open_run_info<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<RunInfoService<S>, OpenError> {
    open_fixed::<S, RunInfo>(
        node,
        limits,
        names::RUN_INFO,
        PubSub::learner_broadcast(limits),
    )
}

/// Opens (or creates) the acks service.
pub fn open_acks<S: Service>(node: &Node<S>, limits: &Limits) -> Result<AcksService<S>, OpenError> {
    open_fixed::<S, Acks>(node, limits, names::ACKS, PubSub::learner_broadcast(limits))
}

/// Opens (or creates) the pace service.
pub fn open_pace<S: Service>(node: &Node<S>, limits: &Limits) -> Result<PaceService<S>, OpenError> {
    open_fixed::<S, Pace>(node, limits, names::PACE, PubSub::learner_broadcast(limits))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::RunInfo;
    use std::os::unix::fs::PermissionsExt;

    /// The static-config files of `prefix`'s services (under the per-user root).
    fn static_configs(prefix: &str) -> Vec<(std::path::PathBuf, Vec<u8>, u32)> {
        crate::leftover_files(prefix)
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "service"))
            .map(|p| {
                let bytes = std::fs::read(&p).unwrap();
                let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
                (p, bytes, mode)
            })
            .collect()
    }

    /// A process killed while it creates a service leaves its static config behind: written
    /// but never finalized (the file keeps its first, writable mode), or finalized with no
    /// dynamic config beside it. No process can open such a service, ever. Both states are
    /// rebuilt here from a real service's file, and the opener must recover the service.
    #[test]
    fn a_service_left_half_created_by_a_dead_creator_is_recreated() {
        let limits = Limits::default();
        for unfinalized in [false, true] {
            let prefix = format!("nft_orphan{}_{}_", std::process::id(), unfinalized as u8);
            let node = crate::create_node::<crate::Ipc>(&prefix, "creator").unwrap();
            let service = open_run_info(&node, &limits).unwrap();
            let saved = static_configs(&prefix);
            assert_eq!(saved.len(), 1, "{saved:?}");
            let name = service_name(names::RUN_INFO).unwrap();
            let computed = static_config_path(&node, &name, MessagingPattern::PublishSubscribe);
            drop(service);
            drop(node);
            assert_eq!(
                crate::leftover_files(&prefix),
                Vec::<std::path::PathBuf>::new()
            );
            let (path, bytes, mode) = &saved[0];
            assert_eq!(path, &computed);
            std::fs::write(path, bytes).unwrap();
            let left = if unfinalized { 0o600 } else { *mode };
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(left)).unwrap();

            // Two processes' worth of openers at once: one recovers, the other waits for its
            // lock and then finds the service whole; both must end up on the same service.
            let barrier = std::sync::Barrier::new(2);
            std::thread::scope(|scope| {
                for who in 0..2u32 {
                    let (prefix, barrier) = (&prefix, &barrier);
                    scope.spawn(move || {
                        let node = crate::create_node::<crate::Ipc>(prefix, "next").unwrap();
                        let service = open_run_info(&node, &limits)
                            .unwrap_or_else(|e| panic!("unfinalized {unfinalized}, {who}: {e:?}"));
                        // The subscriber exists before the publisher sends, then reads.
                        let subscriber =
                            (who == 1).then(|| service.subscriber_builder().create().unwrap());
                        barrier.wait();
                        if who == 0 {
                            let publisher = service.publisher_builder().create().unwrap();
                            let info = RunInfo {
                                obs_dim: 11,
                                ..Default::default()
                            };
                            publisher.send_copy(info).unwrap();
                            barrier.wait();
                            // Held until the other has read (a dropped publisher's samples go).
                            barrier.wait();
                        } else {
                            barrier.wait();
                            let got = subscriber.unwrap().receive().unwrap().map(|s| s.obs_dim);
                            barrier.wait();
                            assert_eq!(got, Some(11), "both openers are on one service");
                        }
                    });
                }
            });
            assert_eq!(
                crate::leftover_files(&prefix),
                Vec::<std::path::PathBuf>::new()
            );
            // The 16-byte marker iceoryx2 keeps by design goes too.
            crate::remove_run_files(&prefix);
        }
    }
}
