//! The roll-back timeline: the inputs of the last few hundred milliseconds, every few with a
//! snapshot of the state before it, so that an input that arrives late is applied at its own
//! time — restore the newest snapshot at or before its place, re-apply what followed with the
//! late input in its place. Generic over what it snapshots ([`Replay`]), so it is tested here
//! with a toy state.

use std::collections::VecDeque;

/// A state that inputs `I` are applied to and that can be snapshotted and restored.
pub(crate) trait Replay<I> {
    /// What a snapshot holds.
    type Snapshot;
    /// The state now.
    fn snapshot(&self) -> Self::Snapshot;
    /// Makes `snapshot` the state again (a roll-back; the state may carry over what must not
    /// be undone, such as arrival counters).
    fn restore(&mut self, snapshot: Self::Snapshot);
    /// Applies `input` at `t` ns.
    fn apply(&mut self, t: u64, input: &I);
}

/// One remembered input.
#[derive(Debug, Clone)]
struct Entry<S, I> {
    t: u64,
    rank: u8,
    input: I,
    /// The state before this input was applied (every `every`-th entry and the oldest).
    before: Option<Box<S>>,
}

/// Inputs ordered by (time ns, rank), with sparse snapshots. Steady state allocates nothing:
/// snapshot boxes of forgotten entries are kept for the next snapshots, and a roll-back's
/// entries pass through a buffer that keeps its capacity.
#[derive(Debug, Clone)]
pub(crate) struct Timeline<S, I> {
    entries: VecDeque<Entry<S, I>>,
    since_snapshot: usize,
    every: usize,
    /// Boxes of snapshots no longer needed, reused.
    spare: Vec<Box<S>>,
    /// The entries a roll-back re-applies (kept for its capacity).
    redo: Vec<Entry<S, I>>,
}

impl<S, I: Clone> Timeline<S, I> {
    /// A timeline that snapshots before every `every`-th input (a roll-back re-applies at most
    /// that many extra inputs).
    pub fn new(every: usize) -> Self {
        Timeline {
            entries: VecDeque::new(),
            since_snapshot: 0,
            every,
            spare: Vec::new(),
            redo: Vec::new(),
        }
    }

    /// Forgets every input (after a jump of the time base).
    pub fn clear(&mut self) {
        let spare = &mut self.spare;
        spare.extend(self.entries.drain(..).filter_map(|e| e.before));
    }

    /// Inputs remembered.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Applies `input` at (`t`, `rank`) to `state`: at once when it is not older than the newest
    /// input, otherwise by rolling back. Equal keys keep their arrival order. Returns true when it
    /// rolled back.
    pub fn insert<R>(&mut self, state: &mut R, t: u64, rank: u8, input: I) -> bool
    where
        R: Replay<I, Snapshot = S>,
    {
        let key = (t, rank);
        let in_order = self.entries.back().is_none_or(|e| key >= (e.t, e.rank));
        if in_order {
            self.apply_and_record(state, t, rank, input);
            return false;
        }
        // The first entry after the input's place, and the newest snapshot at or before it.
        let idx = self
            .entries
            .iter()
            .position(|e| (e.t, e.rank) > key)
            .unwrap_or(self.entries.len());
        let j = (0..idx.min(self.entries.len().saturating_sub(1)) + 1)
            .rev()
            .find(|&k| self.entries[k].before.is_some())
            .unwrap_or(0);
        let mut redo = std::mem::take(&mut self.redo);
        redo.extend(self.entries.drain(j..));
        let snapshot = redo.first_mut().and_then(|e| e.before.take());
        debug_assert!(snapshot.is_some(), "the oldest entry keeps its snapshot");
        if let Some(mut snap) = snapshot {
            // The box keeps the state being dropped and goes back to the spares.
            let old = std::mem::replace(&mut *snap, state.snapshot());
            state.restore(old);
            self.spare.push(snap);
        }
        // The first re-applied input takes a fresh snapshot.
        self.since_snapshot = self.every;
        let late_at = idx - j;
        let mut late = Some(input);
        for (k, mut e) in redo.drain(..).enumerate() {
            if k == late_at
                && let Some(li) = late.take()
            {
                self.apply_and_record(state, t, rank, li);
            }
            if let Some(b) = e.before.take() {
                self.spare.push(b);
            }
            self.apply_and_record(state, e.t, e.rank, e.input);
        }
        self.redo = redo;
        if let Some(li) = late {
            self.apply_and_record(state, t, rank, li);
        }
        true
    }

    /// Forgets whole blocks of inputs (from one snapshot to the next) whose next snapshot is
    /// older than `newest − window` ns; the oldest entry kept has a snapshot.
    pub fn forget_older_than(&mut self, newest: u64, window: u64) {
        while let Some(k) = self
            .entries
            .iter()
            .skip(1)
            .position(|e| e.before.is_some())
            .map(|k| k + 1)
        {
            if self.entries[k].t + window < newest {
                let spare = &mut self.spare;
                spare.extend(self.entries.drain(..k).filter_map(|e| e.before));
            } else {
                break;
            }
        }
    }

    fn apply_and_record<R>(&mut self, state: &mut R, t: u64, rank: u8, input: I)
    where
        R: Replay<I, Snapshot = S>,
    {
        let before = if self.entries.is_empty() || self.since_snapshot >= self.every {
            self.since_snapshot = 0;
            Some(match self.spare.pop() {
                Some(mut b) => {
                    *b = state.snapshot();
                    b
                }
                None => Box::new(state.snapshot()),
            })
        } else {
            self.since_snapshot += 1;
            None
        };
        state.apply(t, &input);
        self.entries.push_back(Entry {
            t,
            rank,
            input,
            before,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A toy state: the inputs in the order applied (as (time, name)), and how often it was
    /// restored (carried over a restore, like the estimator's arrival counters).
    #[derive(Debug, Clone, Default, PartialEq)]
    struct Log {
        applied: Vec<(u64, char)>,
        restores: usize,
    }

    impl Replay<char> for Log {
        type Snapshot = Vec<(u64, char)>;
        fn snapshot(&self) -> Self::Snapshot {
            self.applied.clone()
        }
        fn restore(&mut self, snapshot: Self::Snapshot) {
            self.applied = snapshot;
            self.restores += 1;
        }
        fn apply(&mut self, t: u64, input: &char) {
            self.applied.push((t, *input));
        }
    }

    fn push(tl: &mut Timeline<Vec<(u64, char)>, char>, log: &mut Log, t: u64, c: char) -> bool {
        tl.insert(log, t, c as u8, c)
    }

    #[test]
    fn in_order_inputs_are_applied_once_without_roll_back() {
        let (mut tl, mut log) = (Timeline::new(3), Log::default());
        for (t, c) in [(1, 'a'), (2, 'b'), (2, 'c'), (5, 'd')] {
            assert!(!push(&mut tl, &mut log, t, c));
        }
        assert_eq!(log.applied, [(1, 'a'), (2, 'b'), (2, 'c'), (5, 'd')]);
        assert_eq!(log.restores, 0);
    }

    #[test]
    fn a_late_input_lands_in_its_place_and_what_followed_is_reapplied() {
        let (mut tl, mut log) = (Timeline::new(2), Log::default());
        for t in 1..=9 {
            push(&mut tl, &mut log, t * 10, 'x');
        }
        assert!(push(&mut tl, &mut log, 45, 'L'));
        let times: Vec<u64> = log.applied.iter().map(|a| a.0).collect();
        assert_eq!(times, [10, 20, 30, 40, 45, 50, 60, 70, 80, 90]);
        assert_eq!(log.restores, 1);
        // Older than everything: restored to the first snapshot, applied first.
        assert!(push(&mut tl, &mut log, 5, 'E'));
        assert_eq!(log.applied[0], (5, 'E'));
        assert_eq!(log.applied.len(), 11);
    }

    #[test]
    fn the_result_equals_the_in_order_result_for_any_arrival_order() {
        // Every arrival order of a shuffled sequence gives the in-order application.
        let inputs: Vec<(u64, char)> = (0..40)
            .map(|k| (k * 7 % 23, (b'a' + k as u8 % 26) as char))
            .collect();
        let mut sorted = inputs.clone();
        sorted.sort_by_key(|&(t, c)| (t, c as u8));
        for every in [1, 2, 8] {
            let (mut tl, mut log) = (Timeline::new(every), Log::default());
            for &(t, c) in &inputs {
                push(&mut tl, &mut log, t, c);
            }
            assert_eq!(log.applied, sorted, "snapshot every {every}");
        }
    }

    #[test]
    fn equal_keys_keep_their_arrival_order() {
        let (mut tl, mut log) = (Timeline::new(4), Log::default());
        push(&mut tl, &mut log, 10, 'a');
        push(&mut tl, &mut log, 30, 'z');
        // Two inputs with the same key arrive late: the second goes after the first.
        tl.insert(&mut log, 20, 1, 'p');
        tl.insert(&mut log, 20, 1, 'q');
        let names: String = log.applied.iter().map(|a| a.1).collect();
        assert_eq!(names, "apqz");
    }

    #[test]
    fn old_blocks_are_forgotten_and_the_oldest_kept_has_a_snapshot() {
        let (mut tl, mut log) = (Timeline::new(4), Log::default());
        for t in 0..100 {
            push(&mut tl, &mut log, t, 'x');
            tl.forget_older_than(t, 20);
        }
        assert!(tl.len() <= 20 + 5 + 1, "kept {}", tl.len());
        assert!(tl.entries[0].before.is_some());
        // A late input inside the window still rolls back correctly.
        assert!(push(&mut tl, &mut log, 90, 'L'));
        assert_eq!(log.applied.iter().filter(|a| a.1 == 'L').count(), 1);
        let last: Vec<u64> = log.applied.iter().rev().take(11).map(|a| a.0).collect();
        assert_eq!(last, [99, 98, 97, 96, 95, 94, 93, 92, 91, 90, 90]);
    }
}
