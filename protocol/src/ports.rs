//! Building blocks shared by the port modules: the wall clock that stamps messages, ports with
//! iceoryx2's default settings on a fixed-size service, signing and sending a record, and draining
//! a subscriber of a "latest wins" service down to its newest sample that passes the MAC.

use crate::auth::{self, RunKey, Signed};
use crate::error::{PollError, PortError, PublishError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::time::{SystemTime, UNIX_EPOCH};

/// Wall-clock now in ns since the Unix epoch (0 if the clock is before 1970).
pub fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Receives every pending sample of `subscriber` (on `service`), refusing (and counting) those
/// whose MAC does not verify under `key`; returns a copy of the newest one that does.
pub(crate) fn drain_latest_valid<S: Service, T: core::fmt::Debug + ZeroCopySend + Signed>(
    subscriber: &Subscriber<S, T, ()>,
    service: &'static str,
    key: &RunKey,
) -> Result<Option<T>, PollError> {
    let mut latest = None;
    while let Some(sample) = subscriber.receive().map_err(PollError::receive(service))? {
        let record: T = *sample;
        drop(sample);
        if auth::accept(key, &record, &[]) {
            latest = Some(record);
        }
    }
    Ok(latest)
}

/// Signs `record` with `key` and sends a copy of it.
pub(crate) fn send_signed<S: Service, T: core::fmt::Debug + ZeroCopySend + Signed>(
    publisher: &Publisher<S, T, ()>,
    service: &'static str,
    key: &RunKey,
    mut record: T,
) -> Result<(), PublishError> {
    key.sign(&mut record, &[]);
    publisher
        .send_copy(record)
        .map(|_| ())
        .map_err(PublishError::send(service))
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
