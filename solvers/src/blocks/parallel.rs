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

/// Runs `work` on each range of items with that range's part of `data` (item `i` owns
/// `data[offsets[i]..offsets[i + 1]]`), ranges after the first on scoped threads; returns the
/// results in range order.
pub(crate) fn on_items<T: Send, W: Send>(
    ranges: &[Range<usize>],
    offsets: &[usize],
    data: &mut [W],
    work: impl Fn(Range<usize>, &mut [W]) -> T + Sync,
) -> Vec<T> {
    let base = offsets.first().copied().unwrap_or(0);
    let mut rest = data;
    let mut at = base;
    let mut parts = Vec::with_capacity(ranges.len());
    for r in ranges {
        let end = offsets[r.end];
        let (part, tail) = std::mem::take(&mut rest).split_at_mut(end - at);
        rest = tail;
        at = end;
        parts.push((r.clone(), part));
    }
    if parts.len() == 1 {
        let (r, part) = parts.pop().expect("one range");
        return vec![work(r, part)];
    }
    let work = &work;
    std::thread::scope(|s| {
        let mut parts = parts.into_iter();
        let (r0, p0) = parts.next().expect("a range");
        let others: Vec<_> = parts.map(|(r, p)| s.spawn(move || work(r, p))).collect();
        let mut out = vec![work(r0, p0)];
        for o in others {
            out.push(o.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        out
    })
}
