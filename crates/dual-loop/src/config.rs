//! Vehicles, thruster layouts and controller settings from TOML files.
//!
//! A vehicle file has one model table (`[five_dof]` for the paper's 5-DOF form,
//! [`rov_model::Rov5DofParams`], or `[six_dof]` for the 6-DOF Fossen form,
//! [`rov_model::Rov6DofParams`]), a `[thrusters]` table (geometry or a configuration matrix,
//! with limits) and an optional `[controller]` table ([`ControllerSettings`]; missing keys
//! take the paper's values). `examples/vehicles/` holds the two shipped vehicles.
//!
//! Every problem comes back as a [`ConfigError`] naming the field by its path in the file
//! (`six_dof.mass`, `thrusters.geometry[3].max_thrust`, `controller.inner.force_weight`) and
//! saying what is wrong with it: syntax and type errors (with the line), unknown keys,
//! missing keys, vectors of the wrong length, and values the models reject.
//!
//! Available with the `files` feature (default).
//!
//! ```
//! use dual_loop::config::VehicleFile;
//! let text = include_str!("../tests/data/bluerov2_heavy.toml");
//! let file = VehicleFile::from_toml(text).unwrap();
//! let vehicle = file.six_dof_vehicle().unwrap();
//! let layout = file.thruster_layout::<6, 8>().unwrap();
//! assert_eq!(layout.matrix().ncols(), 8);
//! # let _ = vehicle;
//!
//! // A negative mass is named by its path.
//! let bad = text.replacen("mass = 13.5", "mass = -13.5", 1);
//! let err = VehicleFile::from_toml(&bad).unwrap().six_dof_vehicle().unwrap_err();
//! assert_eq!(err.field(), "six_dof.mass");
//! ```

use crate::vehicle::{DualLoopSettings, MAX_HORIZON, MAX_TERMINAL_DIRECTIONS};
use nalgebra::{SMatrix, SVector};
use rov_alloc::{Dof, Thruster, ThrusterLayout};
use rov_model::{Rov5Dof, Rov5DofParams, Rov6Dof, Rov6DofParams};
use serde::{Deserialize, Serialize};

/// Why a vehicle or settings file could not be used: always names the field (its path in
/// the file, `""` for the whole file) and the problem.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// The text is not valid TOML, or a value has the wrong type, or a key is missing or
    /// unknown.
    #[error("`{field}` (line {line}): {problem}")]
    Parse {
        /// Path of the field in the file (empty when the problem is the file itself).
        field: String,
        /// Line of the problem (1-based; 0 when unknown).
        line: usize,
        /// What is wrong, in the parser's words.
        problem: String,
    },
    /// The value parses but is not admissible.
    #[error("`{field}`: {problem}")]
    Invalid {
        /// Path of the field in the file.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

impl ConfigError {
    /// The field the error is about (its path in the file).
    pub fn field(&self) -> &str {
        match self {
            Self::Io { .. } => "",
            Self::Parse { field, .. } | Self::Invalid { field, .. } => field,
        }
    }

    fn invalid(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// Parses TOML text into `T`, reporting the path of the failing field.
///
/// # Errors
/// [`ConfigError::Parse`] with the field's path, its line and the parser's message.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    let line_of = |span: Option<core::ops::Range<usize>>| {
        span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(0)
    };
    let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::Parse {
        field: String::new(),
        line: line_of(e.span()),
        problem: e.message().to_string(),
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let mut field = if field == "." { String::new() } else { field };
        // serde reports a missing key at its table: name the key itself
        // (`thrusters`, not the whole file; `controller.outer.horizon`, not its table).
        let problem = inner.message().to_string();
        if let Some(key) = problem
            .strip_prefix("missing field `")
            .and_then(|r| r.strip_suffix('`'))
        {
            field = if field.is_empty() {
                key.to_string()
            } else {
                format!("{field}.{key}")
            };
        }
        ConfigError::Parse {
            field,
            line: line_of(inner.span()),
            problem,
        }
    })
}

/// The largest vehicle or settings file read (1 MiB; the shipped ones are under 4 kB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A vehicle or settings file's text: a regular file (a FIFO or a device is refused before
/// it is opened, so nothing blocks), at most [`MAX_FILE_BYTES`], UTF-8.
fn read_file(path: &std::path::Path) -> Result<String, ConfigError> {
    control_core::files::read_text_bounded(path, MAX_FILE_BYTES).map_err(|e| ConfigError::Io {
        path: path.display().to_string(),
        message: e.problem(),
    })
}

/// Reads and parses a TOML file (see [`parse_toml`]).
///
/// # Errors
/// [`ConfigError::Io`] (also for a path that is not a regular file, or a file over
/// [`MAX_FILE_BYTES`]), then those of [`parse_toml`].
pub fn load_toml<T: serde::de::DeserializeOwned>(
    path: impl AsRef<std::path::Path>,
) -> Result<T, ConfigError> {
    parse_toml(&read_file(path.as_ref())?)
}

/// A fixed-size vector from a file's list, checking its length and finiteness.
///
/// # Errors
/// [`ConfigError::Invalid`] naming `field`.
pub fn vector<const N: usize>(field: &str, values: &[f64]) -> Result<SVector<f64, N>, ConfigError> {
    if values.len() != N {
        return Err(ConfigError::invalid(
            field,
            format!("expected {N} values (one per DOF), found {}", values.len()),
        ));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(ConfigError::invalid(
            format!("{field}[{i}]"),
            format!("must be finite, found {}", values[i]),
        ));
    }
    Ok(SVector::from_column_slice(values))
}

/// As [`vector`], every entry also strictly positive (weights of positive definite
/// matrices, limits).
///
/// # Errors
/// [`ConfigError::Invalid`] naming `field` (and the entry).
pub fn positive_vector<const N: usize>(
    field: &str,
    values: &[f64],
) -> Result<SVector<f64, N>, ConfigError> {
    let v = vector::<N>(field, values)?;
    match v.iter().position(|x| *x <= 0.0) {
        Some(i) => Err(ConfigError::invalid(
            format!("{field}[{i}]"),
            format!("must be > 0, found {}", v[i]),
        )),
        None => Ok(v),
    }
}

/// Settings of the outer LMPC (eq. 13-20) for any number of DOFs; lists have one entry per
/// DOF in the vehicle's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OuterSettings {
    /// Horizon (docs/reproduction.md: 10).
    pub horizon: usize,
    /// Diagonal of the pose weight Q_o.
    pub pose_weight: Vec<f64>,
    /// Diagonal of the increment weight R_o.
    pub increment_weight: Vec<f64>,
    /// |dnu_i| <= increment_limit_i per sample (also the DNN's output clip).
    pub increment_limit: Vec<f64>,
    /// |nu_i| <= velocity_limit_i over the horizon.
    pub velocity_limit: Vec<f64>,
}

impl Default for OuterSettings {
    /// The paper's 5-DOF values (those of [`DualLoopSettings::paper`]).
    fn default() -> Self {
        ControllerSettings::default().outer
    }
}

/// Settings of the inner velocity NMPC (eq. 24-30) and its terminal ingredients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InnerSettings {
    /// Horizon N_p = N_c (the paper: 5).
    pub horizon: usize,
    /// RK4 sub-steps per sample of the prediction model (the paper: 1; see
    /// [`DualLoopSettings::inner_substeps`]).
    pub substeps: usize,
    /// Diagonal of the velocity-error weight Q (the paper: 300).
    pub velocity_weight: Vec<f64>,
    /// Diagonal of the force weight R (the paper: 0.01).
    pub force_weight: Vec<f64>,
    /// Directions sampled by the terminal set's nonlinear decrease check.
    pub terminal_directions: usize,
    /// Whether the terminal set { e^T P e <= alpha } is imposed (the penalty P always is).
    pub terminal_constraint: bool,
    /// One Gauss-Newton step per solve from the shifted previous plan (real-time
    /// iteration) instead of SQP iterations to convergence (false, the default).
    /// docs/performance.md compares the two in closed loop.
    pub real_time_iteration: bool,
}

impl Default for InnerSettings {
    /// The paper's values (those of [`DualLoopSettings::paper`]).
    fn default() -> Self {
        ControllerSettings::default().inner
    }
}

/// Settings of the inner loop's velocity-deviation trigger (eq. 35-36).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TriggerSettings {
    /// Threshold sigma on ||nu - nu_d|| over surge, sway and heave (the paper: 0.01).
    pub sigma: f64,
}

impl Default for TriggerSettings {
    /// The paper's threshold (that of [`DualLoopSettings::paper`]).
    fn default() -> Self {
        ControllerSettings::default().trigger
    }
}

/// Everything a dual loop needs besides the vehicle: the sample time and the three
/// layers' settings. `Default` is the paper's 5-DOF configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSettings {
    /// Controller sample time, s (the paper: 0.5).
    pub sample_time: f64,
    /// Outer LMPC.
    pub outer: OuterSettings,
    /// Inner NMPC.
    pub inner: InnerSettings,
    /// Inner-loop trigger.
    pub trigger: TriggerSettings,
}

impl Default for ControllerSettings {
    /// The paper's 5-DOF configuration: the file form of [`DualLoopSettings::paper`], so
    /// that every default has one source.
    fn default() -> Self {
        Self::from(&DualLoopSettings::<5>::paper())
    }
}

impl<const N: usize> From<&DualLoopSettings<N>> for ControllerSettings {
    /// The file form of checked settings (the inverse of [`ControllerSettings::check`] for
    /// the fields a file holds).
    fn from(s: &DualLoopSettings<N>) -> Self {
        let list = |v: &nalgebra::SVector<f64, N>| v.iter().copied().collect::<Vec<f64>>();
        Self {
            sample_time: s.sample_time,
            outer: OuterSettings {
                horizon: s.outer_horizon,
                pose_weight: list(&s.pose_weight),
                increment_weight: list(&s.increment_weight),
                increment_limit: list(&s.increment_limit),
                velocity_limit: list(&s.velocity_limit),
            },
            inner: InnerSettings {
                horizon: s.inner_horizon,
                substeps: s.inner_substeps,
                velocity_weight: list(&s.velocity_weight),
                force_weight: list(&s.force_weight),
                terminal_directions: s.terminal_directions,
                terminal_constraint: s.terminal_constraint.is_some(),
                real_time_iteration: s.inner_mode == mpc_core::SqpMode::RealTimeIteration,
            },
            trigger: TriggerSettings { sigma: s.sigma },
        }
    }
}

impl ControllerSettings {
    /// The paper's settings (the same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Checks the settings for a vehicle with N DOFs: lengths, finiteness, positive
    /// weights and limits, horizons >= 1, sample time > 0, sigma >= 0.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the field by its path under `controller`.
    pub fn check<const N: usize>(&self) -> Result<DualLoopSettings<N>, ConfigError> {
        if !(self.sample_time.is_finite() && self.sample_time > 0.0) {
            return Err(ConfigError::invalid(
                "controller.sample_time",
                format!("must be finite and > 0, found {}", self.sample_time),
            ));
        }
        for (field, h, max) in [
            ("controller.outer.horizon", self.outer.horizon, MAX_HORIZON),
            ("controller.inner.horizon", self.inner.horizon, MAX_HORIZON),
            (
                "controller.inner.terminal_directions",
                self.inner.terminal_directions,
                MAX_TERMINAL_DIRECTIONS,
            ),
        ] {
            if h == 0 || h > max {
                return Err(ConfigError::invalid(
                    field,
                    format!("must be at least 1 and at most {max}, found {h}"),
                ));
            }
        }
        if !(self.trigger.sigma.is_finite() && self.trigger.sigma >= 0.0) {
            return Err(ConfigError::invalid(
                "controller.trigger.sigma",
                format!("must be finite and >= 0, found {}", self.trigger.sigma),
            ));
        }
        let o = &self.outer;
        let i = &self.inner;
        Ok(DualLoopSettings {
            sample_time: self.sample_time,
            outer_horizon: o.horizon,
            pose_weight: positive_vector("controller.outer.pose_weight", &o.pose_weight)?,
            increment_weight: positive_vector(
                "controller.outer.increment_weight",
                &o.increment_weight,
            )?,
            increment_limit: positive_vector(
                "controller.outer.increment_limit",
                &o.increment_limit,
            )?,
            velocity_limit: positive_vector("controller.outer.velocity_limit", &o.velocity_limit)?,
            inner_horizon: i.horizon,
            inner_substeps: i.substeps,
            velocity_weight: positive_vector(
                "controller.inner.velocity_weight",
                &i.velocity_weight,
            )?,
            force_weight: positive_vector("controller.inner.force_weight", &i.force_weight)?,
            terminal_directions: i.terminal_directions,
            terminal_constraint: i
                .terminal_constraint
                .then_some(mpc_core::TerminalLevel::Verified),
            inner_mode: if i.real_time_iteration {
                mpc_core::SqpMode::RealTimeIteration
            } else {
                mpc_core::SqpMode::Full
            },
            sigma: self.trigger.sigma,
            ..DualLoopSettings::default()
        })
        .and_then(|s: DualLoopSettings<N>| {
            // The plausibility bounds and every other rule live in one place,
            // DualLoopSettings::validate; here its field names become file paths.
            s.validate().map(|()| s).map_err(|e| match e {
                crate::Error::InvalidSetting {
                    field,
                    value,
                    reason,
                } => ConfigError::invalid(
                    settings_field_path(field),
                    format!("{reason}, found {value}"),
                ),
                other => ConfigError::invalid("controller", other.to_string()),
            })
        })
    }
}

/// The file path of a [`Rov5DofParams`] field from the model's parameter name (Table 1's
/// symbol).
fn five_dof_field_path(name: &str) -> String {
    const DAMPING: [&str; 5] = ["X_u", "Y_v", "Z_w", "M_q", "N_r"];
    const QUAD: [&str; 5] = ["X_|u|u", "Y_|v|v", "Z_|w|w", "M_|q|q", "N_|r|r"];
    let field = match name {
        "mass m" => "mass",
        "weight W" => "weight",
        "buoyancy B" => "buoyancy",
        "inertia I_y" => "iy",
        "inertia I_z" => "iz",
        "added mass X_u_dot" => "xu_dot",
        "added mass Y_v_dot" => "yv_dot",
        "added mass Z_w_dot" => "zw_dot",
        "added inertia M_q_dot" => "mq_dot",
        "added inertia N_r_dot" => "nr_dot",
        "GM_L" => "gm_l",
        "x_g" => "x_g",
        "z_g" => "z_g",
        other => {
            if let Some(i) = DAMPING.iter().position(|d| *d == other) {
                return format!("five_dof.linear_damping[{i}]");
            }
            if let Some(i) = QUAD.iter().position(|d| *d == other) {
                return format!("five_dof.quadratic_damping[{i}]");
            }
            return "five_dof".into();
        }
    };
    format!("five_dof.{field}")
}

/// The file path of a [`DualLoopSettings`] field.
fn settings_field_path(field: &str) -> String {
    let section = match field {
        "sample_time" => return "controller.sample_time".into(),
        "outer_horizon" => return "controller.outer.horizon".into(),
        "inner_horizon" => return "controller.inner.horizon".into(),
        "inner_substeps" => return "controller.inner.substeps".into(),
        "sigma" => return "controller.trigger.sigma".into(),
        "pose_weight" | "increment_weight" | "increment_limit" | "velocity_limit" => "outer",
        "velocity_weight" | "force_weight" | "terminal_directions" => "inner",
        other => return format!("controller ({other})"),
    };
    format!("controller.{section}.{field}")
}

/// The file fields the design's synthesis depends on, for an error the synthesis found
/// (an unstabilisable linearisation, no positive terminal level): the model, the thrusters
/// (through the polytope), the sample time and the inner weights.
fn design_error(vehicle_section: &str, e: crate::Error) -> crate::Error {
    match e {
        crate::Error::Model(m) => ConfigError::invalid(
            vehicle_section,
            format!("{m} (fields: mass, inertia, added mass, centre of gravity)"),
        )
        .into(),
        crate::Error::Mpc(m) => ConfigError::invalid(
            format!(
                "{vehicle_section}, thrusters, controller.sample_time, \
                 controller.inner.velocity_weight, controller.inner.force_weight"
            ),
            format!("the inner loop's terminal set cannot be synthesised from these fields: {m}"),
        )
        .into(),
        crate::Error::Alloc(a) => ConfigError::invalid("thrusters", a.to_string()).into(),
        crate::Error::Vehicle { quantity, reason } => ConfigError::invalid(
            format!("{vehicle_section}.weight, {vehicle_section}.buoyancy, thrusters"),
            format!("{quantity}: {reason}"),
        )
        .into(),
        // The design check names a settings field: give its path in the file.
        crate::Error::Design { field, reason } => {
            ConfigError::invalid(settings_field_path(field), reason).into()
        }
        other => other,
    }
}

/// The thrusters of a vehicle file: either geometry (positions, directions, limits per
/// thruster) or a configuration matrix with limits. `dofs` names the controlled DOFs in
/// tau's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrusterSpec {
    /// Controlled DOFs in tau's order, e.g. `["Surge", "Sway", "Heave", "Pitch", "Yaw"]`.
    pub dofs: Vec<Dof>,
    /// One entry per thruster: `position`, `direction` (body frame), `min_thrust` (<= 0),
    /// `max_thrust` (>= 0), in m and N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<Vec<Thruster>>,
    /// Configuration matrix B (tau = B f), one row per controlled DOF.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<Vec<Vec<f64>>>,
    /// Lower thrust limits (with `matrix`), N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<Vec<f64>>,
    /// Upper thrust limits (with `matrix`), N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<Vec<f64>>,
}

/// A vehicle file: a model table, the thrusters and the controller settings.
///
/// ```
/// use dual_loop::config::VehicleFile;
/// use dual_loop::DualLoopDesign;
/// // The paper's ROV from its file: the model, the thrusters and the controller settings.
/// let file = VehicleFile::from_toml(include_str!("../tests/data/paper_rov.toml"))?;
/// let design = file.five_dof_design::<6>()?;        // 6 thrusters
/// assert_eq!(design.settings().sample_time, 0.5);
/// // The same design by its parts.
/// let vehicle = file.five_dof_vehicle()?;
/// let layout = file.thruster_layout::<5, 6>()?;
/// # let _: Option<DualLoopDesign<rov_model::Rov5Dof, 5, 10, 6>> = None;
/// # let _ = (vehicle, layout);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// Human-readable name.
    pub name: String,
    /// Where the numbers come from (free text, kept with the file).
    #[serde(default)]
    pub source: String,
    /// The paper's 5-DOF model (surge, sway, heave, pitch, yaw).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub five_dof: Option<Rov5DofParams>,
    /// The 6-DOF Fossen model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub six_dof: Option<Rov6DofParams>,
    /// Thrusters.
    pub thrusters: ThrusterSpec,
    /// Controller settings (missing keys: the paper's values).
    #[serde(default)]
    pub controller: ControllerSettings,
    /// The offset-free loop's estimator (`[estimator]`, missing keys:
    /// [`crate::vehicle::EstimatorSettings::default`]); absent: the file names none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<crate::vehicle::EstimatorSettings>,
}

/// `text` safe to print or write into a report: control characters (including NUL) and the
/// bidirectional-override characters that reorder a terminal line are escaped as `\u{..}`;
/// everything else is kept.
///
/// ```
/// use dual_loop::config::printable;
/// assert_eq!(printable("BlueROV2 Heavy"), "BlueROV2 Heavy");
/// assert_eq!(printable("evil\u{202e}txt.exe\0"), "evil\\u{202e}txt.exe\\u{0}");
/// ```
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            let bidi = matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}');
            if c.is_control() || bidi {
                c.escape_unicode().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

impl VehicleFile {
    /// The file's name, safe to print ([`printable`]).
    pub fn display_name(&self) -> String {
        printable(&self.name)
    }

    /// Parses a vehicle file and checks that it has exactly one model table.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] (see [`parse_toml`]); [`ConfigError::Invalid`] for zero or two
    /// model tables.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let file: Self = parse_toml(text)?;
        match (&file.five_dof, &file.six_dof) {
            (Some(_), Some(_)) => Err(ConfigError::invalid(
                "six_dof",
                "a file describes one vehicle: give either [five_dof] or [six_dof], not both",
            )),
            (None, None) => Err(ConfigError::invalid(
                "six_dof",
                "missing model table: give [five_dof] or [six_dof]",
            )),
            _ => Ok(file),
        }
    }

    /// Reads a vehicle file from disk.
    ///
    /// # Errors
    /// [`ConfigError::Io`] (also for a path that is not a regular file, or a file over
    /// [`MAX_FILE_BYTES`]), then those of [`VehicleFile::from_toml`].
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ConfigError> {
        Self::from_toml(&read_file(path.as_ref())?)
    }

    /// Serialises the file (the inverse of [`VehicleFile::from_toml`]).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] when a value has no TOML form (e.g. a NaN).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(self).map_err(|e| ConfigError::invalid("", e.to_string()))
    }

    /// The 5-DOF vehicle of the file.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming `five_dof` (absent, or rejected by the model with
    /// the model's reason).
    pub fn five_dof_vehicle(&self) -> Result<Rov5Dof, ConfigError> {
        let p = self.five_dof.clone().ok_or_else(|| {
            ConfigError::invalid("five_dof", "this file describes a 6-DOF vehicle")
        })?;
        Rov5Dof::new(p).map_err(|e| match &e {
            rov_model::Error::InvalidParameter { name, .. } => {
                ConfigError::invalid(five_dof_field_path(name), e.to_string())
            }
            _ => ConfigError::invalid(
                "five_dof",
                format!("{e} (fields: mass, iy, iz, the *_dot added masses, x_g, z_g)"),
            ),
        })
    }

    /// The 6-DOF vehicle of the file.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the rejected field (`six_dof.<name>`), or `six_dof`
    /// when the file describes a 5-DOF vehicle.
    pub fn six_dof_vehicle(&self) -> Result<Rov6Dof, ConfigError> {
        let p = self.six_dof.clone().ok_or_else(|| {
            ConfigError::invalid("six_dof", "this file describes a 5-DOF vehicle")
        })?;
        Rov6Dof::new(p).map_err(|e| match e {
            control_core::Error::InvalidParameter {
                what,
                value,
                reason,
            } => ConfigError::invalid(
                format!("six_dof.{what}"),
                format!("{reason}, found {value}"),
            ),
            other => ConfigError::invalid("six_dof", other.to_string()),
        })
    }

    /// The file's `[estimator]` settings, checked (`None` when the file has no such
    /// section).
    ///
    /// ```
    /// use dual_loop::config::VehicleFile;
    /// let text = include_str!("../tests/data/paper_rov.toml");
    /// let with = format!("{text}\n[estimator]\nposition_std = 0.5\ndisturbances = {{ current = \"full\", force = true }}\n");
    /// let s = VehicleFile::from_toml(&with)?.estimator_settings()?.unwrap();
    /// assert_eq!(s.position_std, 0.5);
    /// assert_eq!(s.disturbances.current, rov_model::CurrentStates::Full);
    /// let bad = format!("{text}\n[estimator]\nvelocity_std = -1.0\n");
    /// let err = VehicleFile::from_toml(&bad)?.estimator_settings().unwrap_err();
    /// assert!(err.to_string().contains("estimator.velocity_std"), "{err}");
    /// # Ok::<(), dual_loop::config::ConfigError>(())
    /// ```
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the field (`estimator.<field>`) for a setting that
    /// [`crate::vehicle::EstimatorSettings::validate`] refuses.
    pub fn estimator_settings(
        &self,
    ) -> Result<Option<crate::vehicle::EstimatorSettings>, ConfigError> {
        let Some(s) = self.estimator else {
            return Ok(None);
        };
        s.validate().map_err(|e| match e {
            crate::Error::InvalidSetting {
                field,
                value,
                reason,
            } => ConfigError::invalid(field, format!("{reason}, found {value}")),
            other => ConfigError::invalid("estimator", other.to_string()),
        })?;
        Ok(Some(s))
    }

    /// The dual-loop design of a `[five_dof]` file: its vehicle, its M thrusters and its
    /// controller settings, the terminal set synthesised.
    ///
    /// # Errors
    /// [`crate::Error::Config`] naming the field for any problem of the file, including
    /// the synthesis's failures (an unstabilisable linearisation, no positive terminal
    /// level), which name the fields the synthesis depends on.
    pub fn five_dof_design<const M: usize>(
        &self,
    ) -> Result<crate::DualLoopDesign<Rov5Dof, 5, 10, M>, crate::Error> {
        crate::DualLoopDesign::new(
            self.five_dof_vehicle()?,
            self.thruster_layout::<5, M>()?,
            self.controller.check::<5>()?,
        )
        .map_err(|e| design_error("five_dof", e))
    }

    /// The dual-loop design of a `[six_dof]` file (see [`VehicleFile::five_dof_design`]).
    ///
    /// # Errors
    /// As [`VehicleFile::five_dof_design`].
    pub fn six_dof_design<const M: usize>(
        &self,
    ) -> Result<crate::DualLoopDesign<Rov6Dof, 6, 12, M>, crate::Error> {
        crate::DualLoopDesign::new(
            self.six_dof_vehicle()?,
            self.thruster_layout::<6, M>()?,
            self.controller.check::<6>()?,
        )
        .map_err(|e| design_error("six_dof", e))
    }

    /// The thruster layout for N controlled DOFs and M thrusters.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the field: wrong number of DOFs or thrusters, neither
    /// or both of `geometry` and `matrix`, a matrix with rows of the wrong length, and the
    /// layout's own rejections (invalid limits name the thruster, a rank-deficient layout
    /// names `thrusters`).
    pub fn thruster_layout<const N: usize, const M: usize>(
        &self,
    ) -> Result<ThrusterLayout<N, M>, ConfigError> {
        let t = &self.thrusters;
        let dofs: [Dof; N] = t.dofs.clone().try_into().map_err(|d: Vec<Dof>| {
            ConfigError::invalid(
                "thrusters.dofs",
                format!("expected {N} controlled DOFs, found {}", d.len()),
            )
        })?;
        let layout_error = |e: rov_alloc::Error, field: String| match e {
            rov_alloc::Error::InvalidLimit {
                thruster, reason, ..
            } => ConfigError::invalid(format!("{field}[{thruster}]"), reason),
            rov_alloc::Error::ZeroDirection { thruster } => ConfigError::invalid(
                format!("{field}[{thruster}].direction"),
                "direction vector has zero length",
            ),
            other => ConfigError::invalid("thrusters", other.to_string()),
        };
        match (&t.geometry, &t.matrix) {
            (Some(g), None) => {
                let thrusters: [Thruster; M] = g.clone().try_into().map_err(|g: Vec<_>| {
                    ConfigError::invalid(
                        "thrusters.geometry",
                        format!("expected {M} thrusters, found {}", g.len()),
                    )
                })?;
                ThrusterLayout::from_geometry(&thrusters, dofs)
                    .map_err(|e| layout_error(e, "thrusters.geometry".into()))
            }
            (None, Some(rows)) => {
                if rows.len() != N {
                    return Err(ConfigError::invalid(
                        "thrusters.matrix",
                        format!("expected {N} rows (one per DOF), found {}", rows.len()),
                    ));
                }
                let mut b = SMatrix::<f64, N, M>::zeros();
                for (r, row) in rows.iter().enumerate() {
                    let v = vector::<M>(&format!("thrusters.matrix[{r}]"), row)?;
                    b.set_row(r, &v.transpose());
                }
                let limits = |field: &str, v: &Option<Vec<f64>>| match v {
                    Some(v) => vector::<M>(field, v),
                    None => Err(ConfigError::invalid(field, "required with `matrix`")),
                };
                let lower = limits("thrusters.lower", &t.lower)?;
                let upper = limits("thrusters.upper", &t.upper)?;
                ThrusterLayout::from_matrix(b, lower, upper, dofs).map_err(|e| match e {
                    // Name the bound that is wrong, not always `upper`.
                    rov_alloc::Error::InvalidLimit {
                        thruster,
                        lower,
                        upper,
                        reason,
                    } => {
                        let max = rov_alloc::MAX_THRUST;
                        let bad_lower = !lower.is_finite() || lower > 0.0 || lower < -max;
                        let bad_upper = !upper.is_finite() || upper < 0.0 || upper > max;
                        let field = match (bad_lower, bad_upper) {
                            (true, false) => format!("thrusters.lower[{thruster}]"),
                            (false, true) => format!("thrusters.upper[{thruster}]"),
                            _ => {
                                format!("thrusters.lower[{thruster}], thrusters.upper[{thruster}]")
                            }
                        };
                        ConfigError::invalid(field, format!("{reason}, found [{lower}, {upper}]"))
                    }
                    other => layout_error(other, "thrusters".into()),
                })
            }
            (Some(_), Some(_)) => Err(ConfigError::invalid(
                "thrusters",
                "give either `geometry` or `matrix`, not both",
            )),
            (None, None) => Err(ConfigError::invalid(
                "thrusters",
                "missing `geometry` (per-thruster positions) or `matrix` (B with limits)",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthesis_failures_name_the_fields_they_depend_on() {
        let e = design_error(
            "five_dof",
            crate::Error::Mpc(mpc_core::Error::Unstabilisable {
                re: 1.2,
                im: 0.0,
                modulus: 1.2,
            }),
        );
        match &e {
            crate::Error::Config(c) => {
                assert_eq!(
                    c.field(),
                    "five_dof, thrusters, controller.sample_time, \
                     controller.inner.velocity_weight, controller.inner.force_weight"
                );
                assert!(e.to_string().contains("not stabilisable"), "{e}");
            }
            other => panic!("expected a file error, got {other}"),
        }
        let e = design_error(
            "six_dof",
            crate::Error::Model(rov_model::Error::MassIllConditioned {
                condition: 1e12,
                max: 1e8,
            }),
        );
        assert!(
            matches!(&e, crate::Error::Config(c) if c.field() == "six_dof"),
            "{e}"
        );
        // Errors that are not the file's pass through unchanged.
        let e = design_error("five_dof", crate::Error::Worker("x"));
        assert!(matches!(e, crate::Error::Worker("x")));
    }

    #[test]
    fn every_settings_field_has_a_file_path() {
        for (field, path) in [
            ("sample_time", "controller.sample_time"),
            ("outer_horizon", "controller.outer.horizon"),
            ("velocity_limit", "controller.outer.velocity_limit"),
            ("force_weight", "controller.inner.force_weight"),
            (
                "terminal_directions",
                "controller.inner.terminal_directions",
            ),
            ("sigma", "controller.trigger.sigma"),
        ] {
            assert_eq!(settings_field_path(field), path);
        }
        assert_eq!(
            five_dof_field_path("Z_|w|w"),
            "five_dof.quadratic_damping[2]"
        );
        assert_eq!(five_dof_field_path("inertia I_y"), "five_dof.iy");
    }
}
