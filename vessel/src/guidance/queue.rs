//! D* Lite's priority queue U: the vertices with their keys, the smallest first, with the
//! paper's Insert, Update and Remove (Koenig and Likhachev, 2002, Figure 3).
//!
//! A 4-ary heap that knows where each vertex sits in it, so a vertex is queued at most once
//! and a changed key moves its one entry. A heap with lazy deletion instead pushes a new entry
//! for every change and skips the stale ones on the way out: the first plan across a
//! 1000 × 1000 grid left it several times more entries than vertices queued, and popping
//! them was the planner's largest cost.

/// Where a vertex not in the queue "sits".
const ABSENT: u32 = u32::MAX;
/// Children per heap node: a shallower heap than a binary one, and a node's children share
/// a cache line.
const ARITY: usize = 4;

/// A priority queue of vertices `0..n` by key, smallest first.
#[derive(Debug, Clone)]
pub struct VertexQueue<K> {
    /// The heap: (key, vertex), each node's key no larger than its children's.
    heap: Vec<(K, u32)>,
    /// Each vertex's index in `heap`, or [`ABSENT`].
    position: Vec<u32>,
}

impl<K: Ord + Copy> VertexQueue<K> {
    /// An empty queue for vertices `0..n` (`n` < 2³²).
    pub fn new(n: usize) -> Self {
        assert!(n < ABSENT as usize, "{n} vertices do not fit a u32 index");
        Self {
            heap: Vec::new(),
            position: vec![ABSENT; n],
        }
    }

    /// Vertices queued.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// The key `v` is queued under, if it is queued.
    pub fn key(&self, v: usize) -> Option<K> {
        let at = self.position[v];
        (at != ABSENT).then(|| self.heap[at as usize].0)
    }

    /// The smallest key and its vertex.
    pub fn top(&self) -> Option<(K, usize)> {
        self.heap.first().map(|&(k, v)| (k, v as usize))
    }

    /// Queues `v` under `key`, or moves it there if it is queued already (Insert and Update).
    pub fn set(&mut self, v: usize, key: K) {
        let at = self.position[v];
        if at == ABSENT {
            self.heap.push((key, v as u32));
            let last = self.heap.len() - 1;
            self.sift_up(last);
        } else {
            let at = at as usize;
            let old = self.heap[at].0;
            self.heap[at].0 = key;
            if key < old {
                self.sift_up(at);
            } else {
                self.sift_down(at);
            }
        }
    }

    /// Takes `v` out of the queue if it is in it (Remove).
    pub fn remove(&mut self, v: usize) {
        let at = self.position[v];
        if at == ABSENT {
            return;
        }
        let at = at as usize;
        self.position[v] = ABSENT;
        let last = self.heap.pop().expect("a queued vertex is in the heap");
        if at < self.heap.len() {
            let old = self.heap[at].0;
            self.place(at, last);
            if last.0 < old {
                self.sift_up(at);
            } else {
                self.sift_down(at);
            }
        }
    }

    /// Puts `entry` at heap index `at` and records where its vertex now is.
    fn place(&mut self, at: usize, entry: (K, u32)) {
        self.heap[at] = entry;
        self.position[entry.1 as usize] = at as u32;
    }

    fn sift_up(&mut self, mut at: usize) {
        let entry = self.heap[at];
        while at > 0 {
            let parent = (at - 1) / ARITY;
            if self.heap[parent].0 <= entry.0 {
                break;
            }
            self.place(at, self.heap[parent]);
            at = parent;
        }
        self.place(at, entry);
    }

    fn sift_down(&mut self, mut at: usize) {
        let entry = self.heap[at];
        let n = self.heap.len();
        loop {
            let first = at * ARITY + 1;
            if first >= n {
                break;
            }
            let smallest = (first..(first + ARITY).min(n))
                .min_by_key(|&c| self.heap[c].0)
                .expect("at least one child");
            if self.heap[smallest].0 >= entry.0 {
                break;
            }
            self.place(at, self.heap[smallest]);
            at = smallest;
        }
        self.place(at, entry);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::BTreeMap;

    /// Random inserts, updates up and down, removes and pops against an ordered map of
    /// (key, vertex), the independent model; the top always agrees.
    #[test]
    fn it_agrees_with_an_ordered_map_under_random_operations() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 300;
        let mut q = VertexQueue::new(n);
        let mut model: BTreeMap<(u64, usize), ()> = BTreeMap::new();
        let mut keys: Vec<Option<u64>> = vec![None; n];
        for _ in 0..20_000 {
            let v = rng.random_range(0..n);
            match rng.random_range(0..4) {
                0 | 1 => {
                    let key = rng.random_range(0..1000);
                    if let Some(old) = keys[v] {
                        model.remove(&(old, v));
                    }
                    model.insert((key, v), ());
                    keys[v] = Some(key);
                    q.set(v, key);
                }
                2 => {
                    if let Some(old) = keys[v].take() {
                        model.remove(&(old, v));
                    }
                    q.remove(v);
                }
                _ => {
                    if let Some((key, top)) = q.top() {
                        let (&(want, _), _) = model.first_key_value().expect("not empty");
                        assert_eq!(key, want);
                        assert_eq!(keys[top], Some(key));
                        model.remove(&(key, top));
                        keys[top] = None;
                        q.remove(top);
                    } else {
                        assert!(model.is_empty());
                    }
                }
            }
            assert_eq!(q.len(), model.len());
            assert_eq!(q.key(v), keys[v]);
            assert_eq!(
                q.top().map(|(k, _)| k),
                model.first_key_value().map(|(&(k, _), _)| k)
            );
        }
        // Drained, the keys come out in order.
        let mut last = 0;
        while let Some((key, v)) = q.top() {
            assert!(key >= last);
            last = key;
            q.remove(v);
        }
        assert!(q.is_empty());
    }
}
