//! Reading measurement files: `HandEye::from_csv` on a 10⁵-row hand-eye file in the format of
//! `shared/bench/FORMAT.md` (20 MB, 10⁶ numbers with 17 significant digits, as the generator
//! writes them), written once into the system's temporary folder.
//!
//! `cargo bench --bench load`. Criterion reports the time per file; divide by 10⁶ for the time
//! per number.

use criterion::{Criterion, criterion_group, criterion_main};
use nlls::problems::hand_eye::HandEye;
use nlls::problems::synth::{self, Spec};
use std::io::Write;

const ROWS: usize = 100_000;

fn write_file() -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("nlls-bench-load-{}.csv", std::process::id()));
    let data = synth::hand_eye(1, Spec::new(ROWS)).data;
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
    let path = write_file();
    let mut g = c.benchmark_group("load");
    g.sample_size(20);
    g.bench_function("hand_eye_csv/100000", |b| {
        b.iter(|| HandEye::from_csv(&path).unwrap().len())
    });
    g.finish();
    let _ = std::fs::remove_file(&path);
}

criterion_group!(benches, load);
criterion_main!(benches);
