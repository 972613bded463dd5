//! Merging roughly time-ordered streams into one ordered stream with bounded memory: items are
//! held in a heap by key until every stream has moved `window` past them.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

struct Held<K, T> {
    key: K,
    seq: u64,
    item: T,
}

impl<K: Ord, T> PartialEq for Held<K, T> {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key && self.seq == other.seq
    }
}

impl<K: Ord, T> Eq for Held<K, T> {}

impl<K: Ord, T> PartialOrd for Held<K, T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<K: Ord, T> Ord for Held<K, T> {
    fn cmp(&self, other: &Self) -> Ordering {
        (&self.key, self.seq).cmp(&(&other.key, other.seq))
    }
}

/// Items in key order, equal keys in the order they were pushed.
pub struct Reorder<K, T> {
    heap: BinaryHeap<Reverse<Held<K, T>>>,
    seq: u64,
    /// Most items held at once.
    pub max_held: usize,
}

impl<K: Ord, T> Default for Reorder<K, T> {
    fn default() -> Self {
        Reorder {
            heap: BinaryHeap::new(),
            seq: 0,
            max_held: 0,
        }
    }
}

impl<K: Ord, T> Reorder<K, T> {
    /// Holds `item` under `key`.
    pub fn push(&mut self, key: K, item: T) {
        self.heap.push(Reverse(Held {
            key,
            seq: self.seq,
            item,
        }));
        self.seq += 1;
        self.max_held = self.max_held.max(self.heap.len());
    }

    /// The smallest held item, when `ready` says its key may go.
    pub fn pop_if(&mut self, ready: impl FnOnce(&K) -> bool) -> Option<(K, T)> {
        if ready(&self.heap.peek()?.0.key) {
            self.heap.pop().map(|Reverse(h)| (h.key, h.item))
        } else {
            None
        }
    }

    /// Items held.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn releases_in_key_order_with_ties_in_arrival_order() {
        let mut r = Reorder::default();
        for (k, v) in [(3, 'a'), (1, 'b'), (3, 'c'), (2, 'd')] {
            r.push(k, v);
        }
        assert_eq!(r.pop_if(|k| *k < 2), Some((1, 'b')));
        assert_eq!(r.pop_if(|k| *k < 2), None);
        let rest: Vec<char> = std::iter::from_fn(|| r.pop_if(|_| true).map(|x| x.1)).collect();
        assert_eq!(rest, ['d', 'a', 'c']);
        assert_eq!(r.max_held, 4);
    }
}
