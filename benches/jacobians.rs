//! Jacobian evaluation, analytic vs dual numbers vs central differences, on a NIST model and on
//! the 6-parameter pose block of point registration; GN vs LM on a NIST problem.
//!
//! `cargo bench --bench jacobians`

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, Vector3};
use nlls::nist::{Dataset, NistProblem};
use nlls::problems::geometry::{Se3Update, pose_to_params};
use nlls::problems::registration::Registration;
use nlls::solvers::Linearizer;
use nlls::{GaussNewton, JacobianSource, LevenbergMarquardt, Problem, Solver};
use std::hint::black_box;
use std::path::PathBuf;

/// One pass over every block, the `Linearizer` built outside (evaluation only).
fn all_blocks(
    lin: &mut Linearizer<'_>,
    blocks: usize,
    x: &[f64],
    r: &mut [f64],
    j: &mut [f64],
) -> f64 {
    lin.prepare(x);
    let mut s = 0.0;
    for i in 0..blocks {
        lin.linearize(x, i, r, j).unwrap();
        s += j[0];
    }
    s
}

fn bench(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/nist");
    let misra = Dataset::from_file(&dir.join("Misra1a.dat")).unwrap();
    let p = NistProblem::from_dataset(&misra).unwrap();
    let (mut r, mut j) = ([0.0; 3], [0.0; 18]);
    for source in [
        JacobianSource::Analytic,
        JacobianSource::AutoDiff,
        JacobianSource::Numeric,
    ] {
        let mut lin = Linearizer::new(&p, source).unwrap();
        c.bench_function(&format!("jacobian/Misra1a/{}", source.name()), |b| {
            b.iter(|| {
                all_blocks(
                    &mut lin,
                    p.num_blocks(),
                    black_box(&misra.certified),
                    &mut r[..1],
                    &mut j[..2],
                )
            })
        });
    }

    let truth = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.2, 0.4, -0.1));
    let bp: Vec<[f64; 3]> = (0..1000)
        .map(|i| {
            let t = i as f64;
            [t.sin(), (1.3 * t).cos(), (0.7 * t).sin()]
        })
        .collect();
    let ap = bp
        .iter()
        .map(|p| {
            let q = truth * Point3::from(*p);
            [q.x, q.y, q.z]
        })
        .collect();
    let reg = Registration::new(ap, bp).unwrap();
    let rp = reg.problem(Se3Update::Lecture);
    let x = pose_to_params(&truth);
    for source in [
        JacobianSource::Analytic,
        JacobianSource::AutoDiff,
        JacobianSource::Numeric,
    ] {
        let mut lin = Linearizer::new(&rp, source).unwrap();
        c.bench_function(
            &format!("jacobian/pose-block-x1000/{}", source.name()),
            |b| b.iter(|| all_blocks(&mut lin, rp.num_blocks(), black_box(&x), &mut r, &mut j)),
        );
    }

    let mgh09 = Dataset::from_file(&dir.join("MGH09.dat")).unwrap();
    let p = NistProblem::from_dataset(&mgh09).unwrap();
    let o = nlls::nist::suite_options();
    c.bench_function("solve/MGH09-start2/gauss-newton", |b| {
        b.iter(|| {
            GaussNewton::new(o.clone())
                .solve(&p, black_box(&mgh09.starts[1]))
                .unwrap()
        })
    });
    c.bench_function("solve/MGH09-start2/levenberg-marquardt", |b| {
        b.iter(|| {
            LevenbergMarquardt::new(o.clone())
                .solve(&p, black_box(&mgh09.starts[1]))
                .unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
