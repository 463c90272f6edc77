//! A fault-injecting TCP relay for the multi-host tests and benchmarks: it listens on one
//! address, forwards every connection to another, and on the way delays every chunk, holds some
//! chunks back as a lost segment would be, and cuts the link (forwards nothing either way) while
//! a control file exists. This kernel has no `netem` qdisc, so delay, loss and partitions are
//! made here, between the hosts' namespaces.
//!
//! Loss on a TCP stream is not lost bytes: the kernel retransmits, and the application sees the
//! stream stall until the retransmission arrives, with everything behind it waiting. So a
//! "lost" chunk (probability `--loss`, seeded) is delivered `--rto-ms` late (default 200 ms,
//! Linux's minimum retransmission timeout), in order. A partition forwards nothing in either
//! direction, accepts new connections but forwards nothing on them either (as a SYN that gets
//! no answer until the link heals), and keeps whatever was in flight for when it heals; a peer
//! that gives up on its connection meanwhile closes it, and the relay closes the other side.
//!
//! Bounded: it serves only the addresses it is given (the test's own namespaces) and exits
//! after `--max-seconds`.

use anyhow::{Context, Result};
use clap::Parser;
use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "fault-injecting TCP relay for navfleet's multi-host tests")]
struct Cli {
    /// Address to listen on (host:port).
    #[arg(long)]
    listen: String,
    /// Address to forward to (host:port).
    #[arg(long)]
    to: String,
    /// Delay added to every chunk, each direction, ms.
    #[arg(long, default_value_t = 0)]
    delay_ms: u64,
    /// Probability that a chunk is "lost": delivered `--rto-ms` late.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// How late a lost chunk arrives (its retransmission), ms.
    #[arg(long, default_value_t = 200)]
    rto_ms: u64,
    /// Seed of the loss draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// While this file exists the link is cut.
    #[arg(long)]
    cut_file: Option<PathBuf>,
    /// Created once the relay listens.
    #[arg(long)]
    ready_file: Option<PathBuf>,
    /// Exit after this many seconds, whatever is connected.
    #[arg(long, default_value_t = 600)]
    max_seconds: u64,
}

/// What every pump shares: the fault settings, the cut flag and a seeded draw counter.
struct Faults {
    delay: Duration,
    loss: f64,
    rto: Duration,
    seed: u64,
    draws: AtomicU64,
    cut: AtomicBool,
}

impl Faults {
    /// Whether the next chunk is lost: a SplitMix64 of the seed and a draw counter, so one
    /// relay's draws are reproducible from its seed.
    fn lost(&self) -> bool {
        if self.loss <= 0.0 {
            return false;
        }
        let mut z = self.seed.wrapping_add(
            self.draws
                .fetch_add(1, Ordering::Relaxed)
                .wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 11) as f64 / (1u64 << 53) as f64) < self.loss
    }
}

/// One direction of one connection: a reader thread stamps each chunk with the time it may be
/// delivered (in order, never earlier than the previous one); a writer delivers it then, and
/// not while the link is cut.
fn pump(from: TcpStream, mut to: TcpStream, faults: Arc<Faults>) {
    // Bounded: a cut or slow link fills it and then stops the reader, which stops the sender
    // through TCP's own flow control, as a stalled link would (at most 256 x 64 KiB queued).
    let (tx, rx) = mpsc::sync_channel::<(Instant, Vec<u8>)>(256);
    let reader = {
        let faults = Arc::clone(&faults);
        let mut from_r = from.try_clone().expect("clone of a connected socket");
        std::thread::spawn(move || {
            let mut last = Instant::now();
            let mut buf = vec![0u8; 64 * 1024];
            loop {
                match from_r.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => {
                        let mut at = Instant::now() + faults.delay;
                        if faults.lost() {
                            at += faults.rto;
                        }
                        last = last.max(at);
                        if tx.send((last, buf[..n].to_vec())).is_err() {
                            break;
                        }
                    }
                }
            }
        })
    };
    while let Ok((at, bytes)) = rx.recv() {
        loop {
            let now = Instant::now();
            if faults.cut.load(Ordering::Relaxed) || now < at {
                std::thread::sleep(
                    (at.saturating_duration_since(now))
                        .clamp(Duration::from_micros(200), Duration::from_millis(20)),
                );
                continue;
            }
            break;
        }
        if to.write_all(&bytes).is_err() {
            break;
        }
    }
    // The reader ended (EOF or error) and everything it read was delivered, or the far side
    // is gone: close both ways so the other pump ends too.
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
    let _ = reader.join();
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let faults = Arc::new(Faults {
        delay: Duration::from_millis(cli.delay_ms),
        loss: cli.loss.clamp(0.0, 1.0),
        rto: Duration::from_millis(cli.rto_ms),
        seed: cli.seed,
        draws: AtomicU64::new(0),
        cut: AtomicBool::new(false),
    });
    let listener =
        TcpListener::bind(&cli.listen).with_context(|| format!("listening on {}", cli.listen))?;
    if let Some(p) = &cli.ready_file {
        std::fs::write(p, b"").with_context(|| format!("writing {}", p.display()))?;
    }
    let deadline = Instant::now() + Duration::from_secs(cli.max_seconds);
    // The cut flag follows the control file; the process ends at its deadline.
    {
        let faults = Arc::clone(&faults);
        let cut_file = cli.cut_file.clone();
        std::thread::spawn(move || loop {
            if let Some(p) = &cut_file {
                let cut = p.exists();
                if faults.cut.swap(cut, Ordering::Relaxed) != cut {
                    eprintln!("chaos-relay: link {}", if cut { "cut" } else { "healed" });
                }
            }
            if Instant::now() >= deadline {
                eprintln!("chaos-relay: --max-seconds reached, exiting");
                std::process::exit(0);
            }
            std::thread::sleep(Duration::from_millis(20));
        });
    }
    for conn in listener.incoming() {
        let Ok(a) = conn else { continue };
        let b = match TcpStream::connect(&cli.to) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("chaos-relay: connecting to {}: {e}", cli.to);
                continue;
            }
        };
        let _ = a.set_nodelay(true);
        let _ = b.set_nodelay(true);
        let (a2, b2) = (a.try_clone()?, b.try_clone()?);
        let f1 = Arc::clone(&faults);
        let f2 = Arc::clone(&faults);
        std::thread::spawn(move || pump(a, b, f1));
        std::thread::spawn(move || pump(b2, a2, f2));
    }
    Ok(())
}
