//! Seeded pose graphs for tests and figures: a robot driving loops on a circle of radius 5 m
//! (3-D: climbing 0.5 m per loop), an odometry edge between consecutive poses and a loop
//! closure from every 5th pose to the pose one loop earlier; each edge measured with
//! Gaussian noise (translation σ_t in m, rotation σ_r in rad, applied on the right) and
//! weighted by the matching diagonal information. The start poses compose the noisy odometry
//! from the first (as real files start).

use super::{Edge, PoseGraph, Vertex};
use crate::synth::Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Poses per loop.
const PER_LOOP: usize = 40;

impl PoseGraph {
    /// `n` 3-D poses; returns the graph and the true poses.
    pub fn synthetic_3d(
        n: usize,
        sigma_t: f64,
        sigma_r: f64,
        seed: u64,
    ) -> (Self, Vec<Isometry3<f64>>) {
        let mut rng = Rng::new(seed);
        let truth: Vec<Isometry3<f64>> = (0..n)
            .map(|i| {
                let a = i as f64 / PER_LOOP as f64 * std::f64::consts::TAU;
                Isometry3::from_parts(
                    Translation3::new(
                        5.0 * a.cos(),
                        5.0 * a.sin(),
                        0.5 * a / std::f64::consts::TAU,
                    ),
                    UnitQuaternion::from_euler_angles(
                        0.05 * a.sin(),
                        0.03,
                        a + std::f64::consts::FRAC_PI_2,
                    ),
                )
            })
            .collect();
        let info = {
            let mut m = vec![0.0; 36];
            for i in 0..3 {
                m[i * 7] = 1.0 / (sigma_t * sigma_t);
                m[(i + 3) * 7] = 1.0 / (sigma_r * sigma_r);
            }
            m
        };
        let mut measure = |a: usize, b: usize| {
            let d = truth[a].inverse() * truth[b];
            let noise = Isometry3::from_parts(
                Translation3::from(Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * sigma_t),
                UnitQuaternion::from_scaled_axis(
                    Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * sigma_r,
                ),
            );
            d * noise
        };
        let mut edges = Vec::new();
        for i in 1..n {
            edges.push((i - 1, i, measure(i - 1, i)));
            if i >= PER_LOOP && i % 5 == 0 {
                edges.push((i - PER_LOOP, i, measure(i - PER_LOOP, i)));
            }
        }
        // The start: the odometry composed from the first pose.
        let mut start = vec![truth[0]; n];
        for &(a, b, m) in &edges {
            if b == a + 1 {
                start[b] = start[a] * m;
            }
        }
        let graph = PoseGraph::new(
            start
                .iter()
                .enumerate()
                .map(|(i, p)| (i as u64, Vertex::Se3(*p)))
                .collect(),
            edges
                .into_iter()
                .map(|(a, b, m)| Edge {
                    from: a,
                    to: b,
                    measured: Vertex::Se3(m),
                    information: info.clone(),
                    line: None,
                })
                .collect(),
        )
        .expect("a synthetic graph is well formed");
        (graph, truth)
    }

    /// `n` 2-D poses (`[x, y, θ]`); returns the graph and the true poses.
    pub fn synthetic_2d(n: usize, sigma_t: f64, sigma_r: f64, seed: u64) -> (Self, Vec<[f64; 3]>) {
        let mut rng = Rng::new(seed);
        let truth: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let a = i as f64 / PER_LOOP as f64 * std::f64::consts::TAU;
                [
                    5.0 * a.cos(),
                    5.0 * a.sin(),
                    a + std::f64::consts::FRAC_PI_2,
                ]
            })
            .collect();
        let relative = |a: [f64; 3], b: [f64; 3]| {
            let (c, s) = (a[2].cos(), a[2].sin());
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            [c * dx + s * dy, c * dy - s * dx, b[2] - a[2]]
        };
        let compose = |a: [f64; 3], d: [f64; 3]| {
            let (c, s) = (a[2].cos(), a[2].sin());
            [
                a[0] + c * d[0] - s * d[1],
                a[1] + s * d[0] + c * d[1],
                a[2] + d[2],
            ]
        };
        let info = vec![
            1.0 / (sigma_t * sigma_t),
            0.0,
            0.0,
            0.0,
            1.0 / (sigma_t * sigma_t),
            0.0,
            0.0,
            0.0,
            1.0 / (sigma_r * sigma_r),
        ];
        let mut measure = |a: usize, b: usize| {
            let d = relative(truth[a], truth[b]);
            [
                d[0] + sigma_t * rng.gauss(),
                d[1] + sigma_t * rng.gauss(),
                d[2] + sigma_r * rng.gauss(),
            ]
        };
        let mut edges = Vec::new();
        for i in 1..n {
            edges.push((i - 1, i, measure(i - 1, i)));
            if i >= PER_LOOP && i % 5 == 0 {
                edges.push((i - PER_LOOP, i, measure(i - PER_LOOP, i)));
            }
        }
        let mut start = vec![truth[0]; n];
        for &(a, b, m) in &edges {
            if b == a + 1 {
                start[b] = compose(start[a], m);
            }
        }
        let graph = PoseGraph::new(
            start
                .iter()
                .enumerate()
                .map(|(i, p)| (i as u64, Vertex::Se2(*p)))
                .collect(),
            edges
                .into_iter()
                .map(|(a, b, m)| Edge {
                    from: a,
                    to: b,
                    measured: Vertex::Se2(m),
                    information: info.clone(),
                    line: None,
                })
                .collect(),
        )
        .expect("a synthetic graph is well formed");
        (graph, truth)
    }
}
