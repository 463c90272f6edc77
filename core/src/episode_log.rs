//! Finished training episodes, reconstructed by the learner from the transition stream: the
//! last-100 means (the LiDAR-spec study's saturation criterion, Fig. 3) and the episode log
//! `episodes.jsonl` (the point-pairs paper, Fig. 2b, plots the accumulated reward of every
//! episode).

use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Episodes logged one per line before the log switches to blocks: the point-pairs paper's Fig. 2b
/// spans 1000 episodes, so those are kept exactly.
pub const EXACT_EPISODES: u64 = 1000;
/// Episodes per line after the first [`EXACT_EPISODES`]. A fleet finishes thousands of
/// episodes per second; one line each would write ~100 MB in a 10-minute run.
pub const BLOCK_EPISODES: u32 = 100;

/// Key of a running episode: (actor id, actor incarnation, env index).
pub type EpisodeKey = (u32, u64, u32);

/// One line of `episodes.jsonl`: `count` consecutive finished episodes (in the order the
/// learner received their last transition), numbered from 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeBlock {
    /// Index of the first episode of the block (1-based, over the whole run).
    pub episode: u64,
    /// Episodes in the block (1 for the first [`EXACT_EPISODES`], then [`BLOCK_EPISODES`]).
    pub count: u32,
    /// Mean accumulated (undiscounted) reward.
    pub return_mean: f64,
    /// Smallest accumulated reward in the block.
    pub return_min: f64,
    /// Largest accumulated reward in the block.
    pub return_max: f64,
    /// Mean length, env steps.
    pub len_mean: f64,
    /// Transitions the learner had received when the block's last episode ended.
    pub received: u64,
    /// Seconds since the learner started.
    pub time_s: f64,
}

/// Incarnations of one actor id whose running episodes are kept: the current one and its
/// predecessor (whose last batches may still be queued when the restart's first ones arrive).
pub const LIVE_INCARNATIONS: usize = 2;

/// Running sums per env and the last 100 finished episodes.
///
/// Bounded: the learner feeds only validated records (actor id below `run.max_actors`, env index
/// below `actor.num_envs`), and per actor id only the [`LIVE_INCARNATIONS`] newest incarnations
/// are held: a newer one evicts the oldest one's running episodes (they can never finish), and
/// a record of an incarnation older than both is not tracked ([`Self::stale`]).
#[derive(Debug, Default)]
pub struct Episodes {
    running: HashMap<EpisodeKey, (u32, f64)>,
    /// Per actor id, its live incarnations, newest first.
    live: HashMap<u32, Vec<u64>>,
    finished: VecDeque<(u32, f64)>,
    total: u64,
    stale: u64,
}

impl Episodes {
    /// Whether `key`'s incarnation is live for its actor id (after admitting it, which may
    /// evict the oldest live incarnation).
    fn admit(&mut self, (actor, incarnation, _): EpisodeKey) -> bool {
        let live = self.live.entry(actor).or_default();
        if live.contains(&incarnation) {
            return true;
        }
        if live.len() >= LIVE_INCARNATIONS {
            let oldest = live[live.len() - 1];
            if incarnation < oldest {
                return false;
            }
            live.pop();
            self.running
                .retain(|&(a, inc, _), _| !(a == actor && inc == oldest));
        }
        live.push(incarnation);
        live.sort_unstable_by(|a, b| b.cmp(a));
        true
    }

    /// Adds one (validated) transition's reward to its episode; returns `(length, return)` when
    /// `done`.
    pub fn record(&mut self, key: EpisodeKey, reward: f32, done: bool) -> Option<(u32, f64)> {
        if !self.admit(key) {
            self.stale += 1;
            return None;
        }
        let e = self.running.entry(key).or_insert((0, 0.0));
        e.0 += 1;
        e.1 += reward as f64;
        if !done {
            return None;
        }
        let ep = *e;
        *e = (0, 0.0);
        if self.finished.len() == 100 {
            self.finished.pop_front();
        }
        self.finished.push_back(ep);
        self.total += 1;
        Some(ep)
    }

    /// Mean length and return of the last 100 finished episodes (NaN before the first).
    pub fn means(&self) -> (f32, f32) {
        if self.finished.is_empty() {
            return (f32::NAN, f32::NAN);
        }
        let n = self.finished.len() as f64;
        let len = self.finished.iter().map(|e| e.0 as f64).sum::<f64>() / n;
        let ret = self.finished.iter().map(|e| e.1).sum::<f64>() / n;
        (len as f32, ret as f32)
    }

    /// Episodes finished since this learner started.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Records not tracked because their incarnation was older than the live ones.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Running episodes held (bounded by actors x [`LIVE_INCARNATIONS`] x envs).
    pub fn running(&self) -> usize {
        self.running.len()
    }
}

/// Error of the episode log.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EpisodeLogError {
    /// Reading or writing the file failed (the cause is the source, printed once by `{:#}`).
    #[error("episode log I/O on {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// Maps an I/O error on `path` to [`EpisodeLogError::Io`].
fn io_error(path: &Path) -> impl Fn(std::io::Error) -> EpisodeLogError + '_ {
    move |source| EpisodeLogError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Appends [`EpisodeBlock`]s to `episodes.jsonl`. A resumed learner continues the numbering of
/// the existing file.
#[derive(Debug)]
pub struct EpisodeLog {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    /// Episodes already written (the next block starts at `written + 1`).
    written: u64,
    block: Vec<(u32, f64)>,
    start: Instant,
    last_flush: Instant,
}

impl EpisodeLog {
    /// Opens (appending) `<dir>/episodes.jsonl`.
    pub fn open(dir: &Path) -> Result<Self, EpisodeLogError> {
        let path = dir.join("episodes.jsonl");
        // The last complete line tells how many episodes an earlier incarnation logged (a torn
        // last line, from a crash mid-write, is skipped by the reader).
        let written = if path.exists() {
            read_episode_log(&path)?
                .last()
                .map_or(0, |b| b.episode + b.count as u64 - 1)
        } else {
            0
        };
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_error(&path))?;
        Ok(Self {
            path,
            out: BufWriter::new(f),
            written,
            block: Vec::with_capacity(BLOCK_EPISODES as usize),
            start: Instant::now(),
            last_flush: Instant::now(),
        })
    }

    /// Episodes per line for the block that starts at episode `first` (1-based).
    pub fn block_size(first: u64) -> usize {
        if first <= EXACT_EPISODES {
            1
        } else {
            BLOCK_EPISODES as usize
        }
    }

    /// Records one finished episode; writes a line when its block is complete.
    pub fn push(&mut self, len: u32, ret: f64, received: u64) -> Result<(), EpisodeLogError> {
        self.block.push((len, ret));
        if self.block.len() >= Self::block_size(self.written + 1) {
            self.write_block(received)?;
        }
        Ok(())
    }

    fn write_block(&mut self, received: u64) -> Result<(), EpisodeLogError> {
        if self.block.is_empty() {
            return Ok(());
        }
        let n = self.block.len() as f64;
        let b = EpisodeBlock {
            episode: self.written + 1,
            count: self.block.len() as u32,
            return_mean: self.block.iter().map(|e| e.1).sum::<f64>() / n,
            return_min: self.block.iter().map(|e| e.1).fold(f64::INFINITY, f64::min),
            return_max: self
                .block
                .iter()
                .map(|e| e.1)
                .fold(f64::NEG_INFINITY, f64::max),
            len_mean: self.block.iter().map(|e| e.0 as f64).sum::<f64>() / n,
            received,
            time_s: self.start.elapsed().as_secs_f64(),
        };
        self.written += self.block.len() as u64;
        self.block.clear();
        let line = serde_json::to_string(&b).expect("an EpisodeBlock always serializes");
        writeln!(self.out, "{line}").map_err(io_error(&self.path))
    }

    /// Flushes buffered lines if a second has passed since the last flush.
    pub fn maybe_flush(&mut self) -> Result<(), EpisodeLogError> {
        if self.last_flush.elapsed().as_secs_f64() >= 1.0 {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes a partial block (at the end of a run) and flushes.
    pub fn finish(&mut self, received: u64) -> Result<(), EpisodeLogError> {
        self.write_block(received)?;
        self.flush()
    }

    fn flush(&mut self) -> Result<(), EpisodeLogError> {
        self.last_flush = Instant::now();
        self.out.flush().map_err(io_error(&self.path))
    }
}

/// Reads `episodes.jsonl` (skipping a torn last line).
pub fn read_episode_log(path: &Path) -> Result<Vec<EpisodeBlock>, EpisodeLogError> {
    let io = io_error(path);
    let f = std::fs::File::open(path).map_err(&io)?;
    let mut out = Vec::new();
    for line in std::io::BufReader::new(f).lines() {
        if let Ok(b) = serde_json::from_str::<EpisodeBlock>(&line.map_err(&io)?) {
            out.push(b);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_incarnation_evicts_the_oldest_and_state_stays_bounded() {
        let mut e = Episodes::default();
        // Actor 0 restarts 50 times, each incarnation leaving 4 envs mid-episode.
        for inc in 1..=50u64 {
            for env in 0..4 {
                assert_eq!(e.record((0, inc, env), 1.0, false), None);
            }
            assert!(e.running() <= LIVE_INCARNATIONS * 4, "at incarnation {inc}");
        }
        assert_eq!(e.running(), LIVE_INCARNATIONS * 4);
        // The predecessor's late batch still counts; an older one is stale, not tracked.
        assert_eq!(e.record((0, 49, 0), 1.0, true), Some((2, 2.0)));
        assert_eq!(e.record((0, 3, 0), 1.0, true), None);
        assert_eq!(e.stale(), 1);
        assert_eq!(e.running(), LIVE_INCARNATIONS * 4);
        // Another actor id has its own incarnations.
        assert_eq!(e.record((1, 1, 0), 5.0, true), Some((1, 5.0)));
        assert_eq!(e.total(), 2);
    }

    #[test]
    fn episodes_are_reconstructed_per_env_and_counted() {
        let mut e = Episodes::default();
        assert!(e.means().0.is_nan());
        // Two envs interleaved: env 0 runs 3 steps, env 1 runs 2 steps.
        assert_eq!(e.record((0, 1, 0), 1.0, false), None);
        assert_eq!(e.record((0, 1, 1), -1.0, false), None);
        assert_eq!(e.record((0, 1, 0), 1.0, false), None);
        assert_eq!(e.record((0, 1, 1), -2.0, true), Some((2, -3.0)));
        assert_eq!(e.record((0, 1, 0), 1.0, true), Some((3, 3.0)));
        assert_eq!(e.total(), 2);
        assert_eq!(e.means(), (2.5, 0.0));
        // The next episode of env 0 starts from zero.
        assert_eq!(e.record((0, 1, 0), 5.0, true), Some((1, 5.0)));
    }

    #[test]
    fn log_is_exact_then_blocked_and_resumes_numbering() {
        let dir = std::env::temp_dir().join(format!(
            "navfleet-episodes-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let total = EXACT_EPISODES + 2 * BLOCK_EPISODES as u64 + 7;
        {
            let mut log = EpisodeLog::open(&dir).unwrap();
            for i in 0..total {
                log.push(10, i as f64, i * 10).unwrap();
            }
            log.finish(total * 10).unwrap();
        }
        let blocks = read_episode_log(&dir.join("episodes.jsonl")).unwrap();
        assert_eq!(blocks.len() as u64, EXACT_EPISODES + 3);
        assert!(blocks[..EXACT_EPISODES as usize]
            .iter()
            .all(|b| b.count == 1));
        assert_eq!(blocks[0].episode, 1);
        assert_eq!(blocks[0].return_mean, 0.0);
        let b = &blocks[EXACT_EPISODES as usize];
        assert_eq!((b.episode, b.count), (EXACT_EPISODES + 1, BLOCK_EPISODES));
        // Returns 1000..=1099: mean 1049.5, min 1000, max 1099.
        assert_eq!(
            (b.return_mean, b.return_min, b.return_max),
            (1049.5, 1000.0, 1099.0)
        );
        let last = blocks.last().unwrap();
        assert_eq!(last.count, 7);
        assert_eq!(last.episode + last.count as u64 - 1, total);
        // A resumed learner continues the numbering.
        {
            let mut log = EpisodeLog::open(&dir).unwrap();
            for _ in 0..BLOCK_EPISODES {
                log.push(1, 0.0, 0).unwrap();
            }
            log.finish(0).unwrap();
        }
        let blocks = read_episode_log(&dir.join("episodes.jsonl")).unwrap();
        assert_eq!(blocks.last().unwrap().episode, total + 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
