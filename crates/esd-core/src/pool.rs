//! The worker pool: reader → bounded channel → workers → reorder buffer (BTreeMap) → sink, with
//! a fixed number of frames in flight and a stop flag (Ctrl-C) that drains what was started.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crossbeam_channel::{bounded, select};

use crate::cpu_clock::ThreadCpu;

/// One worker per core.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Pool sizes.
#[derive(Debug, Clone, Copy)]
pub struct PoolOptions {
    pub workers: usize,
    /// Frames read but not yet handed to the sink (reader queue + workers + reorder buffer).
    pub in_flight: usize,
}

impl PoolOptions {
    pub fn new(workers: usize) -> PoolOptions {
        let workers = workers.max(1);
        PoolOptions {
            workers,
            in_flight: 8 * workers,
        }
    }
}

/// What the pool measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Items delivered to the sink.
    pub delivered: u64,
    /// The most results that waited in the reorder buffer for an earlier one.
    pub max_reordered: usize,
    /// True when the stop flag ended the read early.
    pub stopped: bool,
    /// Time the reader spent producing items (reading, decoding messages, assembling).
    pub read_ns: u64,
    /// Time the sink spent handling items.
    pub sink_ns: u64,
}

/// Runs `process` on every item of `items` in `options.workers` threads and hands the results to
/// `sink` in the items' order. `make_worker(i)` builds worker `i`'s state in its own thread (its
/// model sessions). The first error of a worker's set-up or of the sink stops the run; `stop`
/// (set by a Ctrl-C handler) ends the reading and drains what is in flight.
pub fn run_pool<I, T, W, R, E>(
    items: I,
    options: PoolOptions,
    make_worker: impl Fn(usize) -> Result<W, E> + Sync,
    process: impl Fn(&mut W, u64, T) -> R + Sync,
    mut sink: impl FnMut(u64, R) -> Result<(), E>,
    stop: &AtomicBool,
) -> Result<PoolStats, E>
where
    I: Iterator<Item = T> + Send,
    T: Send,
    R: Send,
    E: Send,
{
    let (work_tx, work_rx) = bounded::<(u64, T)>(options.workers);
    let (done_tx, done_rx) = bounded::<(u64, R)>(options.in_flight);
    let (err_tx, err_rx) = bounded::<E>(options.workers);
    // One token per frame in flight: the reader takes one per item, the sink gives it back.
    let (token_tx, token_rx) = bounded::<()>(options.in_flight);
    for _ in 0..options.in_flight {
        token_tx
            .send(())
            .expect("the channel holds in_flight tokens");
    }
    let abort = AtomicBool::new(false);
    let mut stats = PoolStats::default();

    let result = std::thread::scope(|s| {
        let reader = {
            let (abort, token_rx) = (&abort, token_rx);
            s.spawn(move || {
                let mut read_ns = 0u64;
                let mut stopped = false;
                let mut items = items;
                for index in 0u64.. {
                    // Wait for room, checking the flags now and then.
                    loop {
                        if stop.load(Ordering::Relaxed) || abort.load(Ordering::Relaxed) {
                            stopped = stop.load(Ordering::Relaxed);
                            return (read_ns, stopped);
                        }
                        if token_rx.recv_timeout(Duration::from_millis(50)).is_ok() {
                            break;
                        }
                    }
                    let t = ThreadCpu::start();
                    let Some(item) = items.next() else { break };
                    read_ns += t.elapsed_ns();
                    if work_tx.send((index, item)).is_err() {
                        break;
                    }
                }
                (read_ns, stopped)
            })
        };
        for w in 0..options.workers {
            let (work_rx, done_tx, err_tx) = (work_rx.clone(), done_tx.clone(), err_tx.clone());
            let (make_worker, process, abort) = (&make_worker, &process, &abort);
            s.spawn(move || {
                let mut state = match make_worker(w) {
                    Ok(state) => state,
                    Err(e) => {
                        abort.store(true, Ordering::Relaxed);
                        let _ = err_tx.send(e);
                        return;
                    }
                };
                for (index, item) in work_rx.iter() {
                    let out = process(&mut state, index, item);
                    if done_tx.send((index, out)).is_err() {
                        return;
                    }
                }
            });
        }
        drop((work_rx, done_tx, err_tx));

        // The ordered sink, here on the calling thread.
        let mut pending: BTreeMap<u64, R> = BTreeMap::new();
        let mut next = 0u64;
        let mut failure: Option<E> = None;
        let mut done_rx = Some(done_rx);
        let mut err_rx = Some(err_rx);
        while let Some(rx) = &done_rx {
            let received = match &err_rx {
                Some(erx) => select! {
                    recv(rx) -> msg => Ok(msg.ok()),
                    recv(erx) -> e => Err(e.ok()),
                },
                None => Ok(rx.recv().ok()),
            };
            match received {
                Ok(Some((index, out))) => {
                    pending.insert(index, out);
                    stats.max_reordered = stats.max_reordered.max(pending.len() - 1);
                }
                Ok(None) => done_rx = None,
                Err(Some(e)) => {
                    failure.get_or_insert(e);
                    abort.store(true, Ordering::Relaxed);
                }
                Err(None) => err_rx = None,
            }
            while failure.is_none() {
                let Some(out) = pending.remove(&next) else {
                    break;
                };
                let t = ThreadCpu::start();
                let handled = sink(next, out);
                stats.sink_ns += t.elapsed_ns();
                next += 1;
                stats.delivered += 1;
                let _ = token_tx.send(());
                if let Err(e) = handled {
                    failure = Some(e);
                    abort.store(true, Ordering::Relaxed);
                }
            }
            if failure.is_some() {
                // Drain so that the workers and the reader (which sees `abort`) can finish.
                pending.clear();
            }
        }
        let (read_ns, stopped) = reader.join().expect("the reader thread does not panic");
        stats.read_ns = read_ns;
        stats.stopped = stopped;
        match failure {
            Some(e) => Err(e),
            None => Ok(()),
        }
    });
    result.map(|()| stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_out_in_order_whatever_the_finishing_order() {
        let stop = AtomicBool::new(false);
        let mut seen = Vec::new();
        let stats = run_pool(
            0..200u64,
            PoolOptions::new(4),
            |_| Ok::<_, String>(()),
            |_, _, x| {
                // Later items finish sooner now and then.
                std::thread::sleep(Duration::from_micros((x * 7919 % 13) * 300));
                x * 2
            },
            |i, r| {
                seen.push((i, r));
                Ok(())
            },
            &stop,
        )
        .unwrap();
        assert_eq!(seen, (0..200).map(|i| (i, i * 2)).collect::<Vec<_>>());
        assert_eq!(stats.delivered, 200);
        assert!(
            stats.max_reordered > 0,
            "nothing arrived out of order: {stats:?}"
        );
        assert!(
            stats.max_reordered < PoolOptions::new(4).in_flight,
            "more than in_flight frames buffered: {stats:?}"
        );
    }

    #[test]
    fn a_failing_worker_set_up_or_sink_stops_the_run_with_its_error() {
        let stop = AtomicBool::new(false);
        let err = run_pool(
            0..100u64,
            PoolOptions::new(2),
            |w| {
                if w == 1 {
                    Err(format!("worker {w}"))
                } else {
                    Ok(())
                }
            },
            |_, _, x| x,
            |_, _| Ok(()),
            &stop,
        )
        .unwrap_err();
        assert_eq!(err, "worker 1");
        let err = run_pool(
            0..1000u64,
            PoolOptions::new(2),
            |_| Ok(()),
            |_, _, x| x,
            |i, _| {
                if i == 10 {
                    Err("sink".to_string())
                } else {
                    Ok(())
                }
            },
            &stop,
        )
        .unwrap_err();
        assert_eq!(err, "sink");
    }

    #[test]
    fn the_stop_flag_ends_reading_and_delivers_what_was_started() {
        let stop = AtomicBool::new(false);
        let mut count = 0;
        let stats = run_pool(
            0..u64::MAX,
            PoolOptions::new(2),
            |_| Ok::<_, String>(()),
            |_, _, x| x,
            |i, _| {
                count += 1;
                if i == 50 {
                    stop.store(true, Ordering::Relaxed);
                }
                Ok(())
            },
            &stop,
        )
        .unwrap();
        assert!(stats.stopped);
        assert_eq!(stats.delivered, count);
        assert!(
            (51..=51 + PoolOptions::new(2).in_flight as u64).contains(&count),
            "{count}"
        );
    }
}
