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
