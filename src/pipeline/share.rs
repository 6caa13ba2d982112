//! This process's share of a study's evaluating: how many evaluations it runs at once (its other threads wait
//! for workers meanwhile), the length of its leases, how many evaluations of one search may be in flight, and how
//! often an evaluation it runs keeps its progress in the store.

use crate::store::Store;
use std::sync::Mutex;

/// How this process takes part in evaluating a study.
pub(super) struct Share {
    free: Mutex<usize>,
    lease_s: f64,
    in_flight: usize,
    checkpoint_every_s: f64,
}

impl Default for Share {
    /// No limit on the evaluations at once, 60 s leases, one evaluation of a search in flight, the default
    /// checkpoint interval.
    fn default() -> Self {
        Share {
            free: Mutex::new(usize::MAX),
            lease_s: 60.0,
            in_flight: 1,
            checkpoint_every_s: crate::evaluation::CHECKPOINT_EVERY_S,
        }
    }
}

impl Share {
    /// `evaluators` evaluations at once (at least one), leases of `lease_s` (at least 0.1 s), `in_flight`
    /// evaluations of one search at once (at least one), a checkpoint at most every `checkpoint_every_s`
    /// seconds of an evaluation's work (0: after every control step).
    pub fn new(
        evaluators: usize,
        lease_s: f64,
        in_flight: usize,
        checkpoint_every_s: f64,
    ) -> Share {
        Share {
            free: Mutex::new(evaluators.max(1)),
            lease_s: lease_s.max(0.1),
            in_flight: in_flight.max(1),
            checkpoint_every_s: checkpoint_every_s.max(0.0),
        }
    }

    /// Seconds of an evaluation's work between two of its checkpoints.
    pub fn checkpoint_every(&self) -> f64 {
        self.checkpoint_every_s
    }

    /// How many evaluations of one search may be in flight at once (1: sequential proposals).
    pub fn in_flight(&self) -> usize {
        self.in_flight
    }

    /// The length of this process's leases, s.
    pub fn lease_seconds(&self) -> f64 {
        self.lease_s
    }

    /// A free evaluation slot, if any. Given back when dropped, which wakes `store`'s waiters: a thread waiting
    /// for a slot looks again.
    pub fn slot<'a>(&'a self, store: &'a Store) -> Option<Slot<'a>> {
        let mut free = self.free.lock().unwrap_or_else(|e| e.into_inner());
        (*free > 0).then(|| {
            *free -= 1;
            Slot { share: self, store }
        })
    }
}

/// One of this process's evaluation slots, given back when dropped.
pub(super) struct Slot<'a> {
    share: &'a Share,
    store: &'a Store,
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        *self.share.free.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.store.wake();
    }
}
