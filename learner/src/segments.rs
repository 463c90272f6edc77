//! A2C's segment assembly: the transition stream cut into per-(actor, env) segments of T
//! consecutive steps. It runs where the records are staged (the ingest thread, under the staging
//! lock: [`crate::ingest::IngestHandle::with_segments`]), so the update thread only moves finished
//! segments ([`SegmentQueue`]) and never copies a transition (the A2C update is short,
//! 1.5-3 ms, and per-record assembly on its thread cost it several per cent).

use std::collections::{HashMap, VecDeque};

use navfleet_core::policy::sample_key;

use crate::ingest::TransitionRef;

/// One step of a segment.
#[derive(Debug, Clone)]
pub(crate) struct Step {
    pub(crate) key: u64,
    pub(crate) next_key: u64,
    pub(crate) action: u32,
    pub(crate) command: [f32; 2],
    pub(crate) reward: f32,
    pub(crate) terminated: bool,
    pub(crate) truncated: bool,
    pub(crate) log_mu: f32,
    pub(crate) version: u64,
}

/// T consecutive steps of one (actor, env) stream.
#[derive(Debug, Clone, Default)]
pub struct Segment {
    pub(crate) steps: Vec<Step>,
    pub(crate) obs: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    last_seq: u64,
}

impl Segment {
    fn clear(&mut self) {
        self.steps.clear();
        self.obs.clear();
        self.next_obs.clear();
    }
}

/// Cuts the stream into segments of `t` steps.
#[derive(Debug)]
pub struct SegmentAssembler {
    t: usize,
    max_ready: usize,
    open: HashMap<(u32, u32), Segment>,
    ready: VecDeque<Segment>,
    free: Vec<Segment>,
    /// Partial segments discarded because of a `seq` gap.
    pub cut: u64,
    /// Ready segments dropped because the learner fell behind (`max_ready` reached).
    pub dropped: u64,
}

impl SegmentAssembler {
    /// Assembler of `t`-step segments, keeping at most `max_ready` complete ones (oldest are
    /// dropped first: on-policy data loses value with age).
    pub fn new(t: usize, max_ready: usize) -> Self {
        Self {
            t,
            max_ready,
            open: HashMap::new(),
            ready: VecDeque::new(),
            free: Vec::new(),
            cut: 0,
            dropped: 0,
        }
    }

    /// Feeds one transition.
    pub fn push(&mut self, tr: &TransitionRef<'_>) {
        let seg = self.open.entry((tr.actor_id, tr.env_index)).or_default();
        if !seg.steps.is_empty() && tr.seq != seg.last_seq.wrapping_add(1) {
            self.cut += 1;
            seg.clear();
        }
        seg.last_seq = tr.seq;
        seg.steps.push(Step {
            key: sample_key(tr.actor_id, tr.env_index, tr.seq),
            next_key: sample_key(tr.actor_id, tr.env_index, tr.seq.wrapping_add(1)),
            action: tr.action,
            command: tr.command,
            reward: tr.reward,
            terminated: tr.terminated,
            truncated: tr.truncated,
            log_mu: tr.behaviour_log_prob,
            version: tr.policy_version,
        });
        seg.obs.extend_from_slice(tr.obs);
        seg.next_obs.extend_from_slice(tr.next_obs);
        if seg.steps.len() == self.t {
            // Swap in a recycled (cleared) segment so steady state allocates nothing; keep the
            // stream's position so the next step continues without a false gap.
            let mut fresh = self.free.pop().unwrap_or_default();
            fresh.last_seq = seg.last_seq;
            std::mem::swap(seg, &mut fresh);
            self.ready.push_back(fresh);
            while self.ready.len() > self.max_ready {
                if let Some(old) = self.ready.pop_front() {
                    self.recycle(old);
                }
                self.dropped += 1;
            }
        }
    }

    /// Returns a consumed segment's buffers for reuse.
    fn recycle(&mut self, mut s: Segment) {
        if self.free.len() < self.max_ready {
            s.clear();
            self.free.push(s);
        }
    }

    /// Complete segments waiting.
    pub fn ready(&self) -> usize {
        self.ready.len()
    }

    /// Moves the complete segments and the gap and drop counts into `q` (whose own bound then
    /// applies), and takes back the segments `q` has consumed.
    pub(crate) fn hand_over(&mut self, q: &mut SegmentQueue) {
        q.ready.append(&mut self.ready);
        q.cut += std::mem::take(&mut self.cut);
        q.dropped += std::mem::take(&mut self.dropped);
        while q.ready.len() > q.max_ready {
            if let Some(old) = q.ready.pop_front() {
                q.used.push(old);
            }
            q.dropped += 1;
        }
        for s in q.used.drain(..) {
            self.recycle(s);
        }
    }
}

/// The pacing level of strict on-policy lock-step (A2C's and PPO's `lock_step`): one batch of
/// `batch` env steps beyond `at_update`, the env steps drained when the last update ran. If a
/// batch's worth has been *drained* into the assembler and still no batch is ready (segments cut
/// by gaps, or spread over more worlds than one batch takes), one batch more: never a learner
/// waiting for actors it paused. Received-but-not-yet-drained steps do not count as starving:
/// they are the batch on its way (counting them granted an extra step acted one version late).
pub(crate) fn lock_step_level(at_update: u64, batch: u64, drained: u64, received: u64) -> u64 {
    let room = at_update + batch;
    if drained >= room {
        received.max(drained) + batch
    } else {
        room
    }
}

/// The update thread's side: complete segments oldest first, the consumed ones to hand back,
/// and the run's gap and drop counts.
#[derive(Debug, Default)]
pub struct SegmentQueue {
    pub(crate) ready: VecDeque<Segment>,
    pub(crate) used: Vec<Segment>,
    max_ready: usize,
    /// Partial segments discarded because of a `seq` gap (run total).
    pub cut: u64,
    /// Ready segments dropped because the learner fell behind (run total).
    pub dropped: u64,
}

impl SegmentQueue {
    /// An empty queue keeping at most `max_ready` complete segments (oldest dropped first).
    pub fn new(max_ready: usize) -> Self {
        Self {
            max_ready,
            ..Default::default()
        }
    }

    /// Complete segments waiting.
    pub fn ready(&self) -> usize {
        self.ready.len()
    }

    /// Writes the queue's fields of a metrics record: ready segments, gaps and drops.
    pub(crate) fn record_metrics(&self, r: &mut crate::metrics::MetricsRecord) {
        r.segments_ready = Some(self.ready() as u64);
        r.seq_gaps = self.cut;
        r.segments_dropped = self.dropped;
    }
}

/// A `[T, B]` batch of segments flattened time-major (index `t * B + j`), on the host.
#[derive(Debug, Default)]
pub(crate) struct SegmentBatch {
    pub(crate) obs: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    pub(crate) keys: Vec<u64>,
    pub(crate) next_keys: Vec<u64>,
    pub(crate) actions: Vec<i64>,
    /// `[n][2]` unit commands (Gaussian policies).
    pub(crate) commands: Vec<f32>,
    pub(crate) rewards: Vec<f32>,
    pub(crate) terminated: Vec<bool>,
    pub(crate) episode_end: Vec<bool>,
    pub(crate) log_mu: Vec<f32>,
    pub(crate) versions: Vec<u64>,
}

impl SegmentBatch {
    /// Refills the batch from `segs` (each of `t` steps, observations of width `d`).
    pub(crate) fn fill(&mut self, segs: &[Segment], t: usize, d: usize) {
        let b = segs.len();
        let n = t * b;
        self.obs.resize(n * d, 0.0);
        self.next_obs.resize(n * d, 0.0);
        self.keys.resize(n, 0);
        self.next_keys.resize(n, 0);
        self.actions.resize(n, 0);
        self.commands.resize(2 * n, 0.0);
        self.rewards.resize(n, 0.0);
        self.terminated.resize(n, false);
        self.episode_end.resize(n, false);
        self.log_mu.resize(n, 0.0);
        self.versions.resize(n, 0);
        for (j, s) in segs.iter().enumerate() {
            for (k, st) in s.steps.iter().enumerate() {
                let i = k * b + j;
                self.obs[i * d..(i + 1) * d].copy_from_slice(&s.obs[k * d..(k + 1) * d]);
                self.next_obs[i * d..(i + 1) * d].copy_from_slice(&s.next_obs[k * d..(k + 1) * d]);
                self.keys[i] = st.key;
                self.next_keys[i] = st.next_key;
                self.actions[i] = i64::from(st.action);
                self.commands[2 * i..2 * i + 2].copy_from_slice(&st.command);
                self.rewards[i] = st.reward;
                self.terminated[i] = st.terminated;
                self.episode_end[i] = st.terminated || st.truncated;
                self.log_mu[i] = st.log_mu;
                self.versions[i] = st.version;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(actor: u32, env: u32, seq: u64, obs: &[f32]) -> TransitionRef<'_> {
        TransitionRef {
            actor_id: actor,
            env_index: env,
            seq,
            policy_version: seq,
            obs,
            action: 1,
            command: [0.0; 2],
            reward: seq as f32,
            terminated: false,
            truncated: false,
            next_obs: obs,
            behaviour_log_prob: -1.0,
        }
    }

    #[test]
    fn streams_are_cut_per_actor_and_env_and_a_gap_discards_the_partial_segment() {
        let obs = [0.5f32; 3];
        let mut a = SegmentAssembler::new(2, 100);
        // Two interleaved streams, then a gap in the first.
        for seq in 0..4 {
            a.push(&rec(0, 0, seq, &obs));
            a.push(&rec(1, 0, seq, &obs));
        }
        assert_eq!(a.ready(), 4);
        a.push(&rec(0, 0, 4, &obs));
        a.push(&rec(0, 0, 6, &obs)); // seq 5 lost: the one-step partial segment is cut
        assert_eq!(a.cut, 1);
        a.push(&rec(0, 0, 7, &obs));
        assert_eq!(a.ready(), 5);
        let mut q = SegmentQueue::new(100);
        a.hand_over(&mut q);
        assert_eq!((q.ready(), a.ready(), q.cut, a.cut), (5, 0, 1, 0));
        let last = q.ready.back().expect("a segment");
        let seqs: Vec<f32> = last.steps.iter().map(|s| s.reward).collect();
        assert_eq!(seqs, [6.0, 7.0]);
        assert_eq!(last.obs.len(), 2 * 3);
    }

    #[test]
    fn both_sides_drop_the_oldest_beyond_their_bound_and_count_it() {
        let obs = [0.0f32; 2];
        let mut a = SegmentAssembler::new(1, 3);
        for seq in 0..5 {
            a.push(&rec(0, 0, seq, &obs));
        }
        assert_eq!((a.ready(), a.dropped), (3, 2));
        let mut q = SegmentQueue::new(2);
        a.hand_over(&mut q);
        // The assembler's two drops move over, and the queue's bound drops one more.
        assert_eq!((q.ready(), q.dropped), (2, 3));
        assert_eq!(q.ready.front().expect("oldest").steps[0].reward, 3.0);
        // Consumed segments go back to the assembler for reuse.
        let used = q.ready.pop_front().expect("one");
        q.used.push(used);
        a.hand_over(&mut q);
        assert!(q.used.is_empty());
        // One recycled by the assembler's own drops, one by the queue's, and the consumed one.
        assert_eq!(a.free.len(), 3);
    }
}
