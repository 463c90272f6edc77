//! Child processes as the launcher starts them (the run's, `launcher join`'s and `launcher
//! sweep`'s): spawned in their own process group with logs appended to `<name>.out`/`.err`,
//! `PR_SET_PDEATHSIG` so none outlives a killed launcher, and the run's secret when given; and
//! signalling, waiting with a deadline, describing an exit and reading a log's tail.

use crate::secret::RunSecret;
use anyhow::{Context, Result};
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// [`spawn_child`] with the run's secret (for the bridge and `launcher join`'s children).
pub(crate) fn spawn_child_secret(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
    secret: &RunSecret,
) -> Result<Child> {
    spawn_child_with(bin, args, log_dir, log_name, Some(secret))
}

pub(crate) fn spawn_child(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
) -> Result<Child> {
    spawn_child_with(bin, args, log_dir, log_name, None)
}

/// [`spawn_child`], handing the child the run's `secret` (`--secret-fd`) when given.
pub(super) fn spawn_child_with(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
    secret: Option<&RunSecret>,
) -> Result<Child> {
    let open_log = |ext: &str| {
        File::options()
            .create(true)
            .append(true)
            .open(log_dir.join(format!("{log_name}.{ext}")))
            .with_context(|| format!("opening log {log_name}.{ext}"))
    };
    let out = open_log("out")?;
    let err = open_log("err")?;
    let mut cmd = Command::new(bin);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        // Own process group: a terminal's Ctrl-C reaches only the launcher, which then stops
        // the children in order.
        .process_group(0);
    if let Some(secret) = secret {
        secret.hand_to(&mut cmd)?;
    }
    // SAFETY: prctl is async-signal-safe; it makes the kernel SIGTERM the child if the launcher
    // dies, so no orphaned actor or learner outlives a killed launcher.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting {}", bin.display()))
}

/// Appends one line to a JSON-lines file.
pub(crate) fn append_line(path: &Path, line: &str) -> Result<()> {
    use std::io::Write;
    let mut f = File::options()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{line}").with_context(|| format!("writing {}", path.display()))
}

/// The last `n` lines of a log file.
pub(crate) fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

pub(crate) fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

pub(crate) fn wait_until(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let start = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        if start.elapsed() >= timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub(crate) fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}
