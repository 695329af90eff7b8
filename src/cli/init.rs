//! The init/truth JSON files of the exchange format: the keys of a module's estimate
//! (`{"a_T_b": {"t": [x,y,z], "q_wxyz": [w,x,y,z]}}`, `{"normal": [..], "offset": d}`), read by
//! key for a module of rows ([`InitFile::pose`], [`InitFile::vector`], [`InitFile::scalar`])
//! and as typed fields for the block modules (the camera, the hand-eye-poses poses).

use super::CliError;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use nlls::problems::camera::{Camera, CameraModel};
use nlls::problems::io::MAX_MAGNITUDE;
use serde::Deserialize;
use serde_json::{Value, json};
use std::path::Path;

/// A pose as stored in JSON.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// Translation, metres.
    pub t: [f64; 3],
    /// Unit quaternion, scalar first.
    pub q_wxyz: [f64; 4],
}

/// The keys of an init (or truth) file; unknown keys such as `noise_sigma` are ignored.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct InitFile {
    /// Every key as written, for the modules of rows to read by name.
    #[serde(skip)]
    keys: serde_json::Map<String, Value>,
    /// hand-eye-poses (eye-to-hand): the camera pose of the arm base frame.
    #[serde(rename = "c_T_arm")]
    pub c_t_arm: Option<PoseJson>,
    /// Camera: its model and parameters (`model`, `fx` … by name).
    #[serde(default, deserialize_with = "camera_json")]
    pub camera: Option<Camera>,
    /// Camera image size `[w, h]`.
    pub image_size: Option<[u32; 2]>,
    /// Camera: the target pose in the camera per view.
    #[serde(rename = "c_T_t")]
    pub c_t_t: Option<Vec<PoseJson>>,
    /// hand-eye-poses: the target pose in the hand frame (eye-to-hand).
    #[serde(rename = "h_T_t")]
    pub h_t_t: Option<PoseJson>,
    /// hand-eye-poses: the camera pose in the hand frame (eye-in-hand).
    #[serde(rename = "h_T_c")]
    pub h_t_c: Option<PoseJson>,
    /// hand-eye-poses: the target pose in the arm base frame (eye-in-hand).
    #[serde(rename = "arm_T_t")]
    pub arm_t_t: Option<PoseJson>,
    /// hand-eye-poses: `eye-to-hand` or `eye-in-hand` (truth files carry it).
    pub setup: Option<String>,
}

/// The camera of `{"model": "fisheye", "fx": …, …}` (`model` defaults to `opencv`, as
/// `nlls fit camera` writes `estimate.camera`); `fx, fy, cx, cy` are needed, the distortion
/// keys default to the model's start (zero distortion), other keys are refused.
fn camera_json<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Camera>, D::Error> {
    use serde::de::Error;
    let Some(map) = Option::<serde_json::Map<String, serde_json::Value>>::deserialize(d)? else {
        return Ok(None);
    };
    let model = match map.get("model") {
        None => CameraModel::OpenCv,
        Some(serde_json::Value::String(name)) => {
            CameraModel::from_name(name).map_err(D::Error::custom)?
        }
        Some(v) => return Err(D::Error::custom(format!("camera.model: {v} is not a name"))),
    };
    let names = model.param_names();
    if let Some(k) = map
        .keys()
        .find(|k| *k != "model" && !names.contains(&k.as_str()))
    {
        return Err(D::Error::custom(format!(
            "camera: the {model} model has no parameter {k:?}: its parameters are {}",
            names.join(", ")
        )));
    }
    let mut camera = Camera::pinhole(model, 1.0, 1.0, 0.0, 0.0);
    for (i, name) in names.iter().enumerate() {
        match map.get(*name) {
            Some(v) => {
                camera.params[i] = v.as_f64().ok_or_else(|| {
                    D::Error::custom(format!("camera.{name}: {v} is not a number"))
                })?
            }
            None if i < 4 => {
                return Err(D::Error::custom(format!("camera: missing field `{name}`")));
            }
            None => {}
        }
    }
    Ok(Some(camera))
}

impl InitFile {
    /// Reads and parses `path`; errors name the file.
    pub fn from_file(path: &Path) -> Result<Self, CliError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::BadInput(format!("{name}: cannot read: {e}")))?;
        Self::from_json(&text, &name)
    }

    /// Parses and checks a guess given as JSON text; `name` names it in errors.
    pub fn from_json(text: &str, name: &str) -> Result<Self, CliError> {
        let mut init: Self = serde_json::from_str(text)
            .map_err(|e| CliError::BadInput(format!("{name}:{}: {e}", e.line())))?;
        if let Ok(Value::Object(keys)) = serde_json::from_str(text) {
            init.keys = keys;
        }
        init.check()
            .map_err(|e| CliError::BadInput(format!("{name}: {e}")))?;
        Ok(init)
    }

    /// Every value within ±[`MAX_MAGNITUDE`], as for the data, and every quaternion near unit.
    fn check(&self) -> Result<(), String> {
        let values = |key: &str, v: &[f64]| match v.iter().find(|v| v.abs() > MAX_MAGNITUDE) {
            Some(v) => Err(format!("{key}: {v:e} is beyond ±{MAX_MAGNITUDE:e}")),
            None => Ok(()),
        };
        for (key, pose) in [
            ("c_T_arm", &self.c_t_arm),
            ("h_T_t", &self.h_t_t),
            ("h_T_c", &self.h_t_c),
            ("arm_T_t", &self.arm_t_t),
        ] {
            if let Some(p) = pose {
                values(key, &p.t)?;
                p.to_pose(key).map_err(|e| e.to_string())?;
            }
        }
        for (i, p) in self.c_t_t.iter().flatten().enumerate() {
            values("c_T_t", &p.t)?;
            p.to_pose(&format!("c_T_t[{i}]"))
                .map_err(|e| e.to_string())?;
        }
        if let Some(k) = &self.camera {
            values("camera", &k.params)?;
            if !(k.params[0] > 0.0 && k.params[1] > 0.0) {
                return Err(format!(
                    "camera: fx and fy must be positive, got {} and {}",
                    k.params[0], k.params[1]
                ));
            }
        }
        Ok(())
    }
}

/// Every value within ±[`MAX_MAGNITUDE`], as for the data.
fn within_range(key: &str, v: &[f64]) -> Result<(), String> {
    match v.iter().find(|v| v.is_nan() || v.abs() > MAX_MAGNITUDE) {
        Some(v) => Err(format!("{key}: {v:e} is beyond ±{MAX_MAGNITUDE:e}")),
        None => Ok(()),
    }
}

impl InitFile {
    /// The pose under `key` (`{"t": [..], "q_wxyz": [..]}`, the quaternion near unit), if
    /// the file has it.
    pub fn pose(&self, key: &str) -> Result<Option<Isometry3<f64>>, String> {
        let Some(v) = self.keys.get(key) else {
            return Ok(None);
        };
        let p = PoseJson::deserialize(v).map_err(|e| format!("{key}: {e}"))?;
        within_range(key, &p.t)?;
        p.to_pose(key).map(Some).map_err(|e| e.to_string())
    }

    /// The `len` numbers under `key`, if the file has it.
    pub fn vector(&self, key: &str, len: usize) -> Result<Option<Vec<f64>>, String> {
        let Some(v) = self.keys.get(key) else {
            return Ok(None);
        };
        let v = Vec::<f64>::deserialize(v).map_err(|e| format!("{key}: {e}"))?;
        if v.len() != len {
            return Err(format!("{key}: expected {len} numbers, got {}", v.len()));
        }
        within_range(key, &v)?;
        Ok(Some(v))
    }

    /// The number under `key`, if the file has it.
    pub fn scalar(&self, key: &str) -> Result<Option<f64>, String> {
        let Some(v) = self.keys.get(key) else {
            return Ok(None);
        };
        let v = f64::deserialize(v).map_err(|e| format!("{key}: {e}"))?;
        within_range(key, &[v])?;
        Ok(Some(v))
    }
}

impl InitFile {
    /// hand-eye-poses: the two poses of `setup` in its keys' order; both must be present.
    pub fn poses_start(
        &self,
        setup: nlls::problems::hand_eye_poses::Setup,
    ) -> Result<[Isometry3<f64>; 2], CliError> {
        use nlls::problems::hand_eye_poses::Setup;
        let [a, b] = setup.keys();
        let (pa, pb) = match setup {
            Setup::EyeToHand => (self.c_t_arm, self.h_t_t),
            Setup::EyeInHand => (self.h_t_c, self.arm_t_t),
        };
        match (pa, pb) {
            (Some(pa), Some(pb)) => Ok([pa.to_pose(a)?, pb.to_pose(b)?]),
            _ => Err(CliError::BadInput(format!(
                "--init: {} needs both {a} and {b}",
                setup.name()
            ))),
        }
    }
}

impl PoseJson {
    /// The pose; the quaternion must be within 1e-3 of unit norm (then normalized).
    pub fn to_pose(self, what: &str) -> Result<Isometry3<f64>, CliError> {
        let [w, x, y, z] = self.q_wxyz;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        let unit = (norm - 1.0).abs() <= 1e-3;
        if !unit || self.t.iter().any(|v| !v.is_finite()) {
            return Err(CliError::BadInput(format!(
                "{what}: the quaternion norm is {norm}, not 1"
            )));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(self.t[0], self.t[1], self.t[2]),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// `{"t": [..], "q_wxyz": [..]}` of a pose (scalar part made non-negative).
pub fn pose_json(p: &Isometry3<f64>) -> Value {
    let mut q = *p.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    let t = p.translation.vector;
    json!({"t": [t.x, t.y, t.z], "q_wxyz": [q.w, q.i, q.j, q.k]})
}

/// A 3-vector as a JSON array.
pub fn vec_json(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}
