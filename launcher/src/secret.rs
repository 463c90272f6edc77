//! The run's secret on the launcher's side: drawn from the OS once per run (the one place in
//! navfleet that uses unseeded randomness, on purpose: a secret must not be reproducible from the
//! run's files), installed for the launcher's own ports, and handed to each child it spawns
//! through an inherited pipe (`--secret-fd N`), never through a file, argv or the environment.

use anyhow::{Context, Result};
use navfleet_protocol::auth::{self, RunKey, SECRET_LEN};
use std::process::Command;

/// The secret of one run.
#[derive(Debug)]
pub(crate) struct RunSecret {
    key: RunKey,
}

impl RunSecret {
    /// Draws a fresh secret from the OS (`getrandom(2)`) and installs it for this process's
    /// ports.
    pub(crate) fn generate() -> Result<Self> {
        let key = RunKey::from_bytes(os_random()?);
        auth::install(key.clone()).context("installing the run's secret")?;
        Ok(Self { key })
    }

    /// Makes the child that `cmd` starts inherit the secret (adds `--secret-fd N`).
    pub(crate) fn hand_to(&self, cmd: &mut Command) -> Result<()> {
        auth::hand_secret(cmd, &self.key).context("creating the pipe for the run's secret")
    }
}

/// `SECRET_LEN` bytes from the kernel's CSPRNG.
fn os_random() -> Result<[u8; SECRET_LEN]> {
    let mut buf = [0u8; SECRET_LEN];
    let mut got = 0;
    while got < buf.len() {
        // SAFETY: writes at most `len - got` bytes into the rest of `buf`.
        let n = unsafe {
            libc::getrandom(
                buf[got..].as_mut_ptr() as *mut libc::c_void,
                buf.len() - got,
                0,
            )
        };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return Err(e).context("drawing the run's secret from getrandom(2)");
        }
        got += n as usize;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_fresh_per_draw() {
        let (a, b) = (os_random().unwrap(), os_random().unwrap());
        assert_ne!(a, b);
        assert_ne!(a, [0; SECRET_LEN]);
    }

    #[test]
    fn a_child_reads_the_secret_from_its_pipe_and_argv_shows_only_the_fd() {
        // `sh` reads the pipe the way a learner does (fd from argv) and prints the bytes as hex.
        let key = [0x3cu8; SECRET_LEN];
        let secret = RunSecret {
            key: RunKey::from_bytes(key),
        };
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "od -An -tx1 -v <&\"$2\" | tr -d ' \\n'", "sh"]);
        secret.hand_to(&mut cmd).unwrap();
        let args: Vec<String> = cmd
            .get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        assert_eq!(args[args.len() - 2], "--secret-fd");
        let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
        assert!(args.iter().all(|a| !a.contains(&hex)));
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{out:?}");
        assert_eq!(String::from_utf8_lossy(&out.stdout), hex);
    }
}
