//! SIGINT/SIGTERM as a flag that a process's main loop polls, so every navfleet process stops in
//! order (flush, final checkpoint, clean iceoryx2 teardown) instead of dying mid-write.
//!
//! Built on `signal-hook`'s `flag` module, in two stages per signal:
//!
//! 1. The **first** SIGINT or SIGTERM only sets a flag: [`stop_requested`] turns true, the main
//!    loop notices it and stops in order, and the process exits with its usual status.
//! 2. A **second** SIGINT or SIGTERM (either one, while the first stop is still under way) exits
//!    the process at once with status 1, without destructors: the escape hatch when the graceful
//!    stop hangs (a second Ctrl-C).
//!
//! For each signal the conditional shutdown is registered *before* the flag: signal-hook runs a
//! signal's actions in registration order, so the shutdown looks at the flag as it was before
//! this signal set it (registered the other way round, the first signal would already exit).
//! The shutdown watches a flag that only signals set, not the one [`request_stop`] sets: a
//! learner that got the launcher's `control/stop` message and then its SIGTERM must still write
//! its final checkpoint.
//!
//! iceoryx2 nodes are created with `SignalHandlingMode::Disabled`
//! (`navfleet_protocol::create_node`), so these handlers are the only ones in a process.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, LazyLock, Once};

/// Set by a SIGINT/SIGTERM; a signal that finds it set exits the process (stage 2).
static SIGNALLED: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));
/// The last SIGINT/SIGTERM received (0: none).
static SIGNAL: LazyLock<Arc<AtomicUsize>> = LazyLock::new(|| Arc::new(AtomicUsize::new(0)));
/// Set by [`request_stop`].
static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// The status a second signal exits with.
const SECOND_SIGNAL_STATUS: i32 = 1;

/// Installs the handlers for SIGINT and SIGTERM (idempotent: later calls do nothing, so a
/// second registration cannot turn the first signal into an immediate exit).
pub fn install() {
    INSTALL.call_once(|| {
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            if let Err(e) = register(sig) {
                // Registration fails only for signals signal-hook forbids (SIGKILL, SIGSTOP...),
                // never for these two; say so rather than run without a graceful stop.
                crate::elog!("navfleet: cannot handle signal {sig}: {e}; it will kill the process");
            }
        }
    });
}

fn register(sig: i32) -> std::io::Result<()> {
    use signal_hook::flag;
    // Order matters, see the module docs: the shutdown first, then the flags it checks.
    flag::register_conditional_shutdown(sig, SECOND_SIGNAL_STATUS, Arc::clone(&SIGNALLED))?;
    flag::register_usize(sig, Arc::clone(&SIGNAL), sig as usize)?;
    flag::register(sig, Arc::clone(&SIGNALLED))?;
    Ok(())
}

/// Whether a stop was requested (by a signal or [`request_stop`]).
pub fn stop_requested() -> bool {
    SIGNALLED.load(Ordering::SeqCst) || REQUESTED.load(Ordering::SeqCst)
}

/// Requests a stop from inside the process (e.g. a control message arrived). Unlike a signal it
/// does not arm the immediate exit of a second signal.
pub fn request_stop() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// The signal that requested the stop, if any (0 = none).
pub fn last_signal() -> i32 {
    SIGNAL.load(Ordering::SeqCst) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One test for the whole process-global state (tests of one binary share it).
    #[test]
    fn a_first_sigterm_sets_the_flag_and_request_stop_does_not_arm_the_fast_exit() {
        install();
        install();
        assert!(!stop_requested());
        request_stop();
        assert!(stop_requested());
        assert!(
            !SIGNALLED.load(Ordering::SeqCst),
            "request_stop must not arm the second-signal exit"
        );
        // SAFETY: raise(3) delivers SIGTERM to this process, whose handler only stores flags
        // (the conditional shutdown sees SIGNALLED false: this is the first signal).
        unsafe {
            libc::raise(libc::SIGTERM);
        }
        assert!(SIGNALLED.load(Ordering::SeqCst));
        assert_eq!(last_signal(), libc::SIGTERM);
    }
}
