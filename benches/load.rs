//! Reading measurement files: `HandEye::from_csv` on 10⁴- and 10⁵-row hand-eye files in the
//! format of `shared/bench/FORMAT.md` (2 and 20 MB, ten numbers a row with up to 17 significant
//! digits, as the generator writes them), written once into the system's temporary folder.
//!
//! `cargo bench --bench load`. Criterion reports the time per file; divide by ten times the
//! rows for the time per number.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::problems::hand_eye::HandEye;
use nlls::problems::synth::Spec;
use std::io::Write;

fn write_file(rows: usize) -> std::path::PathBuf {
    let path =
        std::env::temp_dir().join(format!("nlls-bench-load-{rows}-{}.csv", std::process::id()));
    let data = HandEye::synthetic(1, Spec::new(rows)).data;
    let mut out = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    writeln!(out, "tx,ty,tz,qw,qx,qy,qz,cx,cy,cz").unwrap();
    for (pose, c) in data.arm_poses().iter().zip(data.camera_points()) {
        let (t, q) = (pose.translation.vector, pose.rotation.quaternion());
        writeln!(
            out,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k, c[0], c[1], c[2]
        )
        .unwrap();
    }
    out.flush().unwrap();
    path
}

fn load(c: &mut Criterion) {
    let mut g = c.benchmark_group("load");
    g.sample_size(20);
    for rows in [10_000, 100_000] {
        let path = write_file(rows);
        g.bench_function(format!("hand_eye_csv/{rows}"), |b| {
            b.iter(|| HandEye::from_csv(&path).unwrap().len())
        });
        let _ = std::fs::remove_file(&path);
    }
    g.finish();
}

criterion_group!(benches, load);
criterion_main!(benches);
