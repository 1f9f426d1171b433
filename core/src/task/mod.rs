//! The surgical task model (reference Sec. III-C, IV-A, IV-C): instruments and their kinematics, ports
//! acting as remote centres of motion (RCM), tool-tip task spaces (cones) inside the patient, the
//! operating table with the patient, and the floor region where the humanoids may stand.
//!
//! | module | what |
//! |---|---|
//! | [`tool`] | endoscope (passive) and wristed instrument (pitch–yaw–roll wrist): models, YAML, FK ᵗ⁰T_tip |
//! | [`rcm`] | RCM inversion: tool-tip target → RCM-compliant tool-base poses (eq. G_T0_star), sampled or as a continuous family in the free roll |
//! | [`cone`] | cone task space: volume (reference formula), uniform sampling, uniformity χ² |
//! | [`targets`] | tool-tip target sampling per tool and the candidates-per-target statistics |
//! | [`table`] | operating table (height, tilt) and the patient as simple solids |
//! | [`procedure`] | procedure YAML (`config/procedures/*.yaml`): ports, tools, cones, robot/arm assignment |
//! | [`base_region`] | the admissible base region S_B, its grid, and the spacing check between two humanoids |
//!
//! Frames: the world `W` of `ARCHITECTURE.md` and the table frame `T` (origin at the centre of the table
//! top surface; x towards the patient's head, y towards the patient's right, z up out of the top). Ports
//! and cones are written in `T`; [`procedure::Procedure::world_from_table`] places them in `W` for a
//! chosen table height. Only [`procedure`] and [`tool`] read files (`load`, `resolve_*`, `list_*`);
//! every algorithm takes parsed values.
//!
//! ```
//! use trocar::task::{procedure::Procedure, rcm::RcmOptions, targets::{sample_targets, SampleOptions}};
//! let chole = Procedure::load_named("cholecystectomy").unwrap();
//! assert_eq!(chole.ports.len(), 4);
//! // Volume of port 1's cone, reference formula, cm³ (Table II: 532).
//! let v = chole.ports[0].cone.volume() * 1e6;
//! assert!((v - 532.0).abs() < 5.32);
//! // Place the procedure at a table height and sample tool-tip targets at port 2 (the endoscope).
//! let placed = chole.placed(0.8).unwrap();
//! let port = &placed.ports[1];
//! let tool = chole.tool_of(port.id).unwrap();
//! let opts = SampleOptions { n: 50, seed: 7, rcm: RcmOptions::default() };
//! let set = sample_targets(&port.cone, tool, &opts).unwrap();
//! assert_eq!(set.targets.len(), 50);
//! // The 0° scope rolls freely about its shaft: one tool-base pose per roll sample.
//! assert_eq!((set.stats.min, set.stats.max), (12, 12));
//! assert!(set.stats.max_fk_position_error <= 1e-9);
//! ```

pub mod base_region;
pub mod cone;
pub mod procedure;
pub mod rcm;
pub mod stance;
pub mod table;
pub mod targets;
pub mod tool;

use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// Environment variable naming the configuration directory (holding `tools/` and `procedures/`).
pub const CONFIG_DIR_ENV: &str = "TROCAR_CONFIG_DIR";

/// `$TROCAR_CONFIG_DIR`, else the installed or source `config/` directory ([`crate::data_dir`]).
pub(crate) fn config_dir() -> Result<PathBuf, TaskError> {
    Ok(crate::data_dir::locate(crate::data_dir::DataDir::Config)?)
}

/// Everything that can be wrong with tools, procedures and task parameters. File errors name the file
/// and the field (a dotted path such as `ports[2].cone.r_min`).
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Syntax, type or missing/unknown field, as reported by the YAML parser (with line and column).
    #[error("{path}: invalid YAML: {message}")]
    Yaml { path: PathBuf, message: String },
    /// A value that parses but makes no sense.
    #[error("{path}: {field}: {message}")]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A bad parameter given to an algorithm directly (no file involved).
    #[error("{field}: {message}")]
    Param { field: String, message: String },
    #[error("unknown tool '{name}' (known: {known})")]
    UnknownTool { name: String, known: String },
    #[error("unknown procedure '{name}' (known: {known})")]
    UnknownProcedure { name: String, known: String },
    /// The configuration directory was not found.
    #[error(transparent)]
    DataDir(#[from] crate::data_dir::DataDirError),
    #[error("procedure '{procedure}' has no port {id} (ports: {known})")]
    UnknownPort {
        procedure: String,
        id: usize,
        known: String,
    },
    #[error("tool '{tool}' needs {expected} joint values, got {got}")]
    JointCount {
        tool: String,
        expected: usize,
        got: usize,
    },
    #[error("cannot sample tool-tip targets: {0}")]
    Sampling(String),
}

impl TaskError {
    pub(crate) fn param(field: impl Into<String>, message: impl Into<String>) -> Self {
        TaskError::Param {
            field: field.into(),
            message: message.into(),
        }
    }

    /// Attach a file (and a field prefix) to a [`TaskError::Param`]; other errors pass through.
    pub(crate) fn in_file(self, path: &Path, prefix: &str) -> Self {
        match self {
            TaskError::Param { field, message } => TaskError::Invalid {
                path: path.to_path_buf(),
                field: if prefix.is_empty() {
                    field
                } else {
                    format!("{prefix}.{field}")
                },
                message,
            },
            other => other,
        }
    }
}

/// A finite number, else a [`TaskError::Param`] naming `field`.
pub(crate) fn finite(field: &str, v: f64) -> Result<f64, TaskError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(TaskError::param(
            field,
            format!("must be a finite number, got {v}"),
        ))
    }
}

/// Finite components, else a [`TaskError::Param`] naming `field`.
pub(crate) fn finite3(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, TaskError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vector3::from(v))
    } else {
        Err(TaskError::param(
            field,
            format!("must be 3 finite numbers, got {v:?}"),
        ))
    }
}

/// [`finite3`] within the physical length bound ([`crate::robot::limits::MAX_LENGTH`], m).
pub(crate) fn length3(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, TaskError> {
    let p = finite3(field, v)?;
    for x in v {
        length(field, x)?;
    }
    Ok(p)
}

/// A length (m): finite and within [`crate::robot::limits::MAX_LENGTH`].
pub(crate) fn length(field: &str, x: f64) -> Result<f64, TaskError> {
    use crate::robot::limits::{within, MAX_LENGTH};
    if within(x, MAX_LENGTH) {
        Ok(x)
    } else {
        Err(TaskError::param(
            field,
            format!("{x:?} is not a finite number within ±{MAX_LENGTH} m"),
        ))
    }
}

/// Two unit vectors `(m1, m2)` completing the unit vector `d` to a right-handed basis `(d, m1, m2)`.
///
/// `m1` is the projection of the frame's z axis on the plane normal to `d` (of its x axis when `d` is
/// within ~6° of z), so the basis is a deterministic function of `d`. Used as the zero of every roll
/// angle in this module.
pub fn perpendicular_basis(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let reference = if d.z.abs() < 0.995 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let m1 = (reference - d * d.dot(&reference)).normalize();
    let m2 = d.cross(&m1);
    (m1, m2)
}
