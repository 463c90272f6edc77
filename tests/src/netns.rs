//! Network namespaces for multi-host tests: a learner "host" and actor "hosts" on this machine,
//! each its own network stack, joined by veth pairs with addresses of their own (10.77.k.1 on
//! the learner side, 10.77.k.2 on actor host k), torn down when dropped (processes inside are
//! killed first: `ip netns del` alone leaves them running). Needs root (CAP_SYS_ADMIN and
//! CAP_NET_ADMIN); [`Hosts::create`] says plainly when namespaces cannot be made.

use std::process::Command;

/// One learner namespace and `n` actor namespaces, star-linked.
#[derive(Debug)]
pub struct Hosts {
    /// The learner host's namespace name.
    pub learner: String,
    /// The actor hosts' namespace names (host k at index k - 1).
    pub actors: Vec<String>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("running `ip {}`: {e}", args.join(" ")))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}`: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

impl Hosts {
    /// Creates the namespaces and links; `Err` says why they cannot be made here (not root, no
    /// `ip`, no CAP_NET_ADMIN), for the caller to report as a skip.
    pub fn create(tag: &str, n: usize) -> Result<Self, String> {
        // Short unique names: the pid and a counter (interface names are per namespace).
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let base = format!(
            "nf{}{}{k}",
            &tag[..tag.len().min(4)],
            std::process::id() % 100_000
        );
        let hosts = Hosts {
            learner: format!("{base}l"),
            actors: (1..=n).map(|i| format!("{base}a{i}")).collect(),
        };
        // Drop tears down whatever was made, also on an error half-way.
        ip(&["netns", "add", &hosts.learner])?;
        for (i, a) in hosts.actors.iter().enumerate() {
            let k = i + 1;
            ip(&["netns", "add", a])?;
            let (vl, va) = (format!("vl{k}"), format!("va{k}"));
            ip(&[
                "link",
                "add",
                &vl,
                "netns",
                &hosts.learner,
                "type",
                "veth",
                "peer",
                "name",
                &va,
                "netns",
                a,
            ])?;
            ip(&[
                "-n",
                &hosts.learner,
                "addr",
                "add",
                &format!("10.77.{k}.1/24"),
                "dev",
                &vl,
            ])?;
            ip(&[
                "-n",
                a,
                "addr",
                "add",
                &format!("10.77.{k}.2/24"),
                "dev",
                &va,
            ])?;
            ip(&["-n", &hosts.learner, "link", "set", &vl, "up"])?;
            ip(&["-n", a, "link", "set", &va, "up"])?;
            ip(&["-n", a, "link", "set", "lo", "up"])?;
        }
        ip(&["-n", &hosts.learner, "link", "set", "lo", "up"])?;
        Ok(hosts)
    }

    /// The learner host's address as actor host `k` (1-based) reaches it.
    pub fn learner_addr(k: usize) -> String {
        format!("10.77.{k}.1")
    }

    /// `cmd` run inside namespace `ns` (`ip netns exec NS PROGRAM ARGS...`).
    pub fn command(ns: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program);
        c
    }

    /// Takes actor host `k`'s link down (`up = false`) or up again.
    pub fn set_link(&self, k: usize, up: bool) -> Result<(), String> {
        let state = if up { "up" } else { "down" };
        ip(&[
            "-n",
            &self.actors[k - 1],
            "link",
            "set",
            &format!("va{k}"),
            state,
        ])
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in self.actors.iter().chain(std::iter::once(&self.learner)) {
            if let Ok(o) = Command::new("ip").args(["netns", "pids", ns]).output() {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                    if let Ok(p) = pid.parse::<i32>() {
                        // SAFETY: kill(2) on a pid listed in our own test namespace.
                        unsafe {
                            libc::kill(p, libc::SIGKILL);
                        }
                    }
                }
            }
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// Certificate files for a mutual-TLS test, made with the `openssl` command.
#[derive(Debug, Clone)]
pub struct Certs {
    /// The run's CA.
    pub ca: std::path::PathBuf,
    /// The learner host's certificate and key (IP SANs of every learner address).
    pub learner: (std::path::PathBuf, std::path::PathBuf),
    /// An actor host's certificate and key, signed by the same CA.
    pub actor: (std::path::PathBuf, std::path::PathBuf),
    /// A certificate and key signed by another CA (must be refused).
    pub rogue: (std::path::PathBuf, std::path::PathBuf),
}

fn openssl(dir: &std::path::Path, args: &[&str]) {
    let o = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("running openssl (install the openssl package)");
    assert!(
        o.status.success(),
        "openssl {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Makes a CA, a learner certificate for `learner_ips`, an actor certificate, and a rogue CA
/// with its own certificate, in `dir` (P-256 keys, one day).
pub fn make_certs(dir: &std::path::Path, learner_ips: &[String]) -> Certs {
    let ca = |name: &str| {
        openssl(
            dir,
            &[
                "req",
                "-x509",
                "-new",
                "-newkey",
                "ec",
                "-pkeyopt",
                "ec_paramgen_curve:P-256",
                "-nodes",
                "-keyout",
                &format!("{name}.key"),
                "-out",
                &format!("{name}.crt"),
                "-days",
                "1",
                "-subj",
                &format!("/CN={name}"),
                "-addext",
                "basicConstraints=critical,CA:TRUE",
                "-addext",
                "keyUsage=critical,keyCertSign,cRLSign",
            ],
        )
    };
    let leaf = |name: &str, ca: &str, ext: &str| {
        openssl(
            dir,
            &[
                "req",
                "-new",
                "-newkey",
                "ec",
                "-pkeyopt",
                "ec_paramgen_curve:P-256",
                "-nodes",
                "-keyout",
                &format!("{name}.key"),
                "-out",
                &format!("{name}.csr"),
                "-subj",
                &format!("/CN={name}"),
            ],
        );
        std::fs::write(dir.join(format!("{name}.ext")), ext).unwrap();
        openssl(
            dir,
            &[
                "x509",
                "-req",
                "-in",
                &format!("{name}.csr"),
                "-CA",
                &format!("{ca}.crt"),
                "-CAkey",
                &format!("{ca}.key"),
                "-CAcreateserial",
                "-days",
                "1",
                "-out",
                &format!("{name}.crt"),
                "-extfile",
                &format!("{name}.ext"),
            ],
        );
        (
            dir.join(format!("{name}.crt")),
            dir.join(format!("{name}.key")),
        )
    };
    ca("ca");
    ca("rogueca");
    let sans: Vec<String> = learner_ips.iter().map(|ip| format!("IP:{ip}")).collect();
    let learner = leaf(
        "learner",
        "ca",
        &format!(
            "subjectAltName={}\nextendedKeyUsage=serverAuth,clientAuth\nbasicConstraints=CA:FALSE\n",
            sans.join(",")
        ),
    );
    let client = "subjectAltName=DNS:actor\nextendedKeyUsage=clientAuth,serverAuth\nbasicConstraints=CA:FALSE\n";
    let actor = leaf("actor", "ca", client);
    let rogue = leaf("rogue", "rogueca", client);
    Certs {
        ca: dir.join("ca.crt"),
        learner,
        actor,
        rogue,
    }
}
