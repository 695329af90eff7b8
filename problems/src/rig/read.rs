//! Reading and checking rig corners (`instant,camera,x,y,z,u,v`).

use super::{RigCorner, RigData};
use crate::camera::read::group_named;
use crate::io::{DataError, for_each_part, open};
use std::collections::BTreeMap;
use std::path::Path;

/// The most cameras a rig may have (a guard against a mistyped index allocating millions).
pub const MAX_CAMERAS: usize = 256;

/// Largest instant id: ids are stored exactly as integers in `f64`.
const MAX_INSTANT_ID: f64 = 9_007_199_254_740_992.0;

/// One row as read: instant id, camera index, target point, pixel, its line.
pub(super) type Row = (u64, usize, [f64; 3], [f64; 2], Option<usize>);

impl RigData {
    /// The columns of the `rig` kind.
    pub const COLUMNS: [&'static str; 7] = ["instant", "camera", "x", "y", "z", "u", "v"];

    /// Reads a rig file (`instant,camera,x,y,z,u,v`, one row per corner); errors name the file
    /// and line.
    pub fn from_csv(path: &Path) -> Result<Self, DataError> {
        let (file, name) = open(path)?;
        Self::from_reader(file, &name)
    }

    /// Reads the rig CSV format from any reader; `name` names it in errors.
    pub fn from_reader<R: std::io::Read>(reader: R, name: &str) -> Result<Self, DataError> {
        let mut rows = Vec::new();
        let convert = |r: [f64; 7], line: usize| -> Result<Row, String> {
            let (i, c) = (r[0], r[1]);
            if !(i >= 0.0 && i.fract() == 0.0 && i <= MAX_INSTANT_ID) {
                return Err(format!("instant {i} is not a non-negative integer"));
            }
            if !(c >= 0.0 && c.fract() == 0.0) {
                return Err(format!("camera {c} is not a non-negative integer"));
            }
            if c >= MAX_CAMERAS as f64 {
                return Err(format!(
                    "camera {c}: a rig has at most {MAX_CAMERAS} cameras, numbered from 0"
                ));
            }
            Ok((
                i as u64,
                c as usize,
                [r[2], r[3], r[4]],
                [r[5], r[6]],
                Some(line),
            ))
        };
        for_each_part(reader, name, Self::COLUMNS, convert, |part| {
            rows.extend(part)
        })?;
        group(rows, Some(name))
    }
}

/// Groups rows by camera and instant and checks each camera's views as a camera
/// calibration's (at least 4 corners, spanning a plane).
pub(super) fn group(rows: Vec<Row>, file: Option<&str>) -> Result<RigData, DataError> {
    let at = |line: Option<usize>, msg: String| {
        let mut e = DataError::new(msg);
        e.file = file.map(str::to_string);
        e.line = line;
        e
    };
    if rows.is_empty() {
        return Err(at(None, "no corners".into()));
    }
    if let Some(&(_, c, _, _, line)) = rows.iter().find(|r| r.1 >= MAX_CAMERAS) {
        return Err(at(
            line,
            format!("camera {c}: a rig has at most {MAX_CAMERAS} cameras"),
        ));
    }
    let num_cameras = rows.iter().map(|r| r.1).max().map_or(0, |m| m + 1);
    let mut by_camera: Vec<Vec<usize>> = vec![Vec::new(); num_cameras];
    let mut instants: BTreeMap<u64, usize> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        by_camera[r.1].push(i);
        instants.insert(r.0, 0);
    }
    if let Some(missing) = by_camera.iter().position(Vec::is_empty) {
        let last = rows
            .iter()
            .find(|r| r.1 == num_cameras - 1)
            .and_then(|r| r.4);
        return Err(at(
            last,
            format!(
                "camera {missing} has no corners: cameras are numbered 0 to N − 1 (camera 0 is \
                 the rig's frame), and this file has camera {}",
                num_cameras - 1
            ),
        ));
    }
    for (k, v) in instants.values_mut().enumerate() {
        *v = k;
    }
    let instant_ids: Vec<u64> = instants.keys().copied().collect();
    let corners: Vec<RigCorner> = rows
        .iter()
        .map(|&(i, c, t_p, uv, _)| RigCorner {
            instant: instants[&i],
            camera: c,
            t_p,
            uv,
        })
        .collect();
    let mut cameras = Vec::with_capacity(num_cameras);
    let first_lines = by_camera.iter().map(|mine| rows[mine[0]].4).collect();
    for (k, mine) in by_camera.into_iter().enumerate() {
        let data = group_named(
            mine.iter().map(|&i| {
                let (id, _, t_p, uv, line) = rows[i];
                (id, t_p, uv, line)
            }),
            file,
            &|id| format!("instant {id} of camera {k}"),
        )?;
        let view_instants = data.view_ids().iter().map(|id| instants[id]).collect();
        cameras.push(super::CameraRows {
            data,
            rows: mine,
            instants: view_instants,
        });
    }
    Ok(RigData {
        corners,
        instant_ids,
        cameras,
        first_lines,
        file: file.map(str::to_string),
    })
}
