//! The argument types of `nlls fit`'s options that one kind alone reads (`--setup`,
//! `--method`, `--noise`, `--image-size`): here, below the kinds' modules, so that the
//! options of every kind can name them without importing the modules that run them.

use clap::ValueEnum;
use nlls::problems::camera::CameraModel;
use nlls::problems::hand_eye_poses::{Method, Setup};

/// `WxH` in pixels.
pub fn parse_image_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH (e.g. 1280x1024), got {s:?}"))?;
    let parse = |v: &str| v.trim().parse::<u32>().ok().filter(|&v| v > 0);
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok([w, h]),
        _ => Err(format!("expected two positive integers WxH, got {s:?}")),
    }
}

/// `--setup`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SetupArg {
    /// Camera fixed, target on the hand: cTt_i = cTarm · armTh_i · hTt.
    EyeToHand,
    /// Camera on the hand, target fixed: armTh_i · hTc · cTt_i = armTt.
    EyeInHand,
}

impl From<SetupArg> for Setup {
    fn from(s: SetupArg) -> Self {
        match s {
            SetupArg::EyeToHand => Setup::EyeToHand,
            SetupArg::EyeInHand => Setup::EyeInHand,
        }
    }
}

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// The closed-form start, then the weighted nonlinear fit of both poses (the default).
    Nonlinear,
    /// AX = ZB closed form on the absolute poses (Kronecker form, as Shah's method).
    Shah,
    /// Park–Martin AX = XB closed form on motion pairs (the second pose averaged).
    Park,
    /// The marker-point model (hand-eye ver.2) on the target origins.
    Point,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Nonlinear => Method::Nonlinear,
            MethodArg::Shah => Method::Shah,
            MethodArg::Park => Method::Park,
            MethodArg::Point => Method::Point,
        }
    }
}

/// `T,R`: the translation σ in metres and the rotation σ in degrees, per component.
pub fn parse_noise(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected T,R (metres, degrees), got {s:?}"))?;
    match v.as_slice() {
        [t, r] if *t > 0.0 && *r > 0.0 && t.is_finite() && r.is_finite() => {
            Ok((*t, r.to_radians()))
        }
        _ => Err(format!(
            "expected two positive numbers T,R (metres, degrees), got {s:?}"
        )),
    }
}

/// `--model`: one lens model for every camera (`fisheye`), or one per camera index of a rig
/// (`0=fisheye,1=opencv`, every index from 0 named).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelArg {
    /// The same model for every camera.
    One(CameraModel),
    /// Camera `k`'s model at index `k`.
    PerCamera(Vec<CameraModel>),
}

/// Parses `--model`.
pub fn parse_model(s: &str) -> Result<ModelArg, String> {
    if !s.contains('=') {
        return CameraModel::from_name(s.trim()).map(ModelArg::One);
    }
    let mut given: Vec<Option<CameraModel>> = Vec::new();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let (k, name) = item
            .split_once('=')
            .ok_or_else(|| format!("{item:?}: expected CAMERA=MODEL (e.g. 0=fisheye,1=opencv)"))?;
        let k: usize = k
            .trim()
            .parse()
            .ok()
            .filter(|&k| k < nlls::problems::rig::MAX_CAMERAS)
            .ok_or_else(|| format!("{item:?}: the camera is an index 0, 1, …"))?;
        let model = CameraModel::from_name(name.trim())?;
        if given.len() <= k {
            given.resize(k + 1, None);
        }
        if given[k].replace(model).is_some() {
            return Err(format!("camera {k} is given two models"));
        }
    }
    let missing: Vec<String> = (0..given.len())
        .filter(|&k| given[k].is_none())
        .map(|k| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "--model names cameras up to {} but not {}: name every camera from 0",
            given.len() - 1,
            missing.join(", ")
        ));
    }
    Ok(ModelArg::PerCamera(given.into_iter().flatten().collect()))
}
