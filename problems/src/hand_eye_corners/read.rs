//! Reading the arm poses of a hand-eye fit from corners (`instant,tx,ty,tz,qw,qx,qy,qz`) and
//! matching them to the corners' instants.

use super::HandEyeCorners;
use crate::camera::CameraData;
use crate::hand_eye_poses::Setup;
use crate::io::{DataError, for_each_part, open};
use crate::rig::RigData;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::path::Path;

/// Largest instant id: ids are stored exactly as integers in `f64`.
const MAX_INSTANT_ID: f64 = 9_007_199_254_740_992.0;

impl HandEyeCorners {
    /// The columns of the arm-poses file.
    pub const POSE_COLUMNS: [&'static str; 8] =
        ["instant", "tx", "ty", "tz", "qw", "qx", "qy", "qz"];

    /// Reads the corners (`view,x,y,z,u,v`, the views being instants: a camera calibration's
    /// file; or a rig's, `instant,camera,x,y,z,u,v`) and the arm poses
    /// (`instant,tx,ty,tz,qw,qx,qy,qz`, `armTh`); errors name the file and line.
    pub fn from_csv(corners: &Path, arm_poses: &Path, setup: Setup) -> Result<Self, DataError> {
        let data = if header(corners)?.starts_with("instant") {
            RigData::from_csv(corners)?
        } else {
            one_camera(&CameraData::from_csv(corners)?)?
        };
        let (file, name) = open(arm_poses)?;
        let mut rows = Vec::new();
        let convert = |r: [f64; 8], line: usize| {
            let i = r[0];
            if !(i >= 0.0 && i.fract() == 0.0 && i <= MAX_INSTANT_ID) {
                return Err(format!("instant {i} is not a non-negative integer"));
            }
            let q = Quaternion::new(r[4], r[5], r[6], r[7]);
            let norm = q.norm();
            if !((norm - 1.0).abs() <= 1e-3) {
                return Err(format!("armTh quaternion norm {norm} is not 1"));
            }
            let pose = Isometry3::from_parts(
                Translation3::new(r[1], r[2], r[3]),
                UnitQuaternion::from_quaternion(q),
            );
            Ok((i as u64, pose, Some(line)))
        };
        for_each_part(file, &name, Self::POSE_COLUMNS, convert, |part| {
            rows.extend(part)
        })?;
        matched(
            setup,
            data,
            rows.into_iter(),
            Some((&name, &corners.display().to_string())),
        )
    }
}

/// The first line of `path`, trimmed.
fn header(path: &Path) -> Result<String, DataError> {
    use std::io::BufRead;
    let (file, name) = open(path)?;
    let mut line = String::new();
    std::io::BufReader::new(file)
        .read_line(&mut line)
        .map_err(|e| {
            let mut d = DataError::new(format!("cannot read: {e}"));
            d.file = Some(name.clone());
            d
        })?;
    Ok(line.trim().to_string())
}

/// One camera's corners as a rig of one (camera 0; its views are the instants).
pub(super) fn one_camera(corners: &CameraData) -> Result<RigData, DataError> {
    let rows: Vec<(u64, usize, [f64; 3], [f64; 2])> = corners
        .corners()
        .iter()
        .map(|c| (corners.view_ids()[c.view], 0, c.t_p, c.uv))
        .collect();
    RigData::try_new(&rows)
}

/// The arm poses matched to the corners' views by instant id. `files`: the poses file's and
/// the corners file's names, for the errors.
pub(super) fn matched(
    setup: Setup,
    rig: RigData,
    arm: impl Iterator<Item = (u64, Isometry3<f64>, Option<usize>)>,
    files: Option<(&str, &str)>,
) -> Result<HandEyeCorners, DataError> {
    let at = |line: Option<usize>, msg: String| {
        let mut e = DataError::new(msg);
        e.file = files.map(|f| f.0.to_string());
        e.line = line;
        e
    };
    let mut by_id: BTreeMap<u64, (Isometry3<f64>, Option<usize>)> = BTreeMap::new();
    for (n, (id, pose, line)) in arm.enumerate() {
        if !pose.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(at(line, format!("arm pose {n}: a value is not finite")));
        }
        if let Some((_, first)) = by_id.insert(id, (pose, line)) {
            return Err(at(
                line,
                format!(
                    "instant {id} has a second arm pose (the first{})",
                    first.map_or(String::new(), |l| format!(" at line {l}"))
                ),
            ));
        }
    }
    let ids = rig.instant_ids();
    for (&id, &(_, line)) in &by_id {
        if ids.binary_search(&id).is_err() {
            return Err(at(
                line,
                format!(
                    "instant {id} has an arm pose but no corners in {}",
                    files.map_or("the corners", |f| f.1)
                ),
            ));
        }
    }
    let mut poses = Vec::with_capacity(ids.len());
    for &id in ids {
        match by_id.get(&id) {
            Some(&(p, _)) => poses.push(p),
            None => {
                return Err(at(
                    None,
                    format!("instant {id} has corners but no arm pose in this file"),
                ));
            }
        }
    }
    Ok(HandEyeCorners {
        setup,
        rig,
        arm: poses,
    })
}
