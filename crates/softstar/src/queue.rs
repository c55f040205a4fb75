//! An indexed binary max-heap over dense `u32` ids with in-place priority increases.
//!
//! SoftStar's queue holds states with unpropagated mass; pushing mass into a queued state only
//! ever *raises* its priority, so `push_or_increase` is a sift-up from the state's current slot.
//! Positions are kept in a dense `Vec<u32>` indexed by id (no hashing), which is what makes it
//! faster than a hash-indexed queue such as the `priority-queue` crate (see `benches/`).

/// Marker for "not in the heap".
const ABSENT: u32 = u32::MAX;

/// Indexed binary max-heap of `(priority, id)`.
#[derive(Debug, Clone, Default)]
pub struct IndexedMaxHeap {
    /// Heap-ordered `(priority, id)`.
    slots: Vec<(f64, u32)>,
    /// `pos[id]` = slot of `id`, or [`ABSENT`].
    pos: Vec<u32>,
}

impl IndexedMaxHeap {
    /// An empty heap.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of queued ids.
    #[must_use]
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether the heap is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Iterates over queued `(priority, id)` in heap order.
    pub fn iter(&self) -> impl Iterator<Item = (f64, u32)> + '_ {
        self.slots.iter().copied()
    }

    /// Inserts `id` with `priority`, or raises its priority if it is queued with a lower one.
    /// A lower priority for a queued id is ignored (SoftStar only ever raises priorities).
    /// Amortised O(log n).
    #[inline]
    pub fn push_or_increase(&mut self, id: u32, priority: f64) {
        let i = id as usize;
        if i >= self.pos.len() {
            self.pos.resize(i + 1, ABSENT);
        }
        let p = self.pos[i];
        if p == ABSENT {
            let slot = self.slots.len();
            self.slots.push((priority, id));
            self.pos[i] = slot as u32;
            self.sift_up(slot);
        } else if priority > self.slots[p as usize].0 {
            self.slots[p as usize].0 = priority;
            self.sift_up(p as usize);
        }
    }

    /// The highest priority queued, if any. O(1).
    #[must_use]
    pub fn peek_priority(&self) -> Option<f64> {
        self.slots.first().map(|&(p, _)| p)
    }

    /// Removes and returns the highest-priority entry. O(log n).
    pub fn pop(&mut self) -> Option<(f64, u32)> {
        let last = self.slots.pop()?;
        if self.slots.is_empty() {
            self.pos[last.1 as usize] = ABSENT;
            return Some(last);
        }
        let top = std::mem::replace(&mut self.slots[0], last);
        self.pos[top.1 as usize] = ABSENT;
        self.pos[last.1 as usize] = 0;
        self.sift_down(0);
        Some(top)
    }

    /// Removes `id` if it is queued and returns its priority. O(log n).
    pub fn remove(&mut self, id: u32) -> Option<f64> {
        let p = *self.pos.get(id as usize)?;
        if p == ABSENT {
            return None;
        }
        let slot = p as usize;
        let removed = self.slots[slot].0;
        let last = self
            .slots
            .pop()
            .expect("a queued id means a non-empty heap");
        self.pos[id as usize] = ABSENT;
        if slot < self.slots.len() {
            self.slots[slot] = last;
            self.pos[last.1 as usize] = slot as u32;
            if last.0 > removed {
                self.sift_up(slot);
            } else {
                self.sift_down(slot);
            }
        }
        Some(removed)
    }

    /// Keeps only the `k` highest-priority entries and returns the removed ones. O(n).
    pub fn truncate_to_best(&mut self, k: usize, removed: &mut Vec<(f64, u32)>) {
        removed.clear();
        if self.slots.len() <= k {
            return;
        }
        // Partition so the best k come first, then rebuild the heap in O(n).
        self.slots
            .select_nth_unstable_by(k, |a, b| b.0.total_cmp(&a.0));
        removed.extend(self.slots.drain(k..));
        for &(_, id) in removed.iter() {
            self.pos[id as usize] = ABSENT;
        }
        for (slot, &(_, id)) in self.slots.iter().enumerate() {
            self.pos[id as usize] = slot as u32;
        }
        for slot in (0..self.slots.len() / 2).rev() {
            self.sift_down(slot);
        }
    }

    /// Recomputes every queued id's priority with `priority(id)` and restores heap order. O(n).
    pub fn reprioritize(&mut self, priority: impl Fn(u32) -> f64) {
        for slot in &mut self.slots {
            slot.0 = priority(slot.1);
        }
        for slot in (0..self.slots.len() / 2).rev() {
            self.sift_down(slot);
        }
    }

    #[inline]
    fn sift_up(&mut self, mut slot: usize) {
        let item = self.slots[slot];
        while slot > 0 {
            let parent = (slot - 1) / 2;
            if self.slots[parent].0 >= item.0 {
                break;
            }
            self.slots[slot] = self.slots[parent];
            self.pos[self.slots[slot].1 as usize] = slot as u32;
            slot = parent;
        }
        self.slots[slot] = item;
        self.pos[item.1 as usize] = slot as u32;
    }

    #[inline]
    fn sift_down(&mut self, mut slot: usize) {
        let n = self.slots.len();
        let item = self.slots[slot];
        loop {
            let left = 2 * slot + 1;
            if left >= n {
                break;
            }
            let right = left + 1;
            let child = if right < n && self.slots[right].0 > self.slots[left].0 {
                right
            } else {
                left
            };
            if self.slots[child].0 <= item.0 {
                break;
            }
            self.slots[slot] = self.slots[child];
            self.pos[self.slots[slot].1 as usize] = slot as u32;
            slot = child;
        }
        self.slots[slot] = item;
        self.pos[item.1 as usize] = slot as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn pops_in_priority_order(ops in proptest::collection::vec((0u32..50, -100.0f64..100.0), 1..300)) {
            let mut heap = IndexedMaxHeap::new();
            let mut model = std::collections::HashMap::new();
            for &(id, p) in &ops {
                heap.push_or_increase(id, p);
                let e = model.entry(id).or_insert(p);
                if p > *e { *e = p; }
            }
            prop_assert_eq!(heap.len(), model.len());
            let mut last = f64::INFINITY;
            while let Some((p, id)) = heap.pop() {
                prop_assert!(p <= last);
                prop_assert_eq!(model.remove(&id), Some(p));
                last = p;
            }
            prop_assert!(model.is_empty());
        }

        #[test]
        fn removal_keeps_heap_order(ps in proptest::collection::vec(-100.0f64..100.0, 1..100), gone in proptest::collection::vec(0u32..120, 0..60)) {
            let mut heap = IndexedMaxHeap::new();
            let mut model = std::collections::HashMap::new();
            for (i, &p) in ps.iter().enumerate() {
                heap.push_or_increase(i as u32, p);
                model.insert(i as u32, p);
            }
            for &id in &gone {
                prop_assert_eq!(heap.remove(id), model.remove(&id));
            }
            prop_assert_eq!(heap.len(), model.len());
            let mut last = f64::INFINITY;
            while let Some((p, id)) = heap.pop() {
                prop_assert!(p <= last);
                prop_assert_eq!(model.remove(&id), Some(p));
                last = p;
            }
        }

        #[test]
        fn truncation_keeps_the_best(ps in proptest::collection::vec(-100.0f64..100.0, 1..100), k in 0usize..100) {
            let mut heap = IndexedMaxHeap::new();
            for (i, &p) in ps.iter().enumerate() { heap.push_or_increase(i as u32, p); }
            let mut removed = Vec::new();
            heap.truncate_to_best(k, &mut removed);
            let mut sorted = ps.clone();
            sorted.sort_by(|a, b| b.total_cmp(a));
            let kept = k.min(ps.len());
            prop_assert_eq!(heap.len(), kept);
            prop_assert_eq!(removed.len(), ps.len() - kept);
            let mut got = Vec::new();
            while let Some((p, _)) = heap.pop() { got.push(p); }
            prop_assert_eq!(&got[..], &sorted[..kept]);
        }
    }
}
