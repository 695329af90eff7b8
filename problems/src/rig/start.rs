//! The rig's start from each camera's own calibration: each camera's pose in the rig from
//! the instants it shares with a camera already placed, and each instant's target pose.

use super::RigData;
use crate::FitError;
use crate::camera::CameraFit;
use crate::geometry::nearest_rotation;
use crate::io::DataError;
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};

/// Fewer shared instants than this leave a camera's pose in the rig resting on few views.
const FEW_SHARED: usize = 3;

/// `error` of camera `k`'s own calibration, saying which camera it is.
pub(super) fn in_camera(k: usize, error: FitError) -> FitError {
    match error {
        FitError::Data(mut e) => {
            e.message = format!("camera {k}: {}", e.message);
            FitError::Data(e)
        }
        FitError::Degenerate(m) => {
            FitError::Degenerate(format!("camera {k}, calibrated alone for the start: {m}"))
        }
        FitError::Solve(e) => FitError::Data(DataError::new(format!(
            "camera {k}, calibrated alone for the start: {e}"
        ))),
        other => other,
    }
}

/// The mean of poses on SE(3): the rotation nearest the mean of the rotation matrices (the
/// chordal mean), the mean translation.
pub(super) fn mean_pose(poses: &[Isometry3<f64>]) -> Isometry3<f64> {
    let n = poses.len().max(1) as f64;
    let (mut r, mut t) = (Matrix3::zeros(), Vector3::zeros());
    for p in poses {
        r += p.rotation.to_rotation_matrix().matrix() / n;
        t += p.translation.vector / n;
    }
    Isometry3::from_parts(Translation3::from(t), nearest_rotation(&r))
}

/// Each camera's `cTt` per instant index (`None` where it missed the target).
fn poses_by_instant(data: &RigData, alone: &[CameraFit]) -> Vec<Vec<Option<Isometry3<f64>>>> {
    data.cameras
        .iter()
        .zip(alone)
        .map(|(c, fit)| {
            let mut by = vec![None; data.num_instants()];
            for (&j, pose) in c.instants.iter().zip(&fit.poses) {
                by[j] = Some(*pose);
            }
            by
        })
        .collect()
}

/// Each camera's pose in the rig (camera 0 the identity), grown from camera 0 along the
/// pair of a placed and an unplaced camera that share the most instants (Prim's tree over
/// the shared counts): `rig_T_k = rig_T_p · mean_j(pTt_j · kTt_j⁻¹)`. Warns where a pose
/// rests on fewer than 3 shared instants.
///
/// # Errors
/// A camera that never sees the target at the same instant as any placed one: its pose in
/// the rig is undetermined.
pub(super) fn rig_poses(
    data: &RigData,
    alone: &[CameraFit],
) -> Result<(Vec<Isometry3<f64>>, Vec<String>), FitError> {
    let n = data.num_cameras();
    let shared = data.shared_instants();
    let by = poses_by_instant(data, alone);
    let mut rig: Vec<Option<Isometry3<f64>>> = vec![None; n];
    rig[0] = Some(Isometry3::identity());
    let mut warnings = Vec::new();
    for _ in 1..n {
        let best = (0..n)
            .filter(|&p| rig[p].is_some())
            .flat_map(|p| (0..n).filter(|&k| rig[k].is_none()).map(move |k| (p, k)))
            .max_by_key(|&(p, k)| (shared[p * n + k], std::cmp::Reverse(k)))
            .filter(|&(p, k)| shared[p * n + k] > 0);
        let Some((p, k)) = best else {
            let placed: Vec<String> = (0..n)
                .filter(|&k| rig[k].is_some())
                .map(|k| k.to_string())
                .collect();
            let unplaced: Vec<String> = (0..n)
                .filter(|&k| rig[k].is_none())
                .map(|k| k.to_string())
                .collect();
            return Err(FitError::Degenerate(format!(
                "camera(s) {} never see the target at the same instant as camera(s) {}: their \
                 relative pose is undetermined (show the target to both at once)",
                unplaced.join(", "),
                placed.join(", ")
            )));
        };
        let relative: Vec<Isometry3<f64>> = (0..data.num_instants())
            .filter_map(|j| Some(by[p][j]? * by[k][j]?.inverse()))
            .collect();
        if relative.len() < FEW_SHARED {
            warnings.push(format!(
                "camera {k}'s pose in the rig rests on {} instant(s) it shares with camera {p}: \
                 show the target to both at more instants",
                relative.len()
            ));
        }
        rig[k] = Some(rig[p].expect("placed") * mean_pose(&relative));
    }
    Ok((
        rig.into_iter().map(|p| p.expect("all placed")).collect(),
        warnings,
    ))
}

/// Each instant's target pose in the rig, `rig_T_k · kTt`, from the camera that saw most of
/// its corners.
pub(super) fn target_poses(
    data: &RigData,
    alone: &[CameraFit],
    rig: &[Isometry3<f64>],
) -> Vec<Isometry3<f64>> {
    let by = poses_by_instant(data, alone);
    let mut count = vec![vec![0usize; data.num_cameras()]; data.num_instants()];
    for c in &data.corners {
        count[c.instant][c.camera] += 1;
    }
    (0..data.num_instants())
        .map(|j| {
            let k = (0..data.num_cameras())
                .max_by_key(|&k| (count[j][k], std::cmp::Reverse(k)))
                .expect("a camera");
            rig[k] * by[k][j].expect("the camera with most corners saw it")
        })
        .collect()
}
