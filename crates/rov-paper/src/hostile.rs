//! A randomised campaign of hostile vehicle and settings files (issue #28): mutations of the
//! two shipped vehicle files (the paper's 5-DOF ROV and the BlueROV2 Heavy), each taken as
//! a user would take it: read, designed, flown on a short helix with LMPC + ENMPC. Every
//! file ends in one counted outcome; the campaign's claims are 0 panics, 0 accepted files
//! whose run failed every solve, 0 files refused without a field, and (by finishing) no
//! hang.
//!
//! The mutations act on the parsed TOML tree, 1 to 3 per file: a number replaced by a
//! special value (0, -0, negative, +-inf, NaN, the largest and smallest doubles, a
//! subnormal) or scaled by 10^k (k in -12..=12) to cross the plausibility bounds, an array
//! lengthened (a number, a string or a nested array appended), shortened or emptied, a
//! value's type changed (string, boolean, table, array), a key removed or an unknown key
//! added. Half of them target the `[controller]` table (the settings), half the rest of the
//! file (model and thrusters). File i is drawn from seed + i alone: replayable by index.

use control_core::rng::SplitMix64;
use dual_loop::config::{ConfigError, VehicleFile};
use dual_loop::{DualLoopDesign, Helix, Outer, PathMission};
use nalgebra::SVector;
use rov_model::FossenModel;
use toml::Value;

/// The paper's 5-DOF ROV file as shipped.
pub const PAPER_FILE: &str = include_str!("../../../examples/vehicles/paper_rov.toml");

/// The outcome classes, in the order the summary counts them.
const CLASSES: [&str; 7] = [
    "accepted and tracked",
    "refused when read, naming the field",
    "refused by the design, naming the field",
    "failed at run time with a named cause",
    "refused without a field",
    "accepted and failed every solve",
    "panicked",
];

/// How one hostile file ended.
#[derive(Debug, Clone, PartialEq)]
pub enum FileOutcome {
    /// Read, designed and flown: the run returned `Ok` (at most the settings' share of
    /// failed solves).
    Tracked {
        /// Failed solves in the run.
        failures: usize,
        /// Samples run.
        samples: usize,
    },
    /// Refused when read or validated, naming the field (its path in the file).
    RefusedAtRead {
        /// The field.
        field: String,
    },
    /// Refused by the design (synthesis or design-time checks), naming the field.
    RefusedAtDesign {
        /// The field (or fields) named.
        field: String,
    },
    /// A refusal that named no field (a defect if it is not about the whole file).
    RefusedWithoutField {
        /// The message.
        message: String,
    },
    /// Designed, then the run stopped or failed with a named cause.
    FailedAtRun {
        /// The error's kind (its variant).
        cause: String,
        /// The message.
        message: String,
    },
    /// The run returned `Ok` while every solve failed (a defect).
    AcceptedFailedEverySolve,
    /// A panic (a defect).
    Panicked {
        /// The panic message.
        message: String,
    },
}

impl FileOutcome {
    /// A short class name for the counts.
    pub fn class(&self) -> &'static str {
        CLASSES[match self {
            Self::Tracked { .. } => 0,
            Self::RefusedAtRead { .. } => 1,
            Self::RefusedAtDesign { .. } => 2,
            Self::FailedAtRun { .. } => 3,
            Self::RefusedWithoutField { .. } => 4,
            Self::AcceptedFailedEverySolve => 5,
            Self::Panicked { .. } => 6,
        }]
    }

    /// Whether the outcome is a defect the campaign must not have.
    pub fn is_defect(&self) -> bool {
        matches!(
            self,
            Self::RefusedWithoutField { .. }
                | Self::AcceptedFailedEverySolve
                | Self::Panicked { .. }
        )
    }
}

/// One hostile file and its outcome.
#[derive(Debug, Clone)]
pub struct HostileFile {
    /// Index in the campaign (the file is drawn from seed + index).
    pub index: usize,
    /// Which shipped file was mutated: `"paper_rov"` or `"bluerov2_heavy"`.
    pub base: &'static str,
    /// The mutations applied, in order (e.g. `scale 1e9 at six_dof.mass`).
    pub mutations: Vec<String>,
    /// The file's text.
    pub text: String,
    /// The outcome.
    pub outcome: FileOutcome,
    /// Wall time of the whole file (read, design, run), s.
    pub seconds: f64,
}

/// Samples flown per accepted file.
pub const RUN_SAMPLES: usize = 40;

/// Draws file `index` of a campaign with base seed `seed` and runs it.
pub fn run_file(seed: u64, index: usize) -> HostileFile {
    let mut rng = SplitMix64::new(seed.wrapping_add(index as u64));
    let (base, shipped) = if rng.below(2) == 0 {
        ("paper_rov", PAPER_FILE)
    } else {
        ("bluerov2_heavy", crate::bluerov2::VEHICLE_FILE)
    };
    let mut tree: Value = shipped
        .parse::<toml::Table>()
        .map(Value::Table)
        .unwrap_or_else(|e| unreachable!("the shipped files are valid TOML: {e}"));
    let mut mutations = Vec::new();
    for _ in 0..1 + rng.below(3) {
        mutations.push(mutate(&mut tree, &mut rng));
    }
    // TOML has no form for some trees (a table after plain values is reordered, never
    // refused); a tree that does not serialise is itself a mutation outcome to report.
    let text = toml::to_string(&tree).unwrap_or_else(|e| format!("# not serialisable: {e}\n"));
    let start = std::time::Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| fly(&text)))
        .unwrap_or_else(|p| FileOutcome::Panicked {
            message: crate::campaign::panic_message(p.as_ref()),
        });
    HostileFile {
        index,
        base,
        mutations,
        text,
        outcome,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// A file error as a refusal: with its field (`named` builds the outcome), or without.
fn refusal(e: &ConfigError, named: fn(String) -> FileOutcome) -> FileOutcome {
    if e.field().is_empty() {
        FileOutcome::RefusedWithoutField {
            message: e.to_string(),
        }
    } else {
        named(e.field().to_string())
    }
}

fn refused_at_read(e: &ConfigError) -> FileOutcome {
    refusal(e, |field| FileOutcome::RefusedAtRead { field })
}

/// Reads, designs and flies one file as a user would.
fn fly(text: &str) -> FileOutcome {
    let file = match VehicleFile::from_toml(text) {
        Ok(f) => f,
        Err(e) => return refused_at_read(&e),
    };
    if file.five_dof.is_some() {
        if let Err(e) = file.five_dof_vehicle() {
            return refused_at_read(&e);
        }
        match file.five_dof_design::<6>() {
            Ok(d) => run_design(&d),
            Err(e) => design_refusal(e),
        }
    } else {
        if let Err(e) = file.six_dof_vehicle() {
            return refused_at_read(&e);
        }
        match file.six_dof_design::<8>() {
            Ok(d) => run_design(&d),
            Err(e) => design_refusal(e),
        }
    }
}

fn design_refusal(e: dual_loop::Error) -> FileOutcome {
    match e {
        dual_loop::Error::Config(c) => refusal(&c, |field| FileOutcome::RefusedAtDesign { field }),
        other => FileOutcome::RefusedWithoutField {
            message: other.to_string(),
        },
    }
}

/// A 1 m helix at 0.05 rad/s from 0.5 m off its start, still water, LMPC + ENMPC.
fn run_design<V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
) -> FileOutcome
where
    V: FossenModel<N> + Clone + Send + Sync + 'static,
    nalgebra::Const<N>: rov_model::StateSize<NX>,
{
    let helix = Helix {
        ax: 1.0,
        wx: 0.05,
        ay: 1.0,
        wy: 0.05,
        vz: 0.01,
    };
    let dofs = design.vehicle().dofs();
    let mut start = SVector::<f64, N>::zeros();
    dofs.set_position(start.as_mut_slice(), [0.5, 0.5, 0.0]);
    let mission = match PathMission::builder("hostile", design.vehicle().clone(), helix)
        .start(start)
        .sample_time(design.settings().sample_time)
        .samples(RUN_SAMPLES)
        .build()
    {
        Ok(m) => m,
        Err(e) => return design_refusal(e),
    };
    let mut policy = match design.enmpc_loop(Outer::Lmpc) {
        Ok(p) => p,
        Err(e) => {
            return FileOutcome::FailedAtRun {
                cause: variant(&e),
                message: e.to_string(),
            };
        }
    };
    match design.run(&mission, &mut policy) {
        Ok(r) => {
            let failures = r.trace.failures.len();
            let samples = r.samples();
            if samples > 0 && failures >= samples {
                FileOutcome::AcceptedFailedEverySolve
            } else {
                FileOutcome::Tracked { failures, samples }
            }
        }
        Err(e) => FileOutcome::FailedAtRun {
            cause: variant(&e),
            message: e.to_string(),
        },
    }
}

/// The error's variant name (the text before the first `(` or `{` of its Debug form).
fn variant(e: &dual_loop::Error) -> String {
    let d = format!("{e:?}");
    d.split(['(', '{', ' ']).next().unwrap_or("").to_string()
}

/// The special and boundary values a number is replaced with.
const SPECIAL: [f64; 12] = [
    0.0,
    -0.0,
    -1.0,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    f64::MAX,
    f64::MIN_POSITIVE,
    5e-324,
    1e-300,
    1e300,
    -1e300,
];

/// Every path to a value in the tree (tables and arrays included), with its dotted name.
fn paths(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push(p.clone());
                paths(x, &p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let p = format!("{prefix}[{i}]");
                out.push(p.clone());
                paths(x, &p, out);
            }
        }
        _ => {}
    }
}

/// The value at a path produced by [`paths`].
fn at<'a>(v: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    let mut cur = v;
    for part in path.split('.') {
        let (key, idx) = match part.find('[') {
            Some(i) => (&part[..i], Some(&part[i..])),
            None => (part, None),
        };
        cur = cur.as_table_mut()?.get_mut(key)?;
        if let Some(idx) = idx {
            for n in idx.split(['[', ']']).filter(|s| !s.is_empty()) {
                cur = cur.as_array_mut()?.get_mut(n.parse::<usize>().ok()?)?;
            }
        }
    }
    Some(cur)
}

/// One mutation; returns its description.
fn mutate(tree: &mut Value, rng: &mut SplitMix64) -> String {
    let mut all = Vec::new();
    paths(tree, "", &mut all);
    // Half of the mutations on the settings, half on the rest.
    let settings = rng.below(2) == 0;
    let pool: Vec<&String> = all
        .iter()
        .filter(|p| p.starts_with("controller") == settings)
        .collect();
    let pool = if pool.is_empty() {
        all.iter().collect()
    } else {
        pool
    };
    let path = pool[rng.below(pool.len())].clone();
    let Some(target) = at(tree, &path) else {
        return format!("none (no value at {path})");
    };
    match rng.below(10) {
        // Special values on numbers (and on anything else: a type change).
        0 | 1 => {
            let v = SPECIAL[rng.below(SPECIAL.len())];
            *target = Value::Float(v);
            format!("special {v:e} at {path}")
        }
        // Magnitudes across the bounds.
        2..=4 => match target {
            Value::Float(x) => {
                let k = rng.below(25) as i32 - 12;
                *x *= 10f64.powi(k);
                format!("scale 1e{k} at {path}")
            }
            Value::Integer(i) => {
                let choices = [0i64, -1, 1, 2, *i * 10, *i * 1000, i64::MAX, i64::MIN];
                let c = choices[rng.below(choices.len())];
                *i = c;
                format!("integer {c} at {path}")
            }
            _ => {
                let v = rng.uniform_in(-1e3, 1e3);
                *target = Value::Float(v);
                format!("number {v} in place of a non-number at {path}")
            }
        },
        // Array lengths.
        5 | 6 => match target {
            Value::Array(a) => match rng.below(5) {
                0 => {
                    a.push(Value::Float(999.0));
                    format!("extra number at {path}")
                }
                1 => {
                    a.push(Value::String("junk".into()));
                    format!("extra string at {path}")
                }
                2 => {
                    a.push(Value::Array(vec![Value::Float(1.0)]));
                    format!("extra nested array at {path}")
                }
                3 => {
                    a.pop();
                    format!("last entry removed at {path}")
                }
                _ => {
                    a.clear();
                    format!("emptied {path}")
                }
            },
            other => {
                *other = Value::Array(vec![other.clone(), other.clone()]);
                format!("scalar turned into an array at {path}")
            }
        },
        // Types.
        7 => {
            let (v, what) = match rng.below(4) {
                0 => (Value::String("1.0".into()), "string"),
                1 => (Value::Boolean(true), "boolean"),
                2 => (Value::Table(toml::Table::new()), "empty table"),
                _ => (Value::Array(Vec::new()), "empty array"),
            };
            *target = v;
            format!("{what} at {path}")
        }
        // Keys.
        _ => {
            let (parent, key) = match path.rfind('.') {
                Some(i) if !path[i + 1..].contains('[') => (&path[..i], &path[i + 1..]),
                None if !path.contains('[') => ("", path.as_str()),
                _ => return format!("none (array element {path} has no key)"),
            };
            let table = if parent.is_empty() {
                tree.as_table_mut()
            } else {
                at(tree, parent).and_then(Value::as_table_mut)
            };
            let Some(table) = table else {
                return format!("none (no table at {parent})");
            };
            if rng.below(2) == 0 {
                table.remove(key);
                format!("key {path} removed")
            } else {
                table.insert(format!("{key}_typo"), Value::Float(1.0));
                format!("unknown key {path}_typo added")
            }
        }
    }
}

/// Counts by outcome class, in a fixed order, and the defects found.
#[derive(Debug, Clone, Default)]
pub struct HostileSummary {
    /// Files run.
    pub files: usize,
    /// (class, count) for every class, fixed order.
    pub counts: Vec<(&'static str, usize)>,
    /// The defect files (panics, refusals without a field, runs that failed every solve).
    pub defects: Vec<HostileFile>,
    /// The slowest file, s.
    pub slowest: f64,
    /// Most frequent named fields of the refusals, with counts (top 15).
    pub top_fields: Vec<(String, usize)>,
    /// Causes of the run-time failures, with counts.
    pub run_causes: Vec<(String, usize)>,
}

/// Runs files `0..files` of the campaign with base seed `seed` on `threads` threads, in
/// index order. The library's panics are caught per file and counted (a caller that
/// expects many can silence the panic hook meanwhile; the panic hook is process-wide, so
/// this function leaves it alone).
///
/// # Errors
/// [`crate::PaperError::Setup`] when the thread pool cannot be built.
pub fn run_files(
    seed: u64,
    files: usize,
    threads: usize,
) -> Result<Vec<HostileFile>, crate::PaperError> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| crate::PaperError::Setup(format!("thread pool: {e}")))?;
    Ok(pool.install(|| {
        (0..files)
            .into_par_iter()
            .map(|i| run_file(seed, i))
            .collect()
    }))
}

/// One CSV row per file: index, base, mutations, outcome class, its detail (field, cause
/// or message), seconds.
///
/// # Errors
/// [`crate::PaperError::Io`] from the CSV writer.
pub fn csv(results: &[HostileFile]) -> Result<String, crate::PaperError> {
    let io = |e: &dyn std::fmt::Display| crate::PaperError::Io(e.to_string());
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["index", "base", "mutations", "outcome", "detail", "seconds"])
        .map_err(|e| io(&e))?;
    for r in results {
        let detail = match &r.outcome {
            FileOutcome::Tracked { failures, samples } => format!("{failures}/{samples} failed"),
            FileOutcome::RefusedAtRead { field } | FileOutcome::RefusedAtDesign { field } => {
                field.clone()
            }
            FileOutcome::RefusedWithoutField { message } | FileOutcome::Panicked { message } => {
                message.clone()
            }
            FileOutcome::FailedAtRun { cause, message } => format!("{cause}: {message}"),
            FileOutcome::AcceptedFailedEverySolve => String::new(),
        };
        w.write_record([
            r.index.to_string(),
            r.base.to_string(),
            r.mutations.join("; "),
            r.outcome.class().to_string(),
            detail,
            format!("{:.4}", r.seconds),
        ])
        .map_err(|e| io(&e))?;
    }
    let bytes = w.into_inner().map_err(|e| io(&e))?;
    String::from_utf8(bytes).map_err(|e| io(&e))
}

/// Counts the outcomes of a set of files.
pub fn summarise(results: &[HostileFile]) -> HostileSummary {
    let mut counts: Vec<(&'static str, usize)> = CLASSES.iter().map(|c| (*c, 0)).collect();
    let mut fields = std::collections::BTreeMap::<String, usize>::new();
    let mut causes = std::collections::BTreeMap::<String, usize>::new();
    for r in results {
        if let Some(c) = counts.iter_mut().find(|c| c.0 == r.outcome.class()) {
            c.1 += 1;
        }
        match &r.outcome {
            FileOutcome::RefusedAtRead { field } | FileOutcome::RefusedAtDesign { field } => {
                // Array indices folded: inertia[3] counts as inertia.
                let f: String = field.split('[').next().unwrap_or(field).to_string();
                *fields.entry(f).or_default() += 1;
            }
            FileOutcome::FailedAtRun { cause, .. } => {
                *causes.entry(cause.clone()).or_default() += 1
            }
            _ => {}
        }
    }
    let mut top_fields: Vec<(String, usize)> = fields.into_iter().collect();
    top_fields.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    top_fields.truncate(15);
    HostileSummary {
        files: results.len(),
        counts,
        defects: results
            .iter()
            .filter(|r| r.outcome.is_defect())
            .cloned()
            .collect(),
        slowest: results.iter().map(|r| r.seconds).fold(0.0, f64::max),
        top_fields,
        run_causes: causes.into_iter().collect(),
    }
}

impl std::fmt::Display for HostileSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "| outcome | files |")?;
        writeln!(f, "|---|---|")?;
        for (c, n) in &self.counts {
            writeln!(f, "| {c} | {n} |")?;
        }
        writeln!(f, "| all | {} |", self.files)?;
        writeln!(f)?;
        writeln!(f, "Most named fields of the refusals:")?;
        for (field, n) in &self.top_fields {
            writeln!(f, "- `{field}`: {n}")?;
        }
        writeln!(f, "Run-time causes:")?;
        for (cause, n) in &self.run_causes {
            writeln!(f, "- {cause}: {n}")?;
        }
        writeln!(f, "Slowest file: {:.3} s", self.slowest)?;
        for d in &self.defects {
            writeln!(
                f,
                "DEFECT file {} ({}; {}): {:?}",
                d.index,
                d.base,
                d.mutations.join("; "),
                d.outcome
            )?;
        }
        Ok(())
    }
}
