//! Work split over threads so that the bits do not depend on the thread count: every item is
//! computed by one thread on its own, and anything summed over items is summed by the caller in
//! item order.

use std::ops::Range;

/// Contiguous ranges of `0..count`, one per thread (fewer when there is little work).
pub(crate) fn split(count: usize, threads: usize, min_per_thread: usize) -> Vec<Range<usize>> {
    let threads = threads.min(count / min_per_thread.max(1)).max(1);
    let per = count.div_ceil(threads);
    (0..threads)
        .map(|k| (k * per).min(count)..((k + 1) * per).min(count))
        .collect()
}

/// Contiguous ranges of `0..count` of about equal work, one per thread (fewer when there is
/// little work: at least `min_per_thread` items each), item `i` weighing
/// `prefix[i + 1] − prefix[i]` (`prefix` has `count + 1` ascending entries).
pub(crate) fn split_weighted(
    prefix: &[usize],
    threads: usize,
    min_per_thread: usize,
) -> Vec<Range<usize>> {
    let count = prefix.len().saturating_sub(1);
    let threads = threads.min(count / min_per_thread.max(1)).max(1);
    let (first, total) = (prefix[0], prefix[count]);
    let mut ranges = Vec::with_capacity(threads);
    let mut start = 0;
    for k in 1..threads {
        // The first item boundary at or past k / threads of the work.
        let target = first + (total - first) * k / threads;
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

/// Runs `work` on each part, parts after the first on scoped threads; returns the results in
/// part order.
pub(crate) fn on_parts<P: Send, T: Send>(parts: Vec<P>, work: impl Fn(P) -> T + Sync) -> Vec<T> {
    let mut parts = parts.into_iter();
    let Some(first) = parts.next() else {
        return Vec::new();
    };
    if parts.len() == 0 {
        return vec![work(first)];
    }
    let work = &work;
    std::thread::scope(|s| {
        let others: Vec<_> = parts.map(|p| s.spawn(move || work(p))).collect();
        let mut out = vec![work(first)];
        for o in others {
            out.push(o.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        out
    })
}

/// Runs `work` on each range of items with that range's part of `data` (item `i` owns
/// `data[offsets[i]..offsets[i + 1]]`), ranges after the first on scoped threads; returns the
/// results in range order.
pub(crate) fn on_items<T: Send, W: Send>(
    ranges: &[Range<usize>],
    offsets: &[usize],
    data: &mut [W],
    work: impl Fn(Range<usize>, &mut [W]) -> T + Sync,
) -> Vec<T> {
    let parts = parts_of(ranges, offsets, data);
    on_parts(ranges.iter().cloned().zip(parts).collect(), |(r, p)| {
        work(r, p)
    })
}

/// `len` zeros, written by up to `threads` threads (at least [`ZEROS_PER_THREAD`] each). A
/// solve's large buffers (a bundle adjustment's block Jacobians) are thus zeroed, and their
/// pages first touched, in parallel: `vec![0.0; len]` does both on the allocating thread
/// whenever the allocator hands back reused memory (it must clear it), a serial part of every
/// solve after the first in a process.
pub(crate) fn zeros(len: usize, threads: usize) -> Vec<f64> {
    let ranges = split(len, threads, ZEROS_PER_THREAD);
    if ranges.len() <= 1 {
        return vec![0.0; len];
    }
    let mut v = Vec::with_capacity(len);
    // `split`'s ranges are of one length but the last: chunks of that length are they.
    let parts = v.spare_capacity_mut()[..len]
        .chunks_mut(ranges[0].len())
        .collect();
    on_parts(parts, |part| {
        for x in part {
            x.write(0.0);
        }
    });
    // SAFETY: the chunks cover 0..len, and every element of each was written above.
    unsafe { v.set_len(len) };
    v
}

/// Below this many values per thread, [`zeros`] leaves the zeroing to one thread.
const ZEROS_PER_THREAD: usize = 1 << 16;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeros_are_zeros_on_any_thread_count() {
        for threads in 1..=3 {
            for len in [0, 1, ZEROS_PER_THREAD - 1, 2 * ZEROS_PER_THREAD + 7] {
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
            assert_eq!(ranges.len(), threads);
            assert_eq!(ranges[0].start, 0);
            assert_eq!(ranges[threads - 1].end, 100);
            for w in ranges.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            let total = prefix[100];
            for r in &ranges {
                let work = prefix[r.end] - prefix[r.start];
                // Each range within one item (at most 100) of an equal share.
                assert!(
                    work.abs_diff(total / threads) <= 100,
                    "{threads}: {r:?} {work}"
                );
            }
        }
        // Few items: one range.
        assert_eq!(split_weighted(&prefix[..4], 2, 8), vec![0..3]);
        assert_eq!(split_weighted(&[0], 2, 1), vec![0..0]);
    }
}
