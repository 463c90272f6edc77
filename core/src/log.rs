//! Non-panicking output: `println!`/`eprintln!` panic when the write fails (a closed pipe, a full
//! disk under a redirected log), which would turn an ordinary condition into a crash that skips
//! the orderly stop. [`out!`](crate::out) and [`elog!`](crate::elog) write one line the same way
//! but never panic.
//!
//! - stdout: the first failed write marks stdout as gone ([`stdout_gone`]); later lines are
//!   dropped without trying (a reader that closed the pipe, e.g. `launcher ... | head`, wants no
//!   more). The process keeps running.
//! - stderr: a failed write is counted ([`stderr_failures`]) and the line dropped; the next line
//!   is tried again (a full disk may get space back).
//!
//! The text is exactly what `println!`/`eprintln!` would have written: tests and the launcher
//! parse some lines (`ACTOR_SUMMARY ...`, `LEARNER_SUMMARY ...`).

use std::fmt::Arguments;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

static STDOUT_GONE: AtomicBool = AtomicBool::new(false);
static STDERR_FAILURES: AtomicU64 = AtomicU64::new(0);

/// Writes `args` and a newline to `w` and flushes it.
fn write_line(w: &mut impl Write, args: Arguments<'_>) -> std::io::Result<()> {
    w.write_fmt(args)?;
    w.write_all(b"\n")?;
    w.flush()
}

/// Writes one line to stdout unless stdout is gone; returns false if the line was not written.
/// Use [`out!`](crate::out).
pub fn out_line(args: Arguments<'_>) -> bool {
    if STDOUT_GONE.load(Ordering::Relaxed) {
        return false;
    }
    let ok = write_line(&mut std::io::stdout().lock(), args).is_ok();
    if !ok {
        STDOUT_GONE.store(true, Ordering::Relaxed);
    }
    ok
}

/// Writes one line to stderr; returns false (and counts the failure) if it could not.
/// Use [`elog!`](crate::elog).
pub fn err_line(args: Arguments<'_>) -> bool {
    let ok = write_line(&mut std::io::stderr().lock(), args).is_ok();
    if !ok {
        STDERR_FAILURES.fetch_add(1, Ordering::Relaxed);
    }
    ok
}

/// Whether a write to stdout has failed (later [`out!`](crate::out) lines are dropped).
pub fn stdout_gone() -> bool {
    STDOUT_GONE.load(Ordering::Relaxed)
}

/// How many [`elog!`](crate::elog) lines could not be written.
pub fn stderr_failures() -> u64 {
    STDERR_FAILURES.load(Ordering::Relaxed)
}

/// Like `println!`, but never panics: see the [module docs](crate::log). Evaluates to whether the
/// line was written.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::log::out_line(::std::format_args!($($arg)*))
    };
}

/// Like `eprintln!`, but never panics: see the [module docs](crate::log). Evaluates to whether
/// the line was written.
#[macro_export]
macro_rules! elog {
    ($($arg:tt)*) => {
        $crate::log::err_line(::std::format_args!($($arg)*))
    };
}

/// `secs` seconds as a [`Duration`](std::time::Duration), saturating instead of panicking:
/// negative or NaN is zero, too large (or infinite) is [`Duration::MAX`](std::time::Duration::MAX).
pub fn saturating_secs(secs: f64) -> std::time::Duration {
    if secs.is_nan() || secs <= 0.0 {
        return std::time::Duration::ZERO;
    }
    std::time::Duration::try_from_secs_f64(secs).unwrap_or(std::time::Duration::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A writer that fails like a closed pipe.
    struct Broken;
    impl Write for Broken {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::ErrorKind::BrokenPipe.into())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failing_writer_is_an_error_not_a_panic_and_the_text_is_println_s() {
        let e = write_line(&mut Broken, format_args!("x={}", 1)).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::BrokenPipe);
        let mut buf = Vec::new();
        write_line(&mut buf, format_args!("ACTOR_SUMMARY actor={} a=\"b\"", 3)).unwrap();
        assert_eq!(buf, b"ACTOR_SUMMARY actor=3 a=\"b\"\n");
    }

    #[test]
    fn saturating_secs_never_panics() {
        assert_eq!(saturating_secs(1.5), Duration::from_millis(1500));
        assert_eq!(saturating_secs(-3.0), Duration::ZERO);
        assert_eq!(saturating_secs(f64::NAN), Duration::ZERO);
        assert_eq!(saturating_secs(1e300), Duration::MAX);
        assert_eq!(saturating_secs(f64::INFINITY), Duration::MAX);
    }
}
