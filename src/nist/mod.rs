//! The NIST StRD nonlinear-regression suite: read the 27 datasets, solve each from both
//! starting points, and score the answers by their log relative error (LRE).

mod dataset;
mod models;

pub use dataset::{Dataset, DatasetError, lre};
pub use models::{Model, NistProblem};

use nlls_solvers::{Method, Options, Solver};
use std::path::Path;

/// NIST's own order: lower, average, then higher difficulty.
pub const ORDER: [&str; 27] = [
    "Misra1a", "Chwirut2", "Chwirut1", "Lanczos3", "Gauss1", "Gauss2", "DanWood", "Misra1b",
    "Kirby2", "Hahn1", "Nelson", "MGH17", "Lanczos1", "Lanczos2", "Gauss3", "Misra1c", "Misra1d",
    "Roszman1", "ENSO", "MGH09", "Thurber", "BoxBOD", "Rat42", "MGH10", "Eckerle4", "Rat43",
    "Bennett5",
];

/// One problem solved from one start.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(serde::Serialize))]
pub struct Case {
    /// Dataset name.
    pub problem: String,
    /// `Lower`, `Average` or `Higher`.
    pub difficulty: String,
    /// 1 or 2.
    pub start: usize,
    /// The estimate.
    pub params: Vec<f64>,
    /// Log relative error against the certified values (0 to 11).
    pub lre: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// Residual sum of squares at the estimate.
    pub rss: f64,
    /// Certified residual sum of squares.
    pub certified_rss: f64,
    /// Why the solver stopped (or the error).
    pub termination: String,
    /// Whether the solver reported a usable solution.
    pub usable: bool,
    /// Standard errors of the estimate, if the covariance exists.
    pub std_errors: Option<Vec<f64>>,
    /// Certified standard deviations.
    pub certified_std: Vec<f64>,
    /// The solver's changes of strategy (a damping switch, a restart), one line each.
    pub events: Vec<String>,
}

/// Counts over a set of cases.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(serde::Serialize))]
pub struct Summary {
    /// Cases with LRE ≥ 4.
    pub lre4: usize,
    /// Cases with LRE ≥ 6.
    pub lre6: usize,
    /// Mean LRE.
    pub mean_lre: f64,
    /// Number of cases.
    pub cases: usize,
}

impl Summary {
    /// Summarizes `cases`.
    pub fn of(cases: &[Case]) -> Self {
        let n = cases.len();
        Self {
            lre4: cases.iter().filter(|c| c.lre >= 4.0).count(),
            lre6: cases.iter().filter(|c| c.lre >= 6.0).count(),
            mean_lre: if n == 0 {
                0.0
            } else {
                cases.iter().map(|c| c.lre).sum::<f64>() / n as f64
            },
            cases: n,
        }
    }
}

/// Reads every `.dat` file of `dir` whose name is one of the 27, in NIST's order.
pub fn load_dir(dir: &Path) -> Result<Vec<Dataset>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DatasetError {
        file: dir.display().to_string(),
        line: None,
        message: e.to_string(),
    })?;
    let mut sets = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) == Some("dat") {
            sets.push(Dataset::from_file(&path)?);
        }
    }
    sets.retain(|d| Model::from_name(&d.name).is_some());
    sets.sort_by_key(|d| {
        ORDER
            .iter()
            .position(|n| *n == d.name)
            .unwrap_or(usize::MAX)
    });
    Ok(sets)
}

/// The 27 files as bundled in the binary (byte copies of the NIST files in `data/nist/`).
const BUNDLED: [(&str, &str); 27] = [
    ("Misra1a.dat", include_str!("../../data/nist/Misra1a.dat")),
    ("Chwirut2.dat", include_str!("../../data/nist/Chwirut2.dat")),
    ("Chwirut1.dat", include_str!("../../data/nist/Chwirut1.dat")),
    ("Lanczos3.dat", include_str!("../../data/nist/Lanczos3.dat")),
    ("Gauss1.dat", include_str!("../../data/nist/Gauss1.dat")),
    ("Gauss2.dat", include_str!("../../data/nist/Gauss2.dat")),
    ("DanWood.dat", include_str!("../../data/nist/DanWood.dat")),
    ("Misra1b.dat", include_str!("../../data/nist/Misra1b.dat")),
    ("Kirby2.dat", include_str!("../../data/nist/Kirby2.dat")),
    ("Hahn1.dat", include_str!("../../data/nist/Hahn1.dat")),
    ("Nelson.dat", include_str!("../../data/nist/Nelson.dat")),
    ("MGH17.dat", include_str!("../../data/nist/MGH17.dat")),
    ("Lanczos1.dat", include_str!("../../data/nist/Lanczos1.dat")),
    ("Lanczos2.dat", include_str!("../../data/nist/Lanczos2.dat")),
    ("Gauss3.dat", include_str!("../../data/nist/Gauss3.dat")),
    ("Misra1c.dat", include_str!("../../data/nist/Misra1c.dat")),
    ("Misra1d.dat", include_str!("../../data/nist/Misra1d.dat")),
    ("Roszman1.dat", include_str!("../../data/nist/Roszman1.dat")),
    ("ENSO.dat", include_str!("../../data/nist/ENSO.dat")),
    ("MGH09.dat", include_str!("../../data/nist/MGH09.dat")),
    ("Thurber.dat", include_str!("../../data/nist/Thurber.dat")),
    ("BoxBOD.dat", include_str!("../../data/nist/BoxBOD.dat")),
    ("Rat42.dat", include_str!("../../data/nist/Rat42.dat")),
    ("MGH10.dat", include_str!("../../data/nist/MGH10.dat")),
    ("Eckerle4.dat", include_str!("../../data/nist/Eckerle4.dat")),
    ("Rat43.dat", include_str!("../../data/nist/Rat43.dat")),
    ("Bennett5.dat", include_str!("../../data/nist/Bennett5.dat")),
];

/// The 27 datasets bundled in the binary, in NIST's order.
pub fn bundled() -> Vec<Dataset> {
    BUNDLED
        .iter()
        .map(|(file, text)| Dataset::from_text(text, file).expect("the bundled NIST files parse"))
        .collect()
}

/// The options the suite is solved with: tight tolerances, 1000 iterations.
pub fn suite_options() -> Options {
    Options::tight()
}

/// Solves `d` from start `start` (1 or 2).
pub fn solve_case(d: &Dataset, start: usize, method: Method, options: &Options) -> Case {
    let mut case = Case {
        problem: d.name.clone(),
        difficulty: d.difficulty.clone(),
        start,
        params: Vec::new(),
        lre: 0.0,
        iterations: 0,
        rss: f64::NAN,
        certified_rss: d.certified_rss,
        termination: String::new(),
        usable: false,
        std_errors: None,
        certified_std: d.certified_std.clone(),
        events: Vec::new(),
    };
    let Some(problem) = NistProblem::from_dataset(d) else {
        case.termination = format!("unknown dataset {}", d.name);
        return case;
    };
    match method
        .with_options(options.clone())
        .solve(&problem, &d.starts[start - 1])
    {
        Ok(sol) => {
            case.lre = lre(&sol.params, &d.certified);
            case.iterations = sol.report.num_iterations();
            case.rss = 2.0 * sol.report.final_cost;
            case.termination = sol.report.termination.name().to_string();
            case.usable = sol.report.is_usable();
            case.std_errors = sol.covariance.as_ref().map(|c| c.std_errors());
            case.events = sol.report.events.iter().map(|e| e.to_string()).collect();
            case.params = sol.params;
        }
        Err(e) => case.termination = format!("error: {e}"),
    }
    case
}

/// Solves every dataset from both starts.
pub fn solve_all(sets: &[Dataset], method: Method, options: &Options) -> Vec<Case> {
    sets.iter()
        .flat_map(|d| (1..=2).map(move |s| solve_case(d, s, method, options)))
        .collect()
}

/// The human-readable table of `cases` and their summary.
pub fn table(cases: &[Case]) -> String {
    let mut out = format!(
        "{:<10} {:<8} {:>5} {:>6} {:>6} {:>17} {:>17}  {}\n",
        "problem", "level", "start", "LRE", "iter", "RSS", "certified RSS", "termination"
    );
    for c in cases {
        out += &format!(
            "{:<10} {:<8} {:>5} {:>6.2} {:>6} {:>17.10e} {:>17.10e}  {}\n",
            c.problem,
            c.difficulty,
            c.start,
            c.lre,
            c.iterations,
            c.rss,
            c.certified_rss,
            c.termination
        );
    }
    for c in cases {
        for e in &c.events {
            out += &format!("{}/{}: {e}\n", c.problem, c.start);
        }
    }
    let s = Summary::of(cases);
    out += &format!(
        "\n{} cases: {} with LRE >= 4, {} with LRE >= 6, mean LRE {:.2}\n",
        s.cases, s.lre4, s.lre6, s.mean_lre
    );
    out
}
