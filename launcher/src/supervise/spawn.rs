//! Starting the run's children: the learner (resuming from the newest usable checkpoint when it
//! replaces one that died), the actors, and the bridge that accepts actor hosts, each with the
//! run's config, prefix and secret; and the spawn/join phase that starts them in order.

use super::child::{spawn_child_with, tail};
use super::meter::Meter;
use super::{Launch, Mode, Supervisor};
use crate::display;
use crate::slot::{Role, Slot};
use crate::trusted::ChildCounters;
use anyhow::Result;
use navfleet_offline::tensorboard::mirror::Mirror;
use std::path::Path;
use std::process::Child;

impl Launch {
    /// Starts the bridge that accepts actor hosts (`--listen`); `None` without it.
    pub(super) fn spawn_bridge(&self) -> Result<Option<Child>> {
        let Some(l) = &self.listen else {
            return Ok(None);
        };
        let mut args: Vec<String> = vec!["serve".into()];
        args.extend(self.common_args());
        args.extend([
            "--listen".into(),
            l.endpoint.clone(),
            "--local-actors".into(),
            self.actors.to_string(),
            "--stats".into(),
            self.dir.join("bridge.json").display().to_string(),
        ]);
        if self.mode == Mode::Bench {
            args.push("--bench".into());
        }
        args.extend(l.link_args.iter().cloned());
        spawn_child_with(
            &self.bridge_bin,
            &args,
            &self.logs,
            "bridge",
            Some(&self.secret),
        )
        .map(Some)
    }

    /// The arguments every child gets: the run's config file and iceoryx2 prefix.
    pub(super) fn common_args(&self) -> Vec<String> {
        vec![
            "--config".into(),
            self.dir.join("config.toml").display().to_string(),
            "--prefix".into(),
            self.prefix.clone(),
        ]
    }

    /// Starts the learner; `restart` counts its earlier processes. The first one resumes only
    /// with `--resume`; a restarted one resumes from the run's latest usable checkpoint if there
    /// is one (a learner that died before its first checkpoint starts afresh, and says so).
    pub(super) fn spawn_learner(&self, restart: u32) -> Result<Child> {
        let mut args = self.common_args();
        args.extend(["--run-dir".into(), self.dir.display().to_string()]);
        if self.mode == Mode::Bench {
            args.push("--consume-only".into());
        }
        let resume = if restart == 0 {
            self.resume
        } else {
            let has = has_checkpoint(&self.dir.join("checkpoints"));
            if !has && self.mode == Mode::Train {
                display::notice(
                    "launcher: the learner had written no checkpoint yet; its replacement starts afresh",
                );
            }
            has
        };
        if resume {
            args.push("--resume".into());
        }
        spawn_child_with(
            &self.learner_bin,
            &args,
            &self.logs,
            "learner",
            Some(&self.secret),
        )
    }

    /// Starts actor `id`; `restart` counts its earlier incarnations.
    pub(super) fn spawn_actor(&self, id: u32, restart: u32) -> Result<Child> {
        let mut args = self.common_args();
        args.extend([
            "--actor-id".into(),
            id.to_string(),
            "--restart".into(),
            restart.to_string(),
        ]);
        if self.synthetic {
            args.push("--synthetic".into());
        }
        let name = format!("actor-{id}");
        spawn_child_with(
            &self.actor_bin,
            &args,
            &self.logs,
            &name,
            Some(&self.secret),
        )
    }

    /// The last `n` lines of a child's log file (e.g. `learner.err`).
    pub(super) fn log_tail(&self, name: &str, n: usize) -> String {
        tail(&self.logs.join(name), n)
    }
}

/// Whether `dir` holds a checkpoint directory (`ckpt-*`).
fn has_checkpoint(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|d| {
        d.flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("ckpt-") && e.path().is_dir())
    })
}

impl Supervisor {
    /// Spawn/join: the learner first, then the actors (they join once it announces the run).
    /// On an error, the children already started are killed and reaped before it is returned.
    pub(super) fn spawn(launch: Launch) -> Result<Self> {
        let tb = Mirror::start(&launch.dir)?;
        let mut learner = Slot::new(Role::Learner, launch.spawn_learner(0)?);
        let mut actors = Vec::new();
        let started = (0..launch.actors)
            .try_for_each(|id| {
                actors.push(Slot::new(Role::Actor(id), launch.spawn_actor(id, 0)?));
                Ok(())
            })
            .and_then(|()| Meter::new(&launch.dir, launch.mode.name(), &launch.cfg.run));
        let meter = match started {
            Ok(m) => m,
            Err(e) => {
                for c in actors
                    .iter_mut()
                    .chain([&mut learner])
                    .filter_map(|s| s.child.as_mut())
                {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(e);
            }
        };
        Ok(Self {
            launch,
            learner,
            actors,
            meter,
            tb,
            failed: false,
            children: ChildCounters::default(),
        })
    }
}
