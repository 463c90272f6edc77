//! Transport benchmark: aggregate transitions/s from 1, 2 and 4 publisher processes to one
//! subscriber process, the latency from publishing a 1 MB weight vector until 2 and 8
//! subscriber processes have received it, and the cost of the keyed MAC (sign and verify) of one
//! transition batch and one weight vector. Spawns `iox-peer` processes from its own directory.
//!
//! `cargo build --release -p navfleet-tests --bins && target/release/transport-bench`

use anyhow::{bail, Result};
use clap::Parser;
use navfleet_protocol::{self as proto, Ipc, Limits};
use navfleet_tests::{
    parse_kv, peer_weights, unique_prefix, workspace_bin_path, KillOnDrop, TempDir,
};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "navfleet transport benchmark")]
struct Cli {
    /// Publisher process counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    publishers: Vec<u32>,
    /// Seconds each publisher sends per repeat.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Repeats per configuration (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Observation length: a transition is 40 + 8 * obs_dim bytes (20 -> 200 B).
    #[arg(long, default_value_t = 20)]
    obs_dim: u32,
    /// Transitions per message.
    #[arg(long, default_value_t = 64)]
    batch_len: usize,
    /// Subscriber process counts for the weights latency.
    #[arg(long, value_delimiter = ',', default_value = "2,8")]
    subscribers: Vec<usize>,
    /// Weight vector length in f32 (262144 = 1 MiB).
    #[arg(long, default_value_t = 262_144)]
    n_params: usize,
    /// Publications per latency measurement.
    #[arg(long, default_value_t = 200)]
    publications: u64,
    /// Skip the throughput part.
    #[arg(long)]
    skip_throughput: bool,
    /// Skip the latency part.
    #[arg(long)]
    skip_latency: bool,
    /// Skip the MAC cost part.
    #[arg(long)]
    skip_mac: bool,
    /// MAC computations per repeat of the MAC cost part.
    #[arg(long, default_value_t = 20_000)]
    mac_iterations: u32,
}

fn peer_path() -> Result<PathBuf> {
    let p = workspace_bin_path("iox-peer");
    if !p.exists() {
        bail!(
            "{} not found: build with `cargo build --release -p navfleet-tests --bins`",
            p.display()
        );
    }
    Ok(p)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn throughput(cli: &Cli, peer: &PathBuf, publishers: u32) -> Result<(f64, u64, u64)> {
    let dir = TempDir::new("bench");
    let prefix = unique_prefix("bench");
    let done = dir.path().join("done");
    let mut learner = Command::new(peer);
    learner.args([
        "--prefix",
        &prefix,
        "learner",
        "--no-verify",
        "--timeout-s",
        "120",
    ]);
    learner.args([
        "--obs-dim",
        &cli.obs_dim.to_string(),
        "--done-file",
        &done.to_string_lossy(),
    ]);
    let learner = KillOnDrop::spawn("learner", &mut learner);
    let actors: Vec<KillOnDrop> = (0..publishers)
        .map(|i| {
            let mut c = Command::new(peer);
            c.args(["--prefix", &prefix, "actor", "--actor-id", &i.to_string()]);
            c.args([
                "--obs-dim",
                &cli.obs_dim.to_string(),
                "--seconds",
                &cli.seconds.to_string(),
            ]);
            c.args(["--batch-len", &cli.batch_len.to_string(), "--envs", "16"]);
            KillOnDrop::spawn(&format!("actor {i}"), &mut c)
        })
        .collect();
    let mut dropped = 0;
    let mut delivered = 0;
    for a in actors {
        let out = a.wait_output(Duration::from_secs(120));
        if !out.status.success() {
            bail!("actor failed: {}", String::from_utf8_lossy(&out.stderr));
        }
        let kv = parse_kv(&out.stdout, "RESULT");
        dropped += kv["dropped"].parse::<u64>()?;
        delivered += kv["delivered"].parse::<u64>()?;
    }
    std::fs::write(&done, b"")?;
    let out = learner.wait_output(Duration::from_secs(120));
    if !out.status.success() {
        bail!("learner failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let kv = parse_kv(&out.stdout, "RESULT");
    let total: u64 = kv["total"].parse()?;
    if total != delivered {
        bail!("learner received {total} but actors delivered {delivered}");
    }
    Ok((kv["rate"].parse()?, total, dropped))
}

fn latency(cli: &Cli, peer: &PathBuf, subscribers: usize) -> Result<(f64, f64, f64)> {
    let dir = TempDir::new("wbench");
    let prefix = unique_prefix("wbench");
    let limits = Limits::default();
    let node = proto::create_node::<Ipc>(&prefix, "bench")?;
    let publisher = proto::WeightsPublisher::new(&node, &limits, cli.n_params)?;
    let mut subs = Vec::new();
    for i in 0..subscribers {
        let ready = dir.path().join(format!("ready{i}"));
        let mut c = Command::new(peer);
        c.args([
            "--prefix",
            &prefix,
            "weights-sub",
            "--n-params",
            &cli.n_params.to_string(),
        ]);
        c.args([
            "--until-version",
            &cli.publications.to_string(),
            "--timeout-s",
            "120",
        ]);
        c.args(["--ready-file", &ready.to_string_lossy()]);
        subs.push((KillOnDrop::spawn(&format!("sub {i}"), &mut c), ready));
    }
    let start = Instant::now();
    for (_, ready) in &subs {
        while !ready.exists() {
            if start.elapsed() > Duration::from_secs(30) {
                bail!("subscribers did not become ready");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    let mut params = vec![0.0; cli.n_params];
    for version in 1..=cli.publications {
        peer_weights::publish(&publisher, &mut params, version)?;
        // Publications 20 ms apart, as a learner publishing every ~10 updates would.
        std::thread::sleep(Duration::from_millis(20));
    }
    // version -> worst latency over subscribers; a version a subscriber skipped (overwritten
    // before it looked) is not counted as seen by it.
    let mut worst: std::collections::HashMap<u64, f64> = Default::default();
    let mut seen_by: std::collections::HashMap<u64, usize> = Default::default();
    let mut all = Vec::new();
    for (s, _) in subs {
        let out = s.wait_output(Duration::from_secs(120));
        if !out.status.success() {
            bail!(
                "subscriber failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        for line in String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| l.starts_with("SEEN"))
        {
            let kv = parse_kv(line.as_bytes(), "SEEN");
            if kv["intact"] != "1" {
                bail!("corrupted weights: {line}");
            }
            let v: u64 = kv["version"].parse()?;
            let us = kv["latency_ns"].parse::<f64>()? / 1000.0;
            all.push(us);
            let w = worst.entry(v).or_insert(0.0);
            *w = w.max(us);
            *seen_by.entry(v).or_default() += 1;
        }
    }
    let mut complete: Vec<f64> = worst
        .iter()
        .filter(|(v, _)| seen_by[v] == subscribers)
        .map(|(_, w)| *w)
        .collect();
    if complete.is_empty() {
        bail!("no version was seen by every subscriber");
    }
    let med = median(&mut complete);
    let p90 = quantile(&mut complete, 0.9);
    let med_any = median(&mut all);
    Ok((med, p90, med_any))
}

/// Median ns per sign and per verify of `record` with `payload`, over `cli.repeats` repeats.
fn mac_cost<T: proto::auth::Signed>(
    cli: &Cli,
    iterations: u32,
    mut record: T,
    payload: &[f32],
) -> (f64, f64) {
    let key = proto::RunKey::from_bytes([0x33; 32]);
    let (mut sign, mut verify) = (Vec::new(), Vec::new());
    for _ in 0..cli.repeats {
        let t = Instant::now();
        for i in 0..iterations {
            record = std::hint::black_box(record);
            key.sign(&mut record, std::hint::black_box(payload));
            std::hint::black_box(i);
        }
        sign.push(t.elapsed().as_nanos() as f64 / iterations as f64);
        let t = Instant::now();
        let mut ok = 0u32;
        for _ in 0..iterations {
            ok += key.verify(std::hint::black_box(&record), payload) as u32;
        }
        verify.push(t.elapsed().as_nanos() as f64 / iterations as f64);
        assert_eq!(ok, iterations, "a signed record must verify");
    }
    (median(&mut sign), median(&mut verify))
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    proto::auth::install(proto::RunKey::from_bytes(navfleet_tests::PEER_KEY))?;
    if !cli.skip_mac {
        let n = cli.batch_len * cli.obs_dim as usize;
        let header = proto::TransitionBatchHeader {
            len: cli.batch_len as u32,
            obs_dim: cli.obs_dim,
            ..Default::default()
        };
        let obs = vec![0.25f32; 2 * n];
        let header_bytes = std::mem::size_of::<proto::TransitionBatchHeader>();
        println!(
            "## keyed MAC (blake3, 16 B tag), median of {} repeats of {} each",
            cli.repeats, cli.mac_iterations
        );
        let (s, v) = mac_cost(&cli, cli.mac_iterations, header, &obs);
        println!(
            "transition batch of {} ({header_bytes} B header + {} B observations): sign={s:.0} ns verify={v:.0} ns per batch ({:.1} ns per transition)",
            cli.batch_len,
            8 * n,
            v / cli.batch_len as f64
        );
        let params = vec![0.5f32; cli.n_params];
        // About 2.7 GB/s: a 1 MiB vector takes ~0.4 ms, so fewer iterations.
        let iterations = (cli.mac_iterations / 1000).max(5);
        let (s, v) = mac_cost(&cli, iterations, proto::WeightsHeader::default(), &params);
        println!(
            "weights of {} f32: sign={:.1} us verify={:.1} us",
            cli.n_params,
            s / 1e3,
            v / 1e3
        );
        let (s, v) = mac_cost(&cli, cli.mac_iterations, proto::Counters::default(), &[]);
        println!("counters record: sign={s:.0} ns verify={v:.0} ns");
    }
    let peer = peer_path()?;
    println!(
        "# navfleet transport benchmark ({} cores)",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0)
    );
    if !cli.skip_throughput {
        println!(
            "## transitions/s, {} B per transition, {} per message, {} s per run, median of {}",
            40 + 8 * cli.obs_dim,
            cli.batch_len,
            cli.seconds,
            cli.repeats
        );
        for &p in &cli.publishers {
            let mut rates = Vec::new();
            let mut drops = 0;
            for _ in 0..cli.repeats {
                let (rate, _total, dropped) = throughput(&cli, &peer, p)?;
                rates.push(rate);
                drops += dropped;
            }
            let runs: Vec<String> = rates.iter().map(|r| format!("{:.2}", r / 1e6)).collect();
            let med = median(&mut rates);
            println!(
                "publishers={p} median={:.3} M/s runs=[{}] M/s dropped={drops}",
                med / 1e6,
                runs.join(", ")
            );
        }
    }
    if !cli.skip_latency {
        println!(
            "## weights latency: {} f32 ({:.2} MB), {} publications 20 ms apart; time until every subscriber has it",
            cli.n_params,
            cli.n_params as f64 * 4.0 / 1e6,
            cli.publications
        );
        for &s in &cli.subscribers {
            let (med, p90, med_any) = latency(&cli, &peer, s)?;
            println!(
                "subscribers={s} median_all_seen={med:.0} us p90_all_seen={p90:.0} us median_per_subscriber={med_any:.0} us"
            );
        }
    }
    Ok(())
}
