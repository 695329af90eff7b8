//! `--export FORMAT FILE`: a calibration written in the files the user's stack reads, so that
//! nobody copies numbers by hand.
//!
//! Cameras (`nlls fit camera`; a rig's, `nlls fit rig`, as `opencv` or `kalibr`, see
//! [`rig_text`]):
//! - `opencv`: the YAML of `cv::FileStorage` (`camera_matrix`, `distortion_coefficients` as
//!   `!!opencv-matrix`, `image_width`, `image_height`), as OpenCV's calibration sample writes it;
//! - `ros`: the `camera_info` YAML that `camera_calibration_parsers` reads (`plumb_bob`, the
//!   identity rectification, `P = [K | 0]`);
//! - `kalibr`: Kalibr's `camchain.yaml`: one camera, or a rig's cameras with `T_cn_cnm1`.
//!
//! Hand-eye (`nlls fit hand-eye`, `nlls fit hand-eye-poses`, `nlls fit hand-eye-corners`): the camera's pose in the frame it
//! is fixed to — the robot base (`base_link`) for `hand-eye` and eye-to-hand, the hand
//! (`tool0`) for eye-in-hand — as ROS publishes a fixed frame (`camera_link`):
//! - `ros`: the arguments of `static_transform_publisher`, `x y z qx qy qz qw frame_id
//!   child_frame_id`;
//! - `urdf`: a fixed `<joint>` with `<origin xyz rpy>` (URDF's roll, pitch, yaw about the fixed
//!   axes: `R = Rz(yaw) Ry(pitch) Rx(roll)`).
//!
//! Every number is written with the shortest decimal that reads back to the same `f64`, so the
//! file holds the estimate to the last bit.

use super::CliError;
use nalgebra::Isometry3;
use nlls::problems::camera::{Camera, CameraModel};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A file format of `--export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// OpenCV's `cv::FileStorage` YAML.
    OpenCv,
    /// ROS `camera_info` YAML.
    Ros,
    /// Kalibr's `camchain.yaml`.
    Kalibr,
}

impl Format {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Format::OpenCv => "opencv",
            Format::Ros => "ros",
            Format::Kalibr => "kalibr",
        }
    }

    /// The format named `name` (`opencv`, `ros`, `kalibr`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "opencv" => Some(Self::OpenCv),
            "ros" => Some(Self::Ros),
            "kalibr" => Some(Self::Kalibr),
            _ => None,
        }
    }
}

/// `--export FORMAT FILE` of a camera, checked: `None` when absent.
pub fn parse(export: Option<&[String]>) -> Result<Option<(Format, PathBuf)>, CliError> {
    parse_with(export, "opencv, ros or kalibr", Format::from_name)
}

/// A file format of `--export` for a hand-eye pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFormat {
    /// `static_transform_publisher` arguments.
    Ros,
    /// A fixed URDF joint.
    Urdf,
}

impl PoseFormat {
    /// The format named `name` (`ros`, `urdf`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "ros" => Some(Self::Ros),
            "urdf" => Some(Self::Urdf),
            _ => None,
        }
    }
}

/// `--export FORMAT FILE` of a hand-eye pose, checked: `None` when absent.
pub fn parse_pose(export: Option<&[String]>) -> Result<Option<(PoseFormat, PathBuf)>, CliError> {
    parse_with(export, "ros or urdf", PoseFormat::from_name)
}

fn parse_with<F>(
    export: Option<&[String]>,
    names: &str,
    from_name: impl Fn(&str) -> Option<F>,
) -> Result<Option<(F, PathBuf)>, CliError> {
    let Some(words) = export else {
        return Ok(None);
    };
    match words {
        [format, file] => match from_name(format) {
            Some(f) => Ok(Some((f, PathBuf::from(file)))),
            None => Err(CliError::BadInput(format!(
                "--export {format}: unknown format here ({names})"
            ))),
        },
        _ => Err(CliError::BadInput(format!(
            "--export takes a format ({names}) and a file"
        ))),
    }
}

/// The file text of `format` for `parent_T_child`, the pose of frame `child` in `parent`.
pub fn pose_text(
    format: PoseFormat,
    parent: &str,
    child: &str,
    parent_t_child: &Isometry3<f64>,
) -> String {
    let t = parent_t_child.translation.vector;
    let mut q = *parent_t_child.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    match format {
        PoseFormat::Ros => format!(
            "# static_transform_publisher arguments: x y z qx qy qz qw frame_id child_frame_id\n\
             # (the pose of {child} in {parent}; ROS 2: ros2 run tf2_ros static_transform_publisher …)\n\
             {} {} {} {} {} {} {} {parent} {child}\n",
            num(t.x),
            num(t.y),
            num(t.z),
            num(q.i),
            num(q.j),
            num(q.k),
            num(q.w)
        ),
        PoseFormat::Urdf => {
            let (roll, pitch, yaw) = parent_t_child.rotation.euler_angles();
            format!(
                "<joint name=\"{child}_joint\" type=\"fixed\">\n  <parent link=\"{parent}\"/>\n  \
                 <child link=\"{child}\"/>\n  <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>\n</joint>\n",
                num(t.x),
                num(t.y),
                num(t.z),
                num(roll),
                num(pitch),
                num(yaw)
            )
        }
    }
}

/// The shortest decimal that reads back to `v` (Rust's `Display` of `f64`), with a decimal
/// point so that YAML readers take it as a float.
fn num(v: f64) -> String {
    let s = format!("{v}");
    if s.contains(['.', 'e', 'E', 'n', 'i']) {
        s
    } else {
        s + ".0"
    }
}

fn list(values: &[f64]) -> String {
    values
        .iter()
        .map(|&v| num(v))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The file text of `format` for `camera` (any model the format has) of an image of `size`
/// pixels, with the RMS reprojection error `rms_px`.
///
/// - OpenCV's YAML: the camera matrix and `distortion_coefficients` in OpenCV's order (5, 8
///   or 12 of `calibrateCamera`'s models; the fisheye's 4 of `cv::fisheye`, marked
///   `distortion_model: fisheye`).
/// - ROS `camera_info`: `plumb_bob`, `rational_polynomial` or `equidistant` (fisheye).
/// - Kalibr's camchain: `pinhole` with `radtan` or `equidistant`, `ds` and `eucm` (their
///   parameters first in `intrinsics`, Kalibr's order).
///
/// # Errors
/// A model the format cannot hold, naming what it can: Kalibr's `radtan` has no `k3`, so a
/// calibration with `k3 ≠ 0` is refused (calibrate with `--fix k3`); OpenCV and ROS have no
/// double-sphere or EUCM model, ROS no thin prism, Kalibr no rational model.
pub fn camera_text(
    format: Format,
    camera: &Camera,
    size: [u32; 2],
    rms_px: f64,
) -> Result<String, CliError> {
    let model = camera.model;
    let k = &camera.params;
    let (fx, fy, cx, cy) = (k[0], k[1], k[2], k[3]);
    let d = &k[4..];
    let [w, h] = size;
    let camera_matrix = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0];
    let refuse = |what: &str| {
        CliError::BadInput(format!(
            "--export {}: {what} has no {model} model; {}",
            format.name(),
            match format {
                Format::OpenCv => "it holds opencv, rational, rational-thin-prism and fisheye",
                Format::Ros => "it holds opencv (plumb_bob), rational and fisheye (equidistant)",
                Format::Kalibr =>
                    "it holds opencv (radtan, with k3 = 0), fisheye (equidistant), \
                     double-sphere (ds) and eucm",
            }
        ))
    };
    let mut s = String::new();
    match format {
        Format::OpenCv => {
            if matches!(model, CameraModel::DoubleSphere | CameraModel::Eucm) {
                return Err(refuse("OpenCV"));
            }
            let matrix = |name: &str, rows: usize, cols: usize, data: &[f64]| {
                format!(
                    "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
                    list(data)
                )
            };
            let _ = write!(s, "%YAML:1.0\n---\nimage_width: {w}\nimage_height: {h}\n");
            if model == CameraModel::Fisheye {
                s += "distortion_model: fisheye\n";
            }
            s += &matrix("camera_matrix", 3, 3, &camera_matrix);
            s += &matrix("distortion_coefficients", 1, d.len(), d);
            let _ = writeln!(s, "avg_reprojection_error: {}", num(rms_px));
        }
        Format::Ros => {
            let name = match model {
                CameraModel::OpenCv => "plumb_bob",
                CameraModel::Rational => "rational_polynomial",
                CameraModel::Fisheye => "equidistant",
                _ => return Err(refuse("ROS camera_info")),
            };
            let matrix = |name: &str, rows: usize, cols: usize, data: &[f64]| {
                format!(
                    "{name}:\n  rows: {rows}\n  cols: {cols}\n  data: [{}]\n",
                    list(data)
                )
            };
            let _ = write!(
                s,
                "image_width: {w}\nimage_height: {h}\ncamera_name: camera\n"
            );
            s += &matrix("camera_matrix", 3, 3, &camera_matrix);
            let _ = writeln!(s, "distortion_model: {name}");
            s += &matrix("distortion_coefficients", 1, d.len(), d);
            let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            s += &matrix("rectification_matrix", 3, 3, &identity);
            let projection = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
            s += &matrix("projection_matrix", 3, 4, &projection);
        }
        Format::Kalibr => s += &kalibr_camera(0, camera, size)?,
    }
    Ok(s)
}

/// Camera `index` of Kalibr's camchain: `camK:` with its model, intrinsics and distortion.
fn kalibr_camera(index: usize, camera: &Camera, [w, h]: [u32; 2]) -> Result<String, CliError> {
    let model = camera.model;
    let k = &camera.params;
    let d = &k[4..];
    let pinhole = [k[0], k[1], k[2], k[3]];
    let (camera_model, intrinsics, distortion, coeffs): (&str, Vec<f64>, &str, &[f64]) = match model
    {
        CameraModel::OpenCv => {
            if d[4] != 0.0 {
                return Err(CliError::BadInput(format!(
                    "--export kalibr: Kalibr's radtan distortion has k1, k2, p1, p2 only, and \
                         camera {index} has k3 = {}; calibrate with --fix k3 for Kalibr",
                    d[4]
                )));
            }
            ("pinhole", pinhole.to_vec(), "radtan", &d[..4])
        }
        CameraModel::Fisheye => ("pinhole", pinhole.to_vec(), "equidistant", d),
        CameraModel::DoubleSphere | CameraModel::Eucm => {
            let mut v = d.to_vec();
            v.extend(pinhole);
            let name = if model == CameraModel::Eucm {
                "eucm"
            } else {
                "ds"
            };
            (name, v, "none", &[])
        }
        _ => {
            return Err(CliError::BadInput(format!(
                "--export kalibr: Kalibr has no {model} model; it holds opencv (radtan, with \
                     k3 = 0), fisheye (equidistant), double-sphere (ds) and eucm"
            )));
        }
    };
    Ok(format!(
        "cam{index}:\n  camera_model: {camera_model}\n  intrinsics: [{}]\n  distortion_model: \
         {distortion}\n  distortion_coeffs: [{}]\n  resolution: [{w}, {h}]\n  rostopic: \
         /cam{index}/image_raw\n",
        list(&intrinsics),
        list(coeffs)
    ))
}

/// A pose as the rows of its 4 × 4 matrix.
fn matrix_rows(p: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = p.to_homogeneous();
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// The file text of `format` for a rig: `cameras` with their poses in the rig `rig`
/// (`rig_T_cam`, camera 0's the identity), images of `size` pixels.
///
/// - Kalibr's camchain: `cam0` … `camN`, each `camK` (K ≥ 1) with `T_cn_cnm1`, the transform
///   from camera K−1's frame to camera K's (`x_K = T_cn_cnm1 · x_{K−1}`).
/// - OpenCV's YAML: `camera_matrix_K` and `distortion_coefficients_K` per camera, and
///   `R_K`, `T_K` for K ≥ 1, camera 0's frame into camera K's (`x_K = R_K x_0 + T_K`, as
///   `stereoCalibrate`'s `R`, `T`; a stereo pair also gets `R` and `T`).
///
/// # Errors
/// ROS (its `camera_info` holds one camera), or a camera model the format cannot hold.
pub fn rig_text(
    format: Format,
    cameras: &[Camera],
    rig: &[Isometry3<f64>],
    size: [u32; 2],
) -> Result<String, CliError> {
    let mut s = String::new();
    match format {
        Format::Kalibr => {
            for (k, camera) in cameras.iter().enumerate() {
                s += &kalibr_camera(k, camera, size)?;
                if k > 0 {
                    let t = rig[k].inverse() * rig[k - 1];
                    s += "  T_cn_cnm1:\n";
                    for row in matrix_rows(&t) {
                        let _ = writeln!(s, "  - [{}]", list(&row));
                    }
                }
            }
        }
        Format::OpenCv => {
            let [w, h] = size;
            let matrix = |name: &str, rows: usize, cols: usize, data: &[f64]| {
                format!(
                    "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
                    list(data)
                )
            };
            let _ = write!(s, "%YAML:1.0\n---\nimage_width: {w}\nimage_height: {h}\n");
            for (k, camera) in cameras.iter().enumerate() {
                if matches!(camera.model, CameraModel::DoubleSphere | CameraModel::Eucm) {
                    return Err(CliError::BadInput(format!(
                        "--export opencv: OpenCV has no {} model (camera {k}); it holds opencv, \
                         rational, rational-thin-prism and fisheye",
                        camera.model
                    )));
                }
                let p = &camera.params;
                let _ = writeln!(s, "distortion_model_{k}: {}", camera.model.name());
                s += &matrix(
                    &format!("camera_matrix_{k}"),
                    3,
                    3,
                    &[p[0], 0.0, p[2], 0.0, p[1], p[3], 0.0, 0.0, 1.0],
                );
                s += &matrix(
                    &format!("distortion_coefficients_{k}"),
                    1,
                    p.len() - 4,
                    &p[4..],
                );
            }
            for k in 1..cameras.len() {
                let t = rig[k].inverse() * rig[0];
                let m = matrix_rows(&t);
                let r: Vec<f64> = (0..9).map(|i| m[i / 3][i % 3]).collect();
                let tr = [m[0][3], m[1][3], m[2][3]];
                s += &matrix(&format!("R_{k}"), 3, 3, &r);
                s += &matrix(&format!("T_{k}"), 3, 1, &tr);
                if cameras.len() == 2 {
                    s += &matrix("R", 3, 3, &r);
                    s += &matrix("T", 3, 1, &tr);
                }
            }
        }
        Format::Ros => {
            return Err(CliError::BadInput(
                "--export ros: a camera_info file holds one camera; a rig exports as kalibr \
                 (camchain.yaml) or opencv"
                    .into(),
            ));
        }
    }
    Ok(s)
}

/// Writes `text` to `path`, unless the solve behind it (`report`; none for a closed form)
/// did not converge: an unusable estimate is not exported.
pub fn write(path: &Path, text: &str, report: Option<&nlls::Report>) -> Result<(), CliError> {
    if let Some(r) = report.filter(|r| !r.is_usable()) {
        return Err(CliError::Failed(format!(
            "--export: not written, the solve did not converge ({})",
            r.termination
        )));
    }
    std::fs::write(path, text)
        .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_back_to_the_same_bits_and_look_like_floats() {
        for v in [
            800.0,
            0.1,
            -1.234_567_890_123_456_7e-7,
            1e300,
            639.500_000_000_000_1,
        ] {
            let s = num(v);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{s}");
            assert!(s.contains('.') || s.contains('e'), "{s}");
        }
    }

    #[test]
    fn kalibr_refuses_a_k3_it_cannot_hold() {
        let mut k = vec![800.0, 801.0, 640.0, 512.0, -0.1, 0.01, 1e-4, -2e-4, 0.0];
        let cam = |k: &[f64]| Camera::new(CameraModel::OpenCv, k.to_vec()).unwrap();
        assert!(camera_text(Format::Kalibr, &cam(&k), [1280, 1024], 0.2).is_ok());
        k[8] = 1e-3;
        assert!(camera_text(Format::Kalibr, &cam(&k), [1280, 1024], 0.2).is_err());
        assert!(camera_text(Format::OpenCv, &cam(&k), [1280, 1024], 0.2).is_ok());
        assert!(parse(Some(&["yaml".to_string(), "x".to_string()])).is_err());
    }

    #[test]
    fn each_format_holds_the_models_it_has_and_names_the_others() {
        let ds = Camera::new(
            CameraModel::DoubleSphere,
            vec![300.0, 301.0, 640.0, 512.0, -0.1, 0.6],
        )
        .unwrap();
        let text = camera_text(Format::Kalibr, &ds, [1280, 1024], 0.2).unwrap();
        assert!(
            text.contains("camera_model: ds") && text.contains("intrinsics: [-0.1, 0.6, 300.0")
        );
        let err = camera_text(Format::Ros, &ds, [1280, 1024], 0.2)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("double-sphere") && err.contains("equidistant"),
            "{err}"
        );
        let fisheye = Camera::new(
            CameraModel::Fisheye,
            vec![300.0, 301.0, 640.0, 512.0, 0.01, -0.002, 0.0003, 0.0],
        )
        .unwrap();
        let ros = camera_text(Format::Ros, &fisheye, [1280, 1024], 0.2).unwrap();
        assert!(ros.contains("distortion_model: equidistant") && ros.contains("cols: 4"));
        let kalibr = camera_text(Format::Kalibr, &fisheye, [1280, 1024], 0.2).unwrap();
        assert!(kalibr.contains("distortion_model: equidistant"));
    }
}
