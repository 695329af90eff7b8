//! Writes a BAL file with the published files' quirks: points that start behind a camera, far
//! points, two-view points, weakly seen cameras, coordinates in the thousands
//! (`BalProblem::with_quirks`), beside its truth and a JSON summary.
//!
//! ```sh
//! cargo run --release --example make_bal -- --cameras 49 --points 7776 --seed 1 --out /tmp/bal
//! ```
//!
//! writes `bal_quirks_c49_p7776_s1.txt` (the start), `….truth.txt` (the same observations at
//! the true parameters) and `….json` (sizes, the quirks, the observations behind a camera at
//! the start, the cost at the truth and at the start). `--clean` leaves the quirks out. Same
//! arguments, same bytes.

use nlls::problems::bundle_adjustment::{BalProblem, Quirks};
use std::path::PathBuf;

fn main() {
    if let Err(e) = run() {
        eprintln!("make_bal: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let (mut cameras, mut points, mut track, mut noise, mut seed) = (49, 7776, 4, 0.5, 1);
    let mut out = PathBuf::from(".");
    let mut clean = false;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        if flag == "--clean" {
            clean = true;
            continue;
        }
        let value = args.next().ok_or(format!("{flag} needs a value"))?;
        let bad = || format!("{flag} {value}: not a number");
        match flag.as_str() {
            "--cameras" => cameras = value.parse().map_err(|_| bad())?,
            "--points" => points = value.parse().map_err(|_| bad())?,
            "--track" => track = value.parse().map_err(|_| bad())?,
            "--noise" => noise = value.parse().map_err(|_| bad())?,
            "--seed" => seed = value.parse().map_err(|_| bad())?,
            "--out" => out = PathBuf::from(&value),
            _ => {
                return Err(format!(
                    "unknown flag {flag} (--cameras --points --track --noise --seed --out --clean)"
                ));
            }
        }
    }
    let (truth, start) = BalProblem::synthetic(cameras, points, track, noise, seed);
    let quirks = if clean {
        Quirks::none()
    } else {
        Quirks::published(points)
    };
    let (truth, start) = BalProblem::with_quirks(&truth, &start, &quirks, noise, seed);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let stem = format!(
        "bal_{}c{cameras}_p{points}_s{seed}",
        if clean { "" } else { "quirks_" }
    );
    let write = |p: &BalProblem, name: String| {
        let path = out.join(name);
        p.write(&path)
            .map_err(|e| format!("{}: {e}", path.display()))
    };
    write(&start, format!("{stem}.txt"))?;
    write(&truth, format!("{stem}.truth.txt"))?;
    let behind = start.behind_cameras();
    let cost = |p: &BalProblem| p.cost().map_err(|e| e.to_string());
    let json = format!(
        "{{\"cameras\": {}, \"points\": {}, \"observations\": {}, \"noise_px\": {noise}, \
         \"seed\": {seed}, \"quirks\": {{\"behind\": {}, \"far\": {}, \"two_view\": {}, \
         \"weak_cameras\": {}, \"scale\": {}, \"offset\": {:?}}}, \
         \"behind_at_start\": {}, \"cost_at_truth\": {}, \"cost_at_start\": {}}}\n",
        start.cameras.len(),
        start.points.len(),
        start.observations.len(),
        quirks.behind,
        quirks.far,
        quirks.two_view,
        quirks.weak_cameras,
        quirks.scale,
        quirks.offset,
        behind.count,
        cost(&truth)?,
        cost(&start)?,
    );
    let path = out.join(format!("{stem}.json"));
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    println!("{}", out.join(format!("{stem}.txt")).display());
    Ok(())
}
