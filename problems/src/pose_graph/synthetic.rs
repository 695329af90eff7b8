//! Seeded pose graphs for tests and figures: a robot driving loops on a circle of radius 5 m
//! (3-D: climbing 0.5 m per loop), an odometry edge between consecutive poses and a loop
//! closure from every 5th pose to the pose one loop earlier; each edge measured with
//! Gaussian noise (translation σ_t in m, rotation σ_r in rad, applied on the right) and
//! weighted by the matching diagonal information. The start poses compose the noisy odometry
//! from the first (as real files start).

use super::{Edge, PoseGraph, Vertex};
use crate::sampling::Rng;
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
        let mut pairs = Vec::new();
        for i in 1..n {
            pairs.push((i - 1, i));
            if i >= PER_LOOP && i % 5 == 0 {
                pairs.push((i - PER_LOOP, i));
            }
        }
        Self::from_2d_truth(&truth, &pairs, sigma_t, sigma_r, &mut rng)
    }

    /// The graph measuring `pairs` of `truth` with noise, starting from the composed odometry
    /// (the edges `i − 1 → i`).
    fn from_2d_truth(
        truth: &[[f64; 3]],
        pairs: &[(usize, usize)],
        sigma_t: f64,
        sigma_r: f64,
        rng: &mut Rng,
    ) -> (Self, Vec<[f64; 3]>) {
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
        let (it, ir) = (1.0 / (sigma_t * sigma_t), 1.0 / (sigma_r * sigma_r));
        let info = vec![it, 0.0, 0.0, 0.0, it, 0.0, 0.0, 0.0, ir];
        let edges: Vec<(usize, usize, [f64; 3])> = pairs
            .iter()
            .map(|&(a, b)| {
                let d = relative(truth[a], truth[b]);
                let m = [
                    d[0] + sigma_t * rng.gauss(),
                    d[1] + sigma_t * rng.gauss(),
                    d[2] + sigma_r * rng.gauss(),
                ];
                (a, b, m)
            })
            .collect();
        let mut start = vec![truth[0]; truth.len()];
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
        (graph, truth.to_vec())
    }

    /// `n` 2-D poses on a Manhattan grid, as Olson's M3500 (3 500 poses, 5 453 edges): a robot
    /// stepping 1 m along the streets of a 21 × 21 m block, turning left or right at random
    /// corners, an odometry edge per step and a loop closure (probability 0.64) whenever it
    /// comes back to a corner an earlier pose stood on. Heading noise `σ_r` per step makes the
    /// composed odometry drift far from the truth, as in the published file. Returns the graph
    /// (starting from the odometry) and the true poses.
    pub fn synthetic_manhattan(
        n: usize,
        sigma_t: f64,
        sigma_r: f64,
        seed: u64,
    ) -> (Self, Vec<[f64; 3]>) {
        const HALF: i64 = 10;
        const CLOSURE: f64 = 0.64;
        let mut rng = Rng::new(seed);
        let (mut x, mut y, mut heading) = (0i64, 0i64, 0i64);
        let mut cells: Vec<(i64, i64, i64)> = Vec::with_capacity(n);
        for i in 0..n {
            if i > 0 {
                // Turn at random, and always before leaving the block.
                let turn = rng.next_f64();
                if turn < 0.15 {
                    heading += 1;
                } else if turn < 0.3 {
                    heading -= 1;
                }
                let step = |h: i64| match h.rem_euclid(4) {
                    0 => (1, 0),
                    1 => (0, 1),
                    2 => (-1, 0),
                    _ => (0, -1),
                };
                for _ in 0..4 {
                    let (dx, dy) = step(heading);
                    if (x + dx).abs() <= HALF && (y + dy).abs() <= HALF {
                        break;
                    }
                    heading += 1;
                }
                let (dx, dy) = step(heading);
                x += dx;
                y += dy;
            }
            cells.push((x, y, heading));
        }
        let truth: Vec<[f64; 3]> = cells
            .iter()
            .map(|&(x, y, h)| [x as f64, y as f64, h as f64 * std::f64::consts::FRAC_PI_2])
            .collect();
        let mut pairs = Vec::new();
        let mut last_at: std::collections::HashMap<(i64, i64), usize> = Default::default();
        for (i, &(x, y, _)) in cells.iter().enumerate() {
            if i > 0 {
                pairs.push((i - 1, i));
            }
            if let Some(&j) = last_at.get(&(x, y))
                && j + 1 < i
                && rng.next_f64() < CLOSURE
            {
                pairs.push((j, i));
            }
            last_at.insert((x, y), i);
        }
        Self::from_2d_truth(&truth, &pairs, sigma_t, sigma_r, &mut rng)
    }
}
