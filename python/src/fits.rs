//! The problem modules from NumPy arrays: each function builds the module's measurements from
//! the arrays (their only copy), parses `nlls fit`'s options from `words`, fits with the GIL
//! released, and returns the CLI's JSON (the covariance included) and its summary.

use crate::arrays::{matrix, points, points_dyn, poses, sigmas};
use crate::to_py_err;
use nlls::cli::fit::{FitArgs, fit_rows, parse_fit_args};
use nlls::cli::init::InitFile;
use nlls::cli::output;
use nlls::cli::{bal, camera, hand_eye_corners, hand_eye_poses, pose_graph, rig};
use nlls::problems::bundle_adjustment::{BalObservation, BalProblem, CAMERA_SIZE};
use nlls::problems::camera::CameraData;
use nlls::problems::hand_eye_corners::HandEyeCorners;
use nlls::problems::hand_eye_poses::HandEyePoses;
use nlls::problems::io::DataError;
use nlls::problems::module::{InputData, InputKind, Module};
use nlls::problems::modules::{self, Visitor};
use nlls::problems::rig::RigData;
use numpy::{
    PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::time::Instant;

/// What a fit returns to the Python wrapper: the `--json` object as text (its `covariance`
/// read back exactly: serde_json writes the shortest repr that round-trips) and the human
/// summary.
pub type FitReturn = (String, String);

/// A module of rows ([`nlls::problems::modules`]) from arrays: `kind` its registered name,
/// `inputs` its arrays in the order of its [`Module::INPUTS`] (points `(n, 3)`; poses
/// `(n, 4, 4)` or `(n, 7)` as `tx, ty, tz, qw, qx, qy, qz`), `sigma` the rows' σ.
#[pyfunction]
#[pyo3(signature = (kind, inputs, sigma=None, words=Vec::new(), init=None))]
pub fn fit_module<'py>(
    py: Python<'py>,
    kind: String,
    inputs: Vec<PyReadonlyArrayDyn<'py, f64>>,
    sigma: Option<PyReadonlyArray1<'py, f64>>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn> {
    struct FromArrays<'a, 'py> {
        py: Python<'py>,
        kind: &'a str,
        inputs: &'a [PyReadonlyArrayDyn<'py, f64>],
        sigma: Option<Vec<f64>>,
        start: Instant,
        words: Vec<String>,
        init: Option<String>,
    }
    impl Visitor for FromArrays<'_, '_> {
        type Output = PyResult<FitReturn>;
        fn visit<M: Module>(self) -> Self::Output {
            if self.inputs.len() != M::INPUTS.len() {
                return Err(PyValueError::new_err(format!(
                    "{} takes {} arrays ({}), got {}",
                    M::NAME,
                    M::INPUTS.len(),
                    M::INPUTS
                        .iter()
                        .map(|i| i.name)
                        .collect::<Vec<_>>()
                        .join(", "),
                    self.inputs.len()
                )));
            }
            let mut converted = Vec::with_capacity(M::INPUTS.len());
            for (input, a) in M::INPUTS.iter().zip(self.inputs) {
                converted.push(match input.kind {
                    InputKind::Points => InputData::Points(points_dyn(input.name, a)?),
                    InputKind::Poses => InputData::Poses(poses(input.name, a)?.collect()),
                });
            }
            let data = M::from_inputs(converted).and_then(|d| match self.sigma {
                Some(s) => d.with_row_sigmas(s),
                None => Ok(d),
            });
            run(self.py, self.kind, data, self.start, self.words, self.init)
        }
    }
    let visitor = FromArrays {
        py,
        kind: &kind,
        inputs: &inputs,
        sigma: sigmas(sigma.as_ref()),
        start: Instant::now(),
        words,
        init,
    };
    modules::visit(&kind, visitor).unwrap_or_else(|| {
        Err(PyValueError::new_err(format!(
            "no module of rows named {kind:?}: {}",
            modules::NAMES.join(", ")
        )))
    })
}

/// Camera calibration from a known target: each corner's view id (`(n,)`, non-negative
/// integers), its point in the target frame (`(n, 3)`, metres) and its pixel (`(n, 2)`).
#[pyfunction]
#[pyo3(signature = (views, target_points, pixels, words=Vec::new(), init=None))]
pub fn calibrate_camera<'py>(
    py: Python<'py>,
    views: PyReadonlyArray1<'py, i64>,
    target_points: PyReadonlyArray2<'py, f64>,
    pixels: PyReadonlyArray2<'py, f64>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn> {
    let start = Instant::now();
    let t_p = points("target_points", &target_points)?;
    let shape = pixels.shape();
    if shape[1] != 2 || shape[0] != t_p.len() || views.len() != t_p.len() {
        return Err(PyValueError::new_err(format!(
            "views {:?}, target_points {:?} and pixels {shape:?}: expected (n,), (n, 3) and (n, 2)",
            views.shape(),
            target_points.shape()
        )));
    }
    let mut corners = Vec::with_capacity(t_p.len());
    for ((i, &v), (p, uv)) in views
        .as_array()
        .iter()
        .enumerate()
        .zip(t_p.into_iter().zip(pixels.as_array().rows()))
    {
        let view = u64::try_from(v).map_err(|_| {
            PyValueError::new_err(format!("views[{i}] is {v}: view ids are non-negative"))
        })?;
        corners.push((view, p, [uv[0], uv[1]]));
    }
    let data = CameraData::try_new(&corners).map_err(|e| PyValueError::new_err(e.to_string()))?;
    drop(corners);
    let load_seconds = start.elapsed().as_secs_f64();
    let args = args("camera", words)?;
    let init = guess(init)?;
    let outcome = py
        .detach(|| camera::calibrate(&args, data, init.as_ref(), load_seconds))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    Ok((
        camera::json(&outcome, total).to_string(),
        camera::human(&outcome, total),
    ))
}

/// Rig calibration: each corner's instant id and camera index (`(n,)`, non-negative
/// integers), its point in the target frame (`(n, 3)`, metres) and its pixel (`(n, 2)`).
#[pyfunction]
#[pyo3(signature = (instants, cameras, target_points, pixels, words=Vec::new()))]
pub fn calibrate_rig<'py>(
    py: Python<'py>,
    instants: PyReadonlyArray1<'py, i64>,
    cameras: PyReadonlyArray1<'py, i64>,
    target_points: PyReadonlyArray2<'py, f64>,
    pixels: PyReadonlyArray2<'py, f64>,
    words: Vec<String>,
) -> PyResult<FitReturn> {
    let start = Instant::now();
    let args = args("rig", words)?;
    let (options, settings) = rig::setup(&args).map_err(to_py_err)?;
    let t_p = points("target_points", &target_points)?;
    let shape = pixels.shape();
    let n = t_p.len();
    if shape[1] != 2 || shape[0] != n || instants.len() != n || cameras.len() != n {
        return Err(PyValueError::new_err(format!(
            "instants {:?}, cameras {:?}, target_points {:?} and pixels {shape:?}: expected (n,), \
             (n,), (n, 3) and (n, 2)",
            instants.shape(),
            cameras.shape(),
            target_points.shape()
        )));
    }
    let mut corners = Vec::with_capacity(n);
    let (instants, cameras, pixels) = (instants.as_array(), cameras.as_array(), pixels.as_array());
    let rows = instants
        .iter()
        .zip(cameras.iter())
        .zip(t_p.into_iter().zip(pixels.rows()))
        .enumerate();
    for (i, ((&j, &c), (p, uv))) in rows {
        let instant = u64::try_from(j).map_err(|_| {
            PyValueError::new_err(format!(
                "instants[{i}] is {j}: instant ids are non-negative"
            ))
        })?;
        let camera = usize::try_from(c).map_err(|_| {
            PyValueError::new_err(format!(
                "cameras[{i}] is {c}: camera indices are non-negative"
            ))
        })?;
        corners.push((instant, camera, p, [uv[0], uv[1]]));
    }
    let data = RigData::try_new(&corners).map_err(|e| PyValueError::new_err(e.to_string()))?;
    drop(corners);
    let load_seconds = start.elapsed().as_secs_f64();
    let outcome = py
        .detach(|| rig::calibrate(&args, data, options, settings, load_seconds))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    Ok((
        rig::json(&outcome, total).to_string(),
        rig::human(&outcome, total),
    ))
}

/// Hand-eye calibration from the corners: each corner's instant id (`(n,)`), its target point
/// (`(n, 3)`) and pixel (`(n, 2)`), and the arm's measured poses `armTh` (`(m, 4, 4)` or
/// `(m, 7)`) at the instants `arm_instants` (`(m,)`); `--setup` (and `--arm-noise`) in `words`.
#[pyfunction]
#[pyo3(signature = (instants, target_points, pixels, arm_instants, arm_t_h, words=Vec::new(), cameras=None))]
#[allow(clippy::too_many_arguments)]
pub fn fit_hand_eye_corners<'py>(
    py: Python<'py>,
    instants: PyReadonlyArray1<'py, i64>,
    target_points: PyReadonlyArray2<'py, f64>,
    pixels: PyReadonlyArray2<'py, f64>,
    arm_instants: PyReadonlyArray1<'py, i64>,
    arm_t_h: PyReadonlyArrayDyn<'py, f64>,
    words: Vec<String>,
    cameras: Option<PyReadonlyArray1<'py, i64>>,
) -> PyResult<FitReturn> {
    let start = Instant::now();
    let args = args("hand-eye-corners", words)?;
    let (setup, options, settings) = hand_eye_corners::prepare(&args).map_err(to_py_err)?;
    let t_p = points("target_points", &target_points)?;
    let shape = pixels.shape();
    let n = t_p.len();
    if shape[1] != 2 || shape[0] != n || instants.len() != n {
        return Err(PyValueError::new_err(format!(
            "instants {:?}, target_points {:?} and pixels {shape:?}: expected (n,), (n, 3) and (n, 2)",
            instants.shape(),
            target_points.shape()
        )));
    }
    let id = |name: &str, i: usize, v: i64| {
        u64::try_from(v).map_err(|_| {
            PyValueError::new_err(format!("{name}[{i}] is {v}: instant ids are non-negative"))
        })
    };
    let (instants, pixels) = (instants.as_array(), pixels.as_array());
    let camera_of: Vec<i64> = match &cameras {
        Some(c) if c.len() != n => {
            return Err(PyValueError::new_err(format!(
                "cameras has {} entries for {n} corners",
                c.len()
            )));
        }
        Some(c) => c.as_array().to_vec(),
        None => vec![0; n],
    };
    let mut corners = Vec::with_capacity(n);
    for (i, ((&j, p), uv)) in instants.iter().zip(t_p).zip(pixels.rows()).enumerate() {
        let camera = usize::try_from(camera_of[i]).map_err(|_| {
            PyValueError::new_err(format!(
                "cameras[{i}] is {}: camera indices are non-negative",
                camera_of[i]
            ))
        })?;
        corners.push((id("instants", i, j)?, camera, p, [uv[0], uv[1]]));
    }
    let data = RigData::try_new(&corners).map_err(|e| PyValueError::new_err(e.to_string()))?;
    drop(corners);
    let arm: Vec<_> = poses("arm_T_h", &arm_t_h)?.collect();
    if arm.len() != arm_instants.len() {
        return Err(PyValueError::new_err(format!(
            "{} arm poses for {} arm_instants",
            arm.len(),
            arm_instants.len()
        )));
    }
    let mut tagged = Vec::with_capacity(arm.len());
    for (i, (&j, pose)) in arm_instants.as_array().iter().zip(arm).enumerate() {
        tagged.push((id("arm_instants", i, j)?, pose));
    }
    let data = HandEyeCorners::from_rig(setup, data, &tagged)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let load_seconds = start.elapsed().as_secs_f64();
    let outcome = py
        .detach(|| hand_eye_corners::fit(&args, data, options, settings, load_seconds))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    Ok((
        hand_eye_corners::json(&outcome, total).to_string(),
        hand_eye_corners::human(&outcome, total),
    ))
}

/// Hand-eye calibration from full poses: the arm poses `armTh` and the target poses seen by
/// the camera `cTt` (each `(n, 4, 4)` or `(n, 7)`); `--setup` in `words` (or the guess's
/// `setup`) says which frames the unknowns connect.
#[pyfunction]
#[pyo3(signature = (arm_t_h, c_t_t, words=Vec::new(), init=None))]
pub fn fit_hand_eye_poses<'py>(
    py: Python<'py>,
    arm_t_h: PyReadonlyArrayDyn<'py, f64>,
    c_t_t: PyReadonlyArrayDyn<'py, f64>,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn> {
    let start = Instant::now();
    let args = args("hand-eye-poses", words)?;
    let init = guess(init)?;
    let setup = hand_eye_poses::setup(&args, init.as_ref()).map_err(to_py_err)?;
    let arm: Vec<_> = poses("arm_T_h", &arm_t_h)?.collect();
    let seen: Vec<_> = poses("c_T_t", &c_t_t)?.collect();
    let data =
        HandEyePoses::new(setup, &arm, &seen).map_err(|e| PyValueError::new_err(e.to_string()))?;
    drop((arm, seen));
    let load_seconds = start.elapsed().as_secs_f64();
    let outcome = py
        .detach(|| hand_eye_poses::fit(&args, &data, init.as_ref(), load_seconds))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    Ok((
        hand_eye_poses::json(&outcome, total).to_string(),
        hand_eye_poses::human(&outcome, total),
    ))
}

/// What `fit_pose_graph` returns: the JSON and summary, and the solved poses in vertex order
/// (`(n, 7)`: x, y, z, qw, qx, qy, qz; `(n, 3)`: x, y, θ in 2-D).
pub type GraphReturn<'py> = (String, String, Bound<'py, PyArray2<f64>>);

/// A pose graph from a g2o file (`path`), with `nlls fit pose-graph`'s options in `words`.
#[pyfunction]
#[pyo3(signature = (path, words=Vec::new()))]
pub fn fit_pose_graph<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    words: Vec<String>,
) -> PyResult<GraphReturn<'py>> {
    let start = Instant::now();
    let mut args = args("pose-graph", words)?;
    args.file = path;
    let outcome = py.detach(|| pose_graph::run(&args)).map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    let three = outcome.graph.is_3d();
    let values: Vec<f64> = outcome
        .fit
        .vertices
        .iter()
        .flat_map(|v| match v {
            nlls::problems::pose_graph::Vertex::Se2(p) => p.to_vec(),
            nlls::problems::pose_graph::Vertex::Se3(p) => {
                let (t, q) = (p.translation.vector, p.rotation.quaternion());
                vec![t.x, t.y, t.z, q.w, q.i, q.j, q.k]
            }
        })
        .collect();
    Ok((
        pose_graph::json(&outcome, total).to_string(),
        pose_graph::human(&outcome, total),
        matrix(py, values, if three { 7 } else { 3 })?,
    ))
}

/// What `bundle_adjust` returns: the JSON and summary, and the solved cameras `(n, 9)` and
/// points `(n, 3)`.
pub type BundleReturn<'py> = (
    String,
    String,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// Bundle adjustment in the BAL layout: cameras `(n_c, 9)` (angle-axis, t, f, k1, k2), points
/// `(n_p, 3)`, and per observation its camera and point index and its pixel `(n_o, 2)`.
#[pyfunction]
#[pyo3(signature = (cameras, points_, camera_index, point_index, pixels, words=Vec::new()))]
pub fn bundle_adjust<'py>(
    py: Python<'py>,
    cameras: PyReadonlyArray2<'py, f64>,
    points_: PyReadonlyArray2<'py, f64>,
    camera_index: PyReadonlyArray1<'py, i64>,
    point_index: PyReadonlyArray1<'py, i64>,
    pixels: PyReadonlyArray2<'py, f64>,
    words: Vec<String>,
) -> PyResult<BundleReturn<'py>> {
    let start = Instant::now();
    let args = args("bal", words)?;
    let (nc, no) = (cameras.shape(), pixels.shape());
    if nc[1] != CAMERA_SIZE
        || no[1] != 2
        || camera_index.len() != no[0]
        || point_index.len() != no[0]
    {
        return Err(PyValueError::new_err(format!(
            "cameras {nc:?}, camera_index {:?}, point_index {:?}, pixels {no:?}: expected (n_c, 9), (n_o,), (n_o,) and (n_o, 2)",
            camera_index.shape(),
            point_index.shape()
        )));
    }
    let cams: Vec<[f64; CAMERA_SIZE]> = cameras
        .as_array()
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect();
    let index = |name: &str, i: usize, v: i64| {
        usize::try_from(v).map_err(|_| {
            PyValueError::new_err(format!("{name}[{i}] is {v}: indices are non-negative"))
        })
    };
    let mut observations = Vec::with_capacity(no[0]);
    let (ci, pi) = (camera_index.as_array(), point_index.as_array());
    for (i, uv) in pixels.as_array().rows().into_iter().enumerate() {
        observations.push(BalObservation {
            camera: index("camera_index", i, ci[i])?,
            point: index("point_index", i, pi[i])?,
            xy: [uv[0], uv[1]],
        });
    }
    let bal = BalProblem::try_new(cams, points("points", &points_)?, observations)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let load_seconds = start.elapsed().as_secs_f64();
    let outcome = py
        .detach(|| bal::adjust(&args, bal, load_seconds))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    let json = bal::json(&outcome, total).to_string();
    let summary = bal::human(&outcome, total);
    let (cameras, points) = (outcome.bal.cameras, outcome.bal.points);
    Ok((
        json,
        summary,
        matrix(py, cameras.into_iter().flatten().collect(), CAMERA_SIZE)?,
        matrix(py, points.into_iter().flatten().collect(), 3)?,
    ))
}

/// `nlls fit KIND <arrays> WORDS…`'s options.
fn args(kind: &str, words: Vec<String>) -> PyResult<FitArgs> {
    let mut argv = vec![kind.to_string(), "<arrays>".to_string()];
    argv.extend(words);
    parse_fit_args(argv).map_err(to_py_err)
}

/// The starting guess from its JSON text.
fn guess(init: Option<String>) -> PyResult<Option<InitFile>> {
    init.map(|text| InitFile::from_json(&text, "init"))
        .transpose()
        .map_err(to_py_err)
}

/// Parses the options, fits without the GIL, and renders the outcome as the CLI does.
fn run<M: Module>(
    py: Python<'_>,
    kind: &str,
    data: Result<M, DataError>,
    start: Instant,
    words: Vec<String>,
    init: Option<String>,
) -> PyResult<FitReturn> {
    let data = data.map_err(|e| PyValueError::new_err(e.to_string()))?;
    let load_seconds = start.elapsed().as_secs_f64();
    let args = args(kind, words)?;
    let init = guess(init)?;
    let quiet = args.quiet;
    let outcome = py
        .detach(|| fit_rows(&args, &data, init.as_ref(), load_seconds, quiet))
        .map_err(to_py_err)?;
    let total = start.elapsed().as_secs_f64();
    let json = output::json(&outcome, total).to_string();
    let summary = output::human(&outcome, total);
    Ok((json, summary))
}
