//! Jobs by index on a few scoped threads: the one pool the episode runner and the pipeline's stages share.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `job(0)`, …, `job(n − 1)` with up to `workers` of them at once, each thread taking the next index, and
/// returns their values in index order. Every job runs; one worker (or one job) runs them on this thread.
///
/// Scoped threads, not a rayon pool: a rayon thread that waits (here, for an episode's rollout pool) runs its
/// pool's pending tasks meanwhile, so each waiting job would open another. Measured: 8 episodes with 2 workers
/// were all open at once on a rayon pool, 2 on these threads (test
/// `the_runner_holds_no_more_episodes_open_than_its_workers`).
pub fn for_each_index<T: Send>(
    workers: usize,
    n: usize,
    job: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let workers = workers.clamp(1, n.max(1));
    if workers == 1 {
        return (0..n).map(job).collect();
    }
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<T>>> = (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let value = job(i);
                    *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(value);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|slot| {
            slot.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every index ran: a job's panic ends the scope before this")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::for_each_index;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn every_job_runs_once_and_values_come_back_in_index_order() {
        for workers in [0, 1, 2, 5] {
            let ran = AtomicUsize::new(0);
            let values = for_each_index(workers, 7, |i| {
                ran.fetch_add(1, Ordering::Relaxed);
                i * 10
            });
            assert_eq!(values, vec![0, 10, 20, 30, 40, 50, 60], "workers {workers}");
            assert_eq!(ran.load(Ordering::Relaxed), 7, "workers {workers}");
        }
        assert!(for_each_index(2, 0, |i| i).is_empty());
    }
}
