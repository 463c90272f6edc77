//! Building blocks shared by the port modules: the wall clock that stamps messages, ports with
//! iceoryx2's default settings on a fixed-size service, and draining a subscriber of a "latest
//! wins" service down to its newest sample.

use crate::error::{PollError, PortError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::time::{SystemTime, UNIX_EPOCH};

/// Wall-clock now in ns since the Unix epoch (0 if the clock is before 1970).
pub fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Receives every pending sample of `subscriber` (on `service`), reading each with `read` and
/// dropping it before the next is received (so a borrow limit of 1 suffices); returns what was
/// read from the newest, or `None` when nothing was pending.
pub(crate) fn drain_latest<S: Service, T: core::fmt::Debug + ZeroCopySend, R>(
    subscriber: &Subscriber<S, T, ()>,
    service: &'static str,
    mut read: impl FnMut(&Sample<S, T, ()>) -> R,
) -> Result<Option<R>, PollError> {
    let mut latest = None;
    while let Some(sample) = subscriber.receive().map_err(PollError::receive(service))? {
        latest = Some(read(&sample));
    }
    Ok(latest)
}

/// A publisher with default settings on the fixed-size service `service` (named `name`).
pub(crate) fn publisher<S: Service, T: core::fmt::Debug + ZeroCopySend>(
    service: &PortFactory<S, T, ()>,
    name: &'static str,
) -> Result<Publisher<S, T, ()>, PortError> {
    service
        .publisher_builder()
        .create()
        .map_err(PortError::publisher(name))
}

/// A subscriber with default settings on the fixed-size service `service` (named `name`).
pub(crate) fn subscriber<S: Service, T: core::fmt::Debug + ZeroCopySend>(
    service: &PortFactory<S, T, ()>,
    name: &'static str,
) -> Result<Subscriber<S, T, ()>, PortError> {
    service
        .subscriber_builder()
        .create()
        .map_err(PortError::subscriber(name))
}
