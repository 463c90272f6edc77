//! `launcher`: starts and supervises a navfleet run, shows live counters, and attaches to a
//! running one. `launcher --actors 2` trains the embedded default config.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use navfleet_launcher::supervise::{self, Mode, Options};
use navfleet_launcher::{resolve_config, rundir, ConfigArgs};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "launcher",
    version,
    about = "Train robot-navigation policies with a learner and N actor processes over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Without a subcommand: train (same options as `launcher train`).
    #[command(flatten)]
    train: TrainArgs,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Train: one learner and N actors until a stop condition, Ctrl-C or SIGTERM.
    Train(TrainArgs),
    /// Measure the rollout fleet alone: actors against a learner that only consumes and counts.
    Bench {
        #[command(flatten)]
        args: TrainArgs,
        /// Seconds to run.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        /// Actors re-send their first step's transitions instead of stepping the worlds: measures
        /// the transport (iceoryx2, and the bridges of hosts that join with --synthetic) above
        /// the rate the worlds reach.
        #[arg(long)]
        synthetic: bool,
    },
    /// Run actors on this host for a learner on another host (`launcher train --listen` there):
    /// fetches the run's config, starts this host's bridge and actors, ends with the run.
    Join(JoinCmd),
    /// Attach to a running system (by run directory or run name) and print its counters.
    Stats {
        /// Run directory, or run name (the newest `<runs-root>/<name>-*`).
        run: String,
        /// Print one snapshot and exit.
        #[arg(long)]
        once: bool,
        /// Refresh interval, seconds.
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Where run directories live.
        #[arg(long, default_value = "runs")]
        runs_root: PathBuf,
    },
    /// Evaluate a checkpoint with the LiDAR-spec study's protocol (greedy, no libtorch) and write
    /// eval-<world>.json.
    Eval(EvalCmd),
    /// Write a checkpoint's policy as a model file for deployment (ONNX: named inputs/outputs,
    /// the observation layout in its metadata), no libtorch.
    Export(ExportCmd),
    /// Draw a configured world (robot, LiDAR rays, obstacles, target) into a PNG or SVG file.
    Render(RenderCmd),
    /// Draw a run directory's training curves (PNG + SVG) into <RUN>/plots or --out.
    Plot {
        /// Run directory.
        run: PathBuf,
        /// Output directory (default <RUN>/plots).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a grid of trainings times seeds (each a child `launcher train`, optionally evaluated),
    /// as many at once as the cores allow, resumable; writes <OUT>/sweep.json and sweep.md.
    Sweep(navfleet_launcher::sweep::SweepArgs),
    /// (Re)write <RUN>/tb/ (TensorBoard event files) from a finished run's JSON lines; a running
    /// launcher writes it live.
    Tb {
        /// Run directory, or run name (the newest `<runs-root>/<name>-*`).
        run: String,
        /// Where run directories live.
        #[arg(long, default_value = "runs")]
        runs_root: PathBuf,
    },
    /// Print the resolved configuration (the defaults, `--config`, `--env` and `--set` layered and
    /// validated) as TOML, or with `--reference` the reference of every configuration key
    /// (docs/config.md).
    Config {
        #[command(flatten)]
        args: ConfigArgs,
        /// Print the reference of every key (type, default, refused values, unit, what it does)
        /// as Markdown instead.
        #[arg(long)]
        reference: bool,
    },
    /// List the iceoryx2 shared-memory files of every navfleet run and remove those of dead runs
    /// (never a live one's: see docs/running.md, "Leftovers").
    Clean {
        /// Only list what would be removed.
        #[arg(long)]
        dry_run: bool,
    },
    /// Generated worlds: `launcher worlds generate --count N --seed S --out DIR` writes a set of
    /// cluttered worlds (cylinder fields from a cellular automaton, each kept only with a path
    /// for the footprint) and an index of their difficulty figures.
    Worlds {
        #[command(subcommand)]
        cmd: WorldsCmd,
    },
    /// Draw the LiDAR study's success rate and total score per spec (the LiDAR-spec study's
    /// Fig. 5) from a JSON list of {"spec", "success_rate", "total_score"} or a sweep.json.
    PlotStudy {
        /// Results file.
        file: PathBuf,
        /// Output path stem (default: FILE without extension); .png and .svg are written.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(clap::Subcommand, Debug, Clone)]
enum WorldsCmd {
    /// Write N generated worlds and their index.json into a new folder.
    Generate(navfleet_launcher::worlds::GenerateArgs),
}

#[derive(Args, Debug, Clone)]
struct EvalCmd {
    /// Checkpoint directory (with model.safetensors), or a run directory (its newest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// World: train, unseen-static, unseen-dynamic, or an env fragment TOML file.
    #[arg(long, default_value = "train")]
    world: String,
    /// Instead of the LiDAR-spec study's protocol: run every task of this scenario file
    /// (docs/worlds.md, "Scenarios") with the greedy policy and with the classical baseline,
    /// and write scenarios-<stem>.jsonl and .json.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["plot", "animate"])]
    scenarios: Option<PathBuf>,
    /// With --scenarios: episodes per task and agent.
    #[arg(long, default_value_t = 1, requires = "scenarios")]
    repeats: u32,
    /// With --scenarios: also run the policy as the local planner of the baseline's A* path
    /// (agent `policy_guided`): its target is moved, before every action, to the waypoint this
    /// many metres along the path ahead of the robot. The planner knows the map; the policy
    /// keeps its own observation, with no map, the waypoint as its target.
    #[arg(long, value_name = "M", requires = "scenarios")]
    guide_lookahead: Option<f64>,
    /// Targets to reach (the LiDAR-spec study: 100).
    #[arg(long, default_value_t = 100)]
    targets: u32,
    /// Steps without reaching the current target before a restart (the LiDAR-spec study: 600).
    #[arg(long, default_value_t = 600)]
    max_steps_per_target: u32,
    /// Give up after this many attempts (a policy that never reaches).
    #[arg(long, default_value_t = 10_000)]
    max_attempts: u32,
    /// Env seed (default: derived from the run's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Run config (default: config.toml of the checkpoint's run directory).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory (default: the checkpoint directory).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also draw the paths to 2, 10 and 100 targets (PNG + SVG).
    #[arg(long)]
    plot: bool,
    /// Leave the trajectory out of the JSON (about 34 bytes per step; a policy that never
    /// reaches can take millions of steps).
    #[arg(long, conflicts_with = "plot")]
    no_trajectory: bool,
    /// Also animate the first --animate-targets attempts of this evaluation into a GIF.
    #[arg(long, value_name = "FILE.gif")]
    animate: Option<PathBuf>,
    /// One animation frame after every K-th action.
    #[arg(long, value_name = "K", requires = "animate", default_value_t = navfleet_offline::animate::DEFAULT_EVERY)]
    animate_every: u32,
    /// Attempts to animate (targets the robot goes for: reached, collided or timed out).
    #[arg(long, value_name = "N", requires = "animate", default_value_t = navfleet_offline::animate::DEFAULT_TARGETS)]
    animate_targets: u32,
    /// Side of the square animation frames, pixels.
    #[arg(long, value_name = "PX", requires = "animate", default_value_t = navfleet_offline::animate::DEFAULT_SIZE)]
    animate_size: u32,
}

#[derive(Args, Debug, Clone)]
struct ExportCmd {
    /// Checkpoint directory (with model.safetensors), or a run directory (its newest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Model format: onnx (the only one for now).
    #[arg(long, default_value = "onnx")]
    format: String,
    /// Output file, e.g. policy.onnx (written atomically; its directory is created).
    #[arg(long)]
    out: PathBuf,
    /// Run config (default: config.toml of the checkpoint's run directory).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
struct RenderCmd {
    #[command(flatten)]
    config: ConfigArgs,
    /// Replace the world: unseen-static, unseen-dynamic (the LiDAR-spec study's Fig. 10,
    /// embedded) or an env fragment file (as for `launcher eval --world`).
    #[arg(long)]
    world: Option<String>,
    /// Output file, .png or .svg (optional with --animate).
    #[arg(long, required_unless_present = "animate")]
    out: Option<PathBuf>,
    /// Env seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Random actions to take before drawing.
    #[arg(long, default_value_t = 0)]
    steps: u32,
    /// Width, pixels.
    #[arg(long, default_value_t = 800)]
    width: u32,
    /// Height, pixels.
    #[arg(long, default_value_t = 800)]
    height: u32,
    /// Animate the --steps random actions into a GIF.
    #[arg(long, value_name = "FILE.gif")]
    animate: Option<PathBuf>,
    /// One animation frame after every K-th action.
    #[arg(long, value_name = "K", requires = "animate", default_value_t = navfleet_offline::animate::DEFAULT_EVERY)]
    animate_every: u32,
    /// Side of the square animation frames, pixels.
    #[arg(long, value_name = "PX", requires = "animate", default_value_t = navfleet_offline::animate::DEFAULT_SIZE)]
    animate_size: u32,
}

/// How the link between hosts is secured (`--listen`, `launcher join`).
#[derive(Args, Debug, Clone, Default)]
struct LinkArgs {
    /// CA certificate (PEM) that signs every host's certificate (mutual TLS).
    #[arg(long)]
    tls_ca: Option<PathBuf>,
    /// This host's certificate (PEM).
    #[arg(long)]
    tls_cert: Option<PathBuf>,
    /// This host's private key (PEM).
    #[arg(long)]
    tls_key: Option<PathBuf>,
    /// Plain TCP without authentication: anyone who reaches the port can join. Only on a
    /// trusted network, and only when said explicitly.
    #[arg(long)]
    insecure_tcp: bool,
}

impl LinkArgs {
    /// The link options checked as the bridge will check them, before anything starts.
    fn check(&self, endpoint: &str) -> anyhow::Result<()> {
        navfleet_protocol::link_options::Security::from_options(
            endpoint,
            self.tls_ca.clone(),
            self.tls_cert.clone(),
            self.tls_key.clone(),
            self.insecure_tcp,
        )?;
        Ok(())
    }

    fn bridge_args(&self) -> Vec<String> {
        navfleet_launcher::join::link_args(
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
            self.insecure_tcp,
        )
    }
}

#[derive(Args, Debug)]
struct JoinCmd {
    /// The learner host's endpoint, e.g. tls/10.0.0.1:7447.
    endpoint: String,
    /// Actor processes on this host.
    #[arg(long, default_value_t = 2)]
    actors: u32,
    /// This host's name on the learner host (default: the hostname); a host that joins again
    /// under the same name gets the same actor ids.
    #[arg(long)]
    name: Option<String>,
    /// Where this host's run directory is created.
    #[arg(long, default_value = "runs")]
    runs_root: PathBuf,
    /// Use exactly this run directory.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Seconds to keep trying to reach the learner host.
    #[arg(long, default_value_t = 30.0)]
    join_timeout_s: f64,
    /// Seconds the learner host may be gone after the join before this host gives up and
    /// exits non-zero (it may have ended the run while the link was down).
    #[arg(long, default_value_t = 300.0)]
    learner_gone_timeout_s: f64,
    /// This host's actors re-send their first step's transitions instead of stepping the
    /// worlds, to measure the bridges: only a `launcher bench` on the learner host takes them
    /// (a training run refuses the host by name).
    #[arg(long)]
    synthetic: bool,
    #[command(flatten)]
    link: LinkArgs,
}

#[derive(Args, Debug, Clone)]
struct TrainArgs {
    /// Number of actor processes.
    #[arg(long, default_value_t = 2)]
    actors: u32,
    #[command(flatten)]
    config: ConfigArgs,
    /// Where run directories are created.
    #[arg(long, default_value = "runs")]
    runs_root: PathBuf,
    /// Use exactly this run directory.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Resume the run in --run-dir from its latest checkpoint, with the config in its
    /// config.toml (only --set of the stop conditions run.max_env_steps, run.max_episodes,
    /// run.max_seconds, run.target_success and run.target_episode_len may change it).
    #[arg(long, requires = "run_dir")]
    resume: bool,
    /// Accept actor hosts (`launcher join`) on this endpoint, e.g. tls/0.0.0.0:7447 (with
    /// --tls-ca/--tls-cert/--tls-key) or tcp/0.0.0.0:7447 (with --insecure-tcp).
    #[arg(long)]
    listen: Option<String>,
    #[command(flatten)]
    link: LinkArgs,
}

fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the launcher's executable")?;
    Ok(exe.parent().map(|p| p.to_path_buf()).unwrap_or_default())
}

/// `synthetic`: the actors re-send their first step (`launcher bench --synthetic`).
fn train(
    args: &TrainArgs,
    mode: Mode,
    seconds: Option<f64>,
    synthetic: bool,
) -> anyhow::Result<i32> {
    let mut config = args.config.clone();
    if let Some(s) = seconds {
        config.sets.push(format!("run.max_seconds={s}"));
    }
    let cfg = match (&args.run_dir, args.resume) {
        (Some(dir), true) => {
            if mode == Mode::Bench {
                anyhow::bail!(
                    "--resume continues a training run; `launcher bench` always starts a new one"
                );
            }
            rundir::resume_config(dir, &config)?
        }
        _ => resolve_config(&config)?,
    };
    if let Some(endpoint) = &args.listen {
        args.link.check(endpoint).context("--listen")?;
    }
    let opts = Options {
        actors: args.actors,
        mode,
        runs_root: args.runs_root.clone(),
        run_dir: args.run_dir.clone(),
        bin_dir: bin_dir()?,
        resume: args.resume,
        synthetic,
        listen: args.listen.as_ref().map(|endpoint| supervise::Listen {
            endpoint: endpoint.clone(),
            link_args: args.link.bridge_args(),
        }),
    };
    let out = supervise::run(cfg, &opts)?;
    navfleet_core::elog!(
        "launcher: run {} ended: {}",
        out.run_dir.display(),
        out.reason
    );
    if mode == Mode::Bench {
        navfleet_core::out!(
            "BENCH actors={} env_steps_per_s={:.0} received={} drops={}",
            args.actors,
            out.env_steps_per_s,
            out.last.received,
            out.last.drops
        );
    } else {
        navfleet_core::out!(
            "TRAIN run_dir={} env_steps_per_s={:.0} updates_per_s={:.0} eval_success={} ep_len={}",
            out.run_dir.display(),
            out.env_steps_per_s,
            out.updates_per_s,
            out.last.eval_success,
            out.last.ep_len
        );
    }
    Ok(if out.failed { 1 } else { 0 })
}

fn eval(a: &EvalCmd) -> anyhow::Result<i32> {
    use navfleet_offline::animate::AnimateRequest;
    if let Some(file) = &a.scenarios {
        let (report, written) =
            navfleet_offline::eval::eval_scenarios(&navfleet_offline::eval::ScenarioArgs {
                checkpoint: a.checkpoint.clone(),
                config: a.config.clone(),
                scenarios: file.clone(),
                repeats: a.repeats,
                guide_lookahead: a.guide_lookahead,
                seed: a.seed,
                out: a.out.clone(),
            })?;
        for p in &written {
            navfleet_core::elog!("launcher: wrote {}", p.display());
        }
        for l in report.lines() {
            navfleet_core::out!("{l}");
        }
        return Ok(0);
    }
    use navfleet_offline::eval::{eval_checkpoint_animated, EvalAnimation, EvalArgs, WorldChoice};
    if a.targets == 0 || a.max_steps_per_target == 0 || a.max_attempts == 0 {
        anyhow::bail!("--targets, --max-steps-per-target and --max-attempts must be > 0");
    }
    let args = EvalArgs {
        checkpoint: a.checkpoint.clone(),
        config: a.config.clone(),
        world: WorldChoice::parse(&a.world),
        options: navfleet_core::sim::EvalOptions {
            targets: a.targets,
            max_steps_per_target: a.max_steps_per_target,
            record_trajectory: !a.no_trajectory,
            max_attempts: a.max_attempts,
        },
        seed: a.seed,
        out: a.out.clone(),
        plot: a.plot,
    };
    let animation = a.animate.as_ref().map(|out| EvalAnimation {
        request: AnimateRequest {
            out: out.clone(),
            every: a.animate_every,
            size: a.animate_size,
        },
        attempts: a.animate_targets,
    });
    let (file, written, anim) = eval_checkpoint_animated(&args, animation.as_ref())?;
    for p in &written {
        navfleet_core::elog!("launcher: wrote {}", p.display());
    }
    navfleet_core::out!("{}", file.summary());
    if let Some(s) = anim {
        navfleet_core::out!("{}", s.line());
    }
    Ok(0)
}

fn export(a: &ExportCmd) -> anyhow::Result<i32> {
    use navfleet_offline::export::{export, ExportArgs, ExportFormat};
    let args = ExportArgs {
        checkpoint: a.checkpoint.clone(),
        config: a.config.clone(),
        format: ExportFormat::parse(&a.format)?,
        out: a.out.clone(),
    };
    let s = export(&args).with_context(|| {
        format!(
            "exporting {} to {}",
            a.checkpoint.display(),
            a.out.display()
        )
    })?;
    navfleet_core::out!("{}", s.line());
    Ok(0)
}

fn render(a: &RenderCmd) -> anyhow::Result<i32> {
    use navfleet_offline::render::{render, RenderOptions};
    let mut cfg = resolve_config(&a.config)?;
    if let Some(w) = &a.world {
        cfg.env = navfleet_offline::eval::WorldChoice::parse(w).env_config(&cfg)?;
    }
    let opts = RenderOptions {
        seed: a.seed,
        steps: a.steps,
        size: (a.width, a.height),
    };
    if let Some(out) = &a.out {
        navfleet_offline::render::check_output(out)?;
    }
    if let Some(gif) = &a.animate {
        let req = navfleet_offline::animate::AnimateRequest {
            out: gif.clone(),
            every: a.animate_every,
            size: a.animate_size,
        };
        let s = navfleet_offline::render::animate_random(&cfg, &opts, &req)?;
        navfleet_core::out!("{}", s.line());
    }
    if let Some(out) = &a.out {
        render(&cfg, &opts, out)?;
        navfleet_core::out!("RENDER out={}", out.display());
    }
    Ok(0)
}

fn plot(run: &std::path::Path, out: Option<&std::path::Path>) -> anyhow::Result<i32> {
    let o = navfleet_offline::plot::plot_run(run, out)?;
    for n in &o.notes {
        navfleet_core::elog!("launcher: {n}");
    }
    for p in &o.written {
        navfleet_core::elog!("launcher: wrote {}", p.display());
    }
    navfleet_core::out!(
        "PLOT figures={} skipped={}",
        o.written.len() / 2,
        o.notes.len()
    );
    Ok(0)
}

fn tb(run: &str, runs_root: &std::path::Path) -> anyhow::Result<i32> {
    let dir = navfleet_offline::record::find(run, runs_root)?;
    let w = navfleet_offline::tensorboard::mirror::rewrite(&dir)?;
    navfleet_core::out!("TB file={} scalars={}", w.path.display(), w.points);
    Ok(0)
}

fn plot_study(file: &std::path::Path, out: Option<&std::path::Path>) -> anyhow::Result<i32> {
    let results = navfleet_offline::plot::read_study(file)?;
    let stem = out
        .map(|p| p.to_path_buf())
        .unwrap_or_else(|| file.with_extension(""));
    let written = navfleet_offline::plot::plot_study(&results, &stem)?;
    for p in &written {
        navfleet_core::elog!("launcher: wrote {}", p.display());
    }
    navfleet_core::out!("PLOT-STUDY specs={} out={}", results.len(), stem.display());
    Ok(0)
}

/// `launcher config`: the resolved configuration, or the reference of every key.
fn config(args: &ConfigArgs, reference: bool) -> anyhow::Result<i32> {
    use std::io::Write;
    let text = if reference {
        navfleet_core::config::reference::markdown()
    } else {
        resolve_config(args)?.to_toml()
    };
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("writing to stdout")?;
    Ok(0)
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.cmd {
        None => train(&cli.train, Mode::Train, None, false),
        Some(Cmd::Train(a)) => train(a, Mode::Train, None, false),
        Some(Cmd::Bench {
            args,
            seconds,
            synthetic,
        }) => train(args, Mode::Bench, Some(*seconds), *synthetic),
        Some(Cmd::Stats {
            run,
            once,
            interval,
            runs_root,
        }) => navfleet_offline::record::find(run, runs_root)
            .and_then(|d| {
                supervise::stats(
                    &d,
                    *once,
                    navfleet_core::log::saturating_secs(interval.max(0.1)),
                )
            })
            .map(|_| 0),
        Some(Cmd::Join(a)) => a.link.check(&a.endpoint).and_then(|()| {
            navfleet_launcher::join::run(&navfleet_launcher::join::JoinOptions {
                endpoint: a.endpoint.clone(),
                actors: a.actors,
                name: a
                    .name
                    .clone()
                    .unwrap_or_else(navfleet_launcher::join::default_name),
                runs_root: a.runs_root.clone(),
                run_dir: a.run_dir.clone(),
                bin_dir: bin_dir().unwrap_or_default(),
                link_args: a.link.bridge_args(),
                join_timeout_s: a.join_timeout_s,
                learner_gone_timeout_s: a.learner_gone_timeout_s,
                synthetic: a.synthetic,
            })
        }),
        Some(Cmd::Eval(a)) => eval(a),
        Some(Cmd::Export(a)) => export(a),
        Some(Cmd::Render(a)) => render(a),
        Some(Cmd::Plot { run, out }) => plot(run, out.as_deref()),
        Some(Cmd::Tb { run, runs_root }) => tb(run, runs_root),
        Some(Cmd::PlotStudy { file, out }) => plot_study(file, out.as_deref()),
        Some(Cmd::Sweep(a)) => navfleet_launcher::sweep::run(a),
        Some(Cmd::Clean { dry_run }) => navfleet_launcher::clean::run(*dry_run),
        Some(Cmd::Config { args, reference }) => config(args, *reference),
        Some(Cmd::Worlds {
            cmd: WorldsCmd::Generate(a),
        }) => navfleet_launcher::worlds::generate_set(a),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            navfleet_core::elog!("launcher: error: {e:#}");
            std::process::exit(2);
        }
    }
}
