//! Reading and checking camera-calibration corners (`view,x,y,z,u,v`).

use super::{CameraData, Corner};
use crate::io::{DataError, for_each_part, is_usable, open};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// A view's target points may lie this far off their best plane, relative to their extent,
/// and still start from a homography (the refinement uses the exact points either way).
const PLANAR_TOLERANCE: f64 = 0.02;

/// Points closer to a line than this, relative to their extent, are collinear.
const COLLINEAR_TOLERANCE: f64 = 1e-9;

/// Largest view id: view ids are stored exactly as integers in `f64`.
const MAX_VIEW_ID: f64 = 9_007_199_254_740_992.0;

impl CameraData {
    /// The columns of the `camera` kind.
    pub const COLUMNS: [&'static str; 6] = ["view", "x", "y", "z", "u", "v"];

    /// Reads a `camera` file of `shared/bench/FORMAT.md`; errors name the file and line.
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads the `camera` CSV format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let mut rows = Vec::new();
        let convert = |r: [f64; 6], line: usize| {
            let v = r[0];
            if !(v >= 0.0 && v.fract() == 0.0 && v <= MAX_VIEW_ID) {
                return Err(format!("view {v} is not a non-negative integer"));
            }
            Ok((v as u64, [r[1], r[2], r[3]], [r[4], r[5]], Some(line)))
        };
        for_each_part(reader, name, Self::COLUMNS, convert, |part| {
            rows.extend(part)
        })?;
        group(rows.into_iter(), Some(name))
    }
}

/// Groups corners by view id and checks each view.
pub(super) fn group(
    rows: impl Iterator<Item = (u64, [f64; 3], [f64; 2], Option<usize>)>,
    file: Option<&str>,
) -> Result<CameraData, DataError> {
    group_named(rows, file, &|id| format!("view {id}"))
}

/// [`group`], the errors naming view `id` as `name(id)` (a rig's "instant 3 of camera 1").
pub(crate) fn group_named(
    rows: impl Iterator<Item = (u64, [f64; 3], [f64; 2], Option<usize>)>,
    file: Option<&str>,
    name: &dyn Fn(u64) -> String,
) -> Result<CameraData, DataError> {
    let at = |line: Option<usize>, msg: String| {
        let mut e = DataError::new(msg);
        e.file = file.map(str::to_string);
        e.line = line;
        e
    };
    let mut raw = Vec::new();
    let mut first_line: BTreeMap<u64, (usize, Option<usize>)> = BTreeMap::new();
    for (i, (view, t_p, uv, line)) in rows.enumerate() {
        if !t_p.iter().chain(&uv).all(|v| is_usable(*v)) {
            return Err(at(line, format!("row {i}: a value is not a usable number")));
        }
        first_line.entry(view).or_insert((i, line));
        raw.push((view, t_p, uv));
    }
    if raw.is_empty() {
        return Err(at(None, "no corners".into()));
    }
    let view_ids: Vec<u64> = first_line.keys().copied().collect();
    let index: BTreeMap<u64, usize> = view_ids.iter().enumerate().map(|(i, &v)| (v, i)).collect();
    let mut view_corners = vec![Vec::new(); view_ids.len()];
    let corners: Vec<Corner> = raw
        .iter()
        .enumerate()
        .map(|(i, &(view, t_p, uv))| {
            let v = index[&view];
            view_corners[v].push(i);
            Corner { view: v, t_p, uv }
        })
        .collect();
    for (v, idx) in view_corners.iter().enumerate() {
        let id = view_ids[v];
        let (row, line) = first_line[&id];
        let where_ = |msg: String| match line {
            Some(_) => at(line, msg),
            None => at(None, format!("row {row}: {msg}")),
        };
        if idx.len() < 4 {
            return Err(where_(format!(
                "{} has {} point(s): a view needs at least 4 (its homography has 8 \
                 unknowns)",
                name(id),
                idx.len()
            )));
        }
        let pts: Vec<[f64; 3]> = idx.iter().map(|&i| corners[i].t_p).collect();
        match plane_frame(&pts) {
            Ok(_) => {}
            Err(PlaneIssue::Collinear) => {
                return Err(where_(format!(
                    "{}: the target points are collinear (or coincide): they do not \
                     determine the view's pose",
                    name(id)
                )));
            }
            // A non-planar view starts from its 3 × 4 projection: 11 unknowns.
            Err(PlaneIssue::NotPlanar(_)) if idx.len() >= 6 => {}
            Err(PlaneIssue::NotPlanar(off)) => {
                return Err(where_(format!(
                    "{}: the {} target points are not on one plane ({off:.3e} m off \
                     the best plane) and fewer than the 6 a non-planar view needs",
                    name(id),
                    idx.len()
                )));
            }
        }
    }
    Ok(CameraData {
        corners,
        view_ids,
        view_corners,
    })
}

/// Why points do not make a planar target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum PlaneIssue {
    /// On a line (or one point).
    Collinear,
    /// The largest distance from the best plane, metres.
    NotPlanar(f64),
}

/// The frame `tTp` of the best plane through target points (origin at their centroid, z along
/// the normal) and the largest distance of a point from it.
pub(super) fn plane_frame(points: &[[f64; 3]]) -> Result<(Isometry3<f64>, f64), PlaneIssue> {
    let n = points.len() as f64;
    let c = points
        .iter()
        .fold(Vector3::zeros(), |s, p| s + Vector3::from(*p) / n);
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = Vector3::from(*p) - c;
        cov += d * d.transpose() / n;
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let extent = eig.eigenvalues[order[2]].max(0.0).sqrt();
    let width = eig.eigenvalues[order[1]].max(0.0).sqrt();
    if !(extent > 0.0) || !(width > COLLINEAR_TOLERANCE * extent) {
        return Err(PlaneIssue::Collinear);
    }
    let e1: Vector3<f64> = eig.eigenvectors.column(order[2]).into();
    let e2: Vector3<f64> = eig.eigenvectors.column(order[1]).into();
    let e3 = e1.cross(&e2).normalize();
    let e2 = e3.cross(&e1).normalize();
    let e1 = e1.normalize();
    let off = points
        .iter()
        .map(|p| (Vector3::from(*p) - c).dot(&e3).abs())
        .fold(0.0, f64::max);
    if off > PLANAR_TOLERANCE * extent {
        return Err(PlaneIssue::NotPlanar(off));
    }
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[e1, e2, e3]));
    let frame = Isometry3::from_parts(
        Translation3::from(c),
        UnitQuaternion::from_rotation_matrix(&r),
    );
    Ok((frame, off))
}
