//! `x ⊟ y` inverts `x ⊞ δ` on every manifold (to rounding for steps up to 0.3), and is exact
//! to first order at δ = 0 for dual numbers (its Jacobian there is the identity): priors on
//! blocks can be written once, generically.

use nlls::problems::geometry::{Se3, Se3Update, pose_to_params};
use nlls::problems::synth::Rng;
use nlls::solvers::num_dual::DualSVec64;
use nlls::solvers::{Manifold, UnitQuaternion};
use nlls::{Euclidean, Repeat, Subset};
use proptest::prelude::*;

/// minus(retract(x, δ), x) = δ, and ∂ minus(plus(x, δ), x)/∂δ = I at δ = 0.
fn check<M: Manifold>(m: &M, x: &[f64], delta: &[f64], what: &str) -> Result<(), TestCaseError> {
    let n = m.tangent_size();
    let mut y = vec![0.0; m.ambient_size()];
    m.retract(x, delta, &mut y);
    let mut back = vec![0.0; n];
    m.minus(&y, x, &mut back);
    for (a, b) in back.iter().zip(delta) {
        prop_assert!((a - b).abs() < 1e-10, "{}: {:?} vs {:?}", what, back, delta);
    }
    // Duals of width 12 cover every manifold here (n ≤ 12).
    let seeds: Vec<DualSVec64<12>> = (0..n)
        .map(|k| DualSVec64::from_re(0.0).derivative(k))
        .collect();
    let mut yd = vec![DualSVec64::<12>::from_re(0.0); m.ambient_size()];
    m.plus(x, &seeds, &mut yd);
    let mut d = vec![DualSVec64::<12>::from_re(0.0); n];
    m.minus(&yd, x, &mut d);
    for (i, di) in d.iter().enumerate() {
        let row = di.eps.unwrap_generic(nalgebra::Const::<12>, nalgebra::U1);
        for k in 0..n {
            let expected = if i == k { 1.0 } else { 0.0 };
            prop_assert!(
                (row[k] - expected).abs() < 1e-12,
                "{}: ∂δ{}/∂δ{} = {}",
                what,
                i,
                k,
                row[k]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn minus_inverts_plus_on_every_manifold(seed in 0u64..100_000, scale in 0.0f64..0.3) {
        let mut rng = Rng::new(seed);
        let mut step = |n: usize| (0..n).map(|_| scale * rng.uniform(-1.0, 1.0)).collect::<Vec<f64>>();
        let pose = pose_to_params(&Rng::new(seed + 1).pose());
        for update in [Se3Update::Lecture, Se3Update::Exponential] {
            check(&Se3::new(update), &pose, &step(6), "Se3")?;
        }
        let mut r = Rng::new(seed + 2);
        let normal = r.axis();
        check(&nlls::problems::geometry::UnitSphere, &[normal.x, normal.y, normal.z], &step(2), "UnitSphere")?;
        let q = r.rotation();
        check(&UnitQuaternion, &[q.w, q.i, q.j, q.k], &step(3), "UnitQuaternion")?;
        check(&Euclidean::new(3), &[1.0, -2.0, 3.0], &step(3), "Euclidean")?;
        check(&Subset::new(Se3::default(), &[0, 4]).unwrap(), &pose, &step(4), "Subset<Se3>")?;
        let two: Vec<f64> = pose.iter().chain(&pose).copied().collect();
        check(&Repeat::new(Se3::default(), 2), &two, &step(12), "Repeat<Se3>")?;
        let mixed: Vec<f64> = [0.5, 0.25].iter().chain(&pose).copied().collect();
        check(&(Euclidean::new(2), Se3::default()), &mixed, &step(8), "(Euclidean, Se3)")?;
    }
}
