//! Reading and writing g2o files: `VERTEX_SE2 id x y θ`, `EDGE_SE2 a b x y θ` + the upper
//! triangle of the 3 × 3 information; `VERTEX_SE3:QUAT id x y z qx qy qz qw`, `EDGE_SE3:QUAT a
//! b x y z qx qy qz qw` + the upper triangle of the 6 × 6 information (translation first);
//! `FIX id …`, the vertices g2o holds.

use super::{Edge, PoseGraph, Vertex};
use crate::io::{DataError, open};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;

impl PoseGraph {
    /// Reads a g2o file (2-D or 3-D, not both) with its `FIX` lines; other records
    /// (`VERTEX_XY`, …) are refused by name, errors name the file and line.
    pub fn from_g2o(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads the g2o format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let at = |line: usize, msg: String| {
            let mut e = DataError::new(msg);
            e.file = Some(name.to_string());
            e.line = Some(line);
            e
        };
        let mut vertices: Vec<(u64, Vertex)> = Vec::new();
        let mut raw_edges: Vec<(u64, u64, Vertex, Vec<f64>, usize)> = Vec::new();
        let mut three: Option<bool> = None;
        let mut fix_ids: Vec<(u64, usize)> = Vec::new();
        for (n, line) in BufReader::new(reader).lines().enumerate() {
            let line_no = n + 1;
            let line = line.map_err(|e| at(line_no, format!("cannot read: {e}")))?;
            let mut words = line.split_whitespace();
            let Some(tag) = words.next() else { continue };
            if tag.starts_with('#') {
                continue;
            }
            let numbers: Vec<f64> = words
                .map(|w| w.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| at(line_no, format!("{tag}: a value is not a number")))?;
            if numbers.iter().any(|v| !v.is_finite()) {
                return Err(at(line_no, format!("{tag}: a value is not finite")));
            }
            if tag == "FIX" {
                if numbers.is_empty() {
                    return Err(at(line_no, "FIX names no vertex".into()));
                }
                for &v in &numbers {
                    if !(v >= 0.0 && v.fract() == 0.0 && v < 9.0e15) {
                        return Err(at(
                            line_no,
                            format!("FIX: id {v} is not a non-negative integer"),
                        ));
                    }
                    fix_ids.push((v as u64, line_no));
                }
                continue;
            }
            let (is3, want) = match tag {
                "VERTEX_SE2" => (false, 4),
                "EDGE_SE2" => (false, 11),
                "VERTEX_SE3:QUAT" => (true, 8),
                "EDGE_SE3:QUAT" => (true, 30),
                _ => {
                    return Err(at(
                        line_no,
                        format!(
                            "{tag}: not a pose-graph record (VERTEX_SE2, EDGE_SE2, \
                             VERTEX_SE3:QUAT, EDGE_SE3:QUAT, FIX)"
                        ),
                    ));
                }
            };
            if *three.get_or_insert(is3) != is3 {
                return Err(at(
                    line_no,
                    format!("{tag}: 2-D and 3-D records in one file"),
                ));
            }
            if numbers.len() != want {
                return Err(at(
                    line_no,
                    format!("{tag} has {} values, expected {want}", numbers.len()),
                ));
            }
            let id = |v: f64| -> Result<u64, DataError> {
                (v >= 0.0 && v.fract() == 0.0 && v < 9.0e15)
                    .then_some(v as u64)
                    .ok_or_else(|| {
                        at(
                            line_no,
                            format!("{tag}: id {v} is not a non-negative integer"),
                        )
                    })
            };
            let pose = |v: &[f64]| -> Result<Vertex, DataError> {
                if is3 {
                    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
                    let norm = q.norm();
                    if !((norm - 1.0).abs() <= 1e-3) {
                        return Err(at(
                            line_no,
                            format!("{tag}: quaternion norm {norm} is not 1"),
                        ));
                    }
                    Ok(Vertex::Se3(Isometry3::from_parts(
                        Translation3::new(v[0], v[1], v[2]),
                        UnitQuaternion::from_quaternion(q),
                    )))
                } else {
                    Ok(Vertex::Se2([v[0], v[1], v[2]]))
                }
            };
            if tag.starts_with("VERTEX") {
                vertices.push((id(numbers[0])?, pose(&numbers[1..])?));
            } else {
                let k = if is3 { 7 } else { 3 };
                let m = pose(&numbers[2..2 + k])?;
                raw_edges.push((
                    id(numbers[0])?,
                    id(numbers[1])?,
                    m,
                    numbers[2 + k..].to_vec(),
                    line_no,
                ));
            }
        }
        if vertices.is_empty() {
            let mut e = DataError::new("no vertices");
            e.file = Some(name.to_string());
            return Err(e);
        }
        let mut index = HashMap::with_capacity(vertices.len());
        for (i, (id, _)) in vertices.iter().enumerate() {
            if index.insert(*id, i).is_some() {
                let mut e = DataError::new(format!("vertex {id} is defined twice"));
                e.file = Some(name.to_string());
                return Err(e);
            }
        }
        let dim = if three == Some(true) { 6 } else { 3 };
        let mut edges = Vec::with_capacity(raw_edges.len());
        for (a, b, m, upper, line) in raw_edges {
            let (Some(&from), Some(&to)) = (index.get(&a), index.get(&b)) else {
                return Err(at(
                    line,
                    format!("the edge {a} → {b} names a vertex the file lacks"),
                ));
            };
            if from == to {
                return Err(at(
                    line,
                    format!("the edge {a} → {a} joins a vertex to itself"),
                ));
            }
            // The upper triangle, row by row, into the full symmetric matrix.
            let mut info = vec![0.0; dim * dim];
            let mut k = 0;
            for i in 0..dim {
                for j in i..dim {
                    info[i * dim + j] = upper[k];
                    info[j * dim + i] = upper[k];
                    k += 1;
                }
            }
            edges.push(Edge {
                from,
                to,
                measured: m,
                information: info,
                line: Some(line),
            });
        }
        let mut fixed = Vec::with_capacity(fix_ids.len());
        for (id, line) in fix_ids {
            let Some(&v) = index.get(&id) else {
                return Err(at(
                    line,
                    format!("FIX names vertex {id}, which the file lacks"),
                ));
            };
            if !fixed.contains(&v) {
                fixed.push(v);
            }
        }
        Ok(PoseGraph {
            ids: vertices.iter().map(|v| v.0).collect(),
            vertices: vertices.into_iter().map(|v| v.1).collect(),
            edges,
            fixed,
            file: Some(name.to_string()),
        })
    }

    /// Writes the graph with `vertices` (e.g. a fit's) in g2o form, the edges as read.
    pub fn write_g2o(&self, path: &Path, vertices: &[Vertex]) -> std::io::Result<()> {
        let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
        for (id, v) in self.ids.iter().zip(vertices) {
            match v {
                Vertex::Se2(p) => {
                    writeln!(out, "VERTEX_SE2 {id} {:?} {:?} {:?}", p[0], p[1], p[2])?
                }
                Vertex::Se3(p) => {
                    let (t, q) = (p.translation.vector, p.rotation.quaternion());
                    writeln!(
                        out,
                        "VERTEX_SE3:QUAT {id} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                        t.x, t.y, t.z, q.i, q.j, q.k, q.w
                    )?;
                }
            }
        }
        for &v in &self.fixed {
            writeln!(out, "FIX {}", self.ids[v])?;
        }
        for e in &self.edges {
            let (a, b) = (self.ids[e.from], self.ids[e.to]);
            let dim = if matches!(e.measured, Vertex::Se3(_)) {
                6
            } else {
                3
            };
            let mut upper = String::new();
            for i in 0..dim {
                for j in i..dim {
                    upper += &format!(" {:?}", e.information[i * dim + j]);
                }
            }
            match &e.measured {
                Vertex::Se2(p) => writeln!(
                    out,
                    "EDGE_SE2 {a} {b} {:?} {:?} {:?}{upper}",
                    p[0], p[1], p[2]
                )?,
                Vertex::Se3(p) => {
                    let (t, q) = (p.translation.vector, p.rotation.quaternion());
                    writeln!(
                        out,
                        "EDGE_SE3:QUAT {a} {b} {:?} {:?} {:?} {:?} {:?} {:?} {:?}{upper}",
                        t.x, t.y, t.z, q.i, q.j, q.k, q.w
                    )?;
                }
            }
        }
        out.flush()
    }
}
