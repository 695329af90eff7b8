//! Work split over threads so that the bits do not depend on the thread count: every item is
//! computed by one thread on its own, and anything summed over items is summed by the caller in
//! item order.

use std::ops::Range;
use std::sync::Mutex;

/// Contiguous ranges of `0..count` for `threads` threads to share ([`on_parts`]): one range on
/// one thread, else up to [`PARTS_PER_THREAD`] per thread of at least `min_per_part` items
/// each (fewer when there is little work).
pub(crate) fn split(count: usize, threads: usize, min_per_part: usize) -> Vec<Range<usize>> {
    let parts = part_count(count, threads, min_per_part);
    let per = count.div_ceil(parts);
    (0..parts)
        .map(|k| (k * per).min(count)..((k + 1) * per).min(count))
        .collect()
}

/// Parts per thread where there are several threads. Threads take the parts in turn as they
/// finish the last: a thread slowed by the rest of the machine (a shared host, another
/// process) then leaves its share to the others, where one part per thread made every pass
/// wait for the slowest.
pub(crate) const PARTS_PER_THREAD: usize = 8;

/// How many parts [`split`] and [`split_weighted`] make of `count` items.
fn part_count(count: usize, threads: usize, min_per_part: usize) -> usize {
    let wanted = if threads <= 1 {
        1
    } else {
        threads * PARTS_PER_THREAD
    };
    wanted.min(count / min_per_part.max(1)).max(1)
}

/// Contiguous ranges of `0..count` of about equal work, as many as [`split`] makes (at least
/// `min_per_part` items each), item `i` weighing `prefix[i + 1] − prefix[i]` (`prefix` has
/// `count + 1` ascending entries).
pub(crate) fn split_weighted(
    prefix: &[usize],
    threads: usize,
    min_per_part: usize,
) -> Vec<Range<usize>> {
    let count = prefix.len().saturating_sub(1);
    weighted_parts(prefix, part_count(count, threads, min_per_part))
}

/// Contiguous ranges of `0..count` of about equal work as in [`split_weighted`], `parts` of
/// them (a count that does not depend on the threads).
pub(crate) fn weighted_parts(prefix: &[usize], parts: usize) -> Vec<Range<usize>> {
    let count = prefix.len().saturating_sub(1);
    let parts = parts.max(1);
    let (first, total) = (prefix[0], prefix[count]);
    let mut ranges = Vec::with_capacity(parts);
    let mut start = 0;
    for k in 1..parts {
        // The first item boundary at or past k / parts of the work.
        let target = first + (total - first) * k / parts;
        let end = prefix.partition_point(|&p| p < target).clamp(start, count);
        ranges.push(start..end);
        start = end;
    }
    ranges.push(start..count);
    ranges
}

/// `data` cut at the ends of `ranges` (item `i` owns `data[offsets[i]..offsets[i + 1]]`): one
/// part per range, in order.
pub(crate) fn parts_of<'a, W>(
    ranges: &[Range<usize>],
    offsets: &[usize],
    data: &'a mut [W],
) -> Vec<&'a mut [W]> {
    let mut rest = data;
    let mut at = offsets.first().copied().unwrap_or(0);
    let mut parts = Vec::with_capacity(ranges.len());
    for r in ranges {
        let end = offsets[r.end];
        let (part, tail) = std::mem::take(&mut rest).split_at_mut(end - at);
        rest = tail;
        at = end;
        parts.push(part);
    }
    parts
}

/// Runs `work` on each part on up to `threads` threads (the caller's and scoped ones), each
/// taking the next part not yet taken; returns the results in part order, so that what is
/// made of them does not depend on which thread ran which part.
pub(crate) fn on_parts<P: Send, T: Send>(
    parts: Vec<P>,
    threads: usize,
    work: impl Fn(P) -> T + Sync,
) -> Vec<T> {
    let count = parts.len();
    let threads = threads.min(count);
    if threads <= 1 {
        return parts.into_iter().map(work).collect();
    }
    // The parts in order behind one lock (taken once per part, a few dozen per pass).
    let queue = Mutex::new(parts.into_iter().enumerate());
    let run = || {
        let mut done = Vec::new();
        loop {
            let next = queue.lock().unwrap_or_else(|e| e.into_inner()).next();
            let Some((k, part)) = next else { break };
            done.push((k, work(part)));
        }
        done
    };
    let mut results: Vec<Option<T>> = (0..count).map(|_| None).collect();
    std::thread::scope(|s| {
        let others: Vec<_> = (1..threads).map(|_| s.spawn(run)).collect();
        let mut place = |done: Vec<(usize, T)>| {
            for (k, out) in done {
                results[k] = Some(out);
            }
        };
        place(run());
        for o in others {
            place(o.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
    });
    results
        .into_iter()
        .map(|r| r.expect("every part was run"))
        .collect()
}

/// Runs `work` on each range of items with that range's part of `data` (item `i` owns
/// `data[offsets[i]..offsets[i + 1]]`) on up to `threads` threads ([`on_parts`]); returns the
/// results in range order.
pub(crate) fn on_items<T: Send, W: Send>(
    ranges: &[Range<usize>],
    offsets: &[usize],
    data: &mut [W],
    threads: usize,
    work: impl Fn(Range<usize>, &mut [W]) -> T + Sync,
) -> Vec<T> {
    let parts = parts_of(ranges, offsets, data);
    on_parts(
        ranges.iter().cloned().zip(parts).collect(),
        threads,
        |(r, p)| work(r, p),
    )
}

/// `len` zeros, written by up to `threads` threads (in parts of at least [`ZEROS_PER_PART`]). A
/// solve's large buffers (a bundle adjustment's block Jacobians) are thus zeroed, and their
/// pages first touched, in parallel: `vec![0.0; len]` does both on the allocating thread
/// whenever the allocator hands back reused memory (it must clear it), a serial part of every
/// solve after the first in a process.
pub(crate) fn zeros(len: usize, threads: usize) -> Vec<f64> {
    let ranges = split(len, threads, ZEROS_PER_PART);
    if ranges.len() <= 1 {
        return vec![0.0; len];
    }
    let mut v = Vec::with_capacity(len);
    // `split`'s ranges are of one length but the last: chunks of that length are they.
    let parts = v.spare_capacity_mut()[..len]
        .chunks_mut(ranges[0].len())
        .collect();
    on_parts(parts, threads, |part| {
        for x in part {
            x.write(0.0);
        }
    });
    // SAFETY: the chunks cover 0..len, and every element of each was written above.
    unsafe { v.set_len(len) };
    v
}

/// Below this many values a part, [`zeros`] leaves the zeroing to one thread.
const ZEROS_PER_PART: usize = 1 << 16;

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn parts_are_run_once_each_and_returned_in_order_on_any_thread_count() {
        for threads in 1..=4 {
            let ranges = split(1000, threads, 10);
            let runs = AtomicUsize::new(0);
            let out = on_parts(ranges.clone(), threads, |r| {
                runs.fetch_add(1, Ordering::Relaxed);
                r.start
            });
            assert_eq!(runs.into_inner(), ranges.len(), "{threads}");
            let starts: Vec<usize> = ranges.iter().map(|r| r.start).collect();
            assert_eq!(out, starts, "{threads}");
            assert_eq!(ranges.last().map(|r| r.end), Some(1000));
        }
    }

    #[test]
    fn zeros_are_zeros_on_any_thread_count() {
        for threads in 1..=3 {
            for len in [0, 1, ZEROS_PER_PART - 1, 2 * ZEROS_PER_PART + 7] {
                let v = zeros(len, threads);
                assert_eq!(v.len(), len);
                assert!(v.iter().all(|&x| x.to_bits() == 0), "{len} on {threads}");
            }
        }
    }

    #[test]
    fn weighted_ranges_cover_every_item_once_and_balance_the_work() {
        // Items of weights 1, 2, …, 100.
        let prefix: Vec<usize> = (0..=100).map(|i| i * (i + 1) / 2).collect();
        for threads in 1..=5 {
            let ranges = split_weighted(&prefix, threads, 1);
            let parts = if threads == 1 {
                1
            } else {
                threads * PARTS_PER_THREAD
            };
            assert_eq!(ranges.len(), parts);
            assert_eq!(ranges[0].start, 0);
            assert_eq!(ranges[parts - 1].end, 100);
            for w in ranges.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            let total = prefix[100];
            for r in &ranges {
                let work = prefix[r.end] - prefix[r.start];
                // Each range within one item (at most 100) of an equal share.
                assert!(
                    work.abs_diff(total / parts) <= 100,
                    "{threads}: {r:?} {work}"
                );
            }
        }
        // Few items: one range.
        assert_eq!(split_weighted(&prefix[..4], 2, 8), vec![0..3]);
        assert_eq!(split(3, 2, 8), vec![0..3]);
        assert_eq!(split_weighted(&[0], 2, 1), vec![0..0]);
    }
}
