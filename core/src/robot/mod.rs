//! Robot descriptions: `robot.yaml` configuration, URDF loading, and the immutable [`Robot`] model.

mod config;
pub mod limits;
mod model;
pub mod urdf;

pub use config::{ArmConfig, Footprint, OffsetConfig, RobotConfig, ToolMountConfig};
pub use model::{resolve_robot, CollisionShape, Robot, MIRROR_TOLERANCE, ROBOTS_DIR_ENV};
pub use urdf::{parse_urdf, sanitize_urdf, UrdfTree};

use std::path::PathBuf;

/// Which arm.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    pub fn other(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::str::FromStr for Side {
    type Err = RobotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "left" | "l" | "L" => Ok(Side::Left),
            "right" | "r" | "R" => Ok(Side::Right),
            other => Err(RobotError::UnknownArm(other.to_string())),
        }
    }
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything that can be wrong with a robot description. Each names the offending element.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("unknown robot '{name}' (known: {known})")]
    UnknownRobot { name: String, known: String },
    /// The robots directory was not found.
    #[error(transparent)]
    DataDir(#[from] crate::data_dir::DataDirError),
    #[error("unknown arm '{0}' (expected left or right)")]
    UnknownArm(String),
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid robot.yaml: {message}")]
    Config { path: PathBuf, message: String },
    #[error("malformed URDF: {0}")]
    UrdfSyntax(String),
    #[error("URDF joint '{joint}' references missing link '{link}'")]
    MissingLink { joint: String, link: String },
    #[error("URDF link '{link}' has more than one parent joint ('{first}' and '{second}')")]
    MultipleParents {
        link: String,
        first: String,
        second: String,
    },
    #[error("URDF kinematic tree has a cycle through link '{0}'")]
    Cycle(String),
    #[error("URDF joint '{joint}' has unsupported type '{kind}' (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJoint { joint: String, kind: String },
    #[error("URDF joint '{joint}': {message}")]
    BadJoint { joint: String, message: String },
    #[error("link '{0}' is not in the URDF")]
    UnknownLink(String),
    #[error("joint '{0}' is not in the URDF")]
    UnknownJoint(String),
    #[error("arm {arm}: joint '{joint}' is not on the chain from '{base}' to '{tip}'")]
    JointNotOnChain {
        arm: Side,
        joint: String,
        base: String,
        tip: String,
    },
    #[error("link '{tip}' is not a descendant of base frame '{base}'")]
    NotDescendant { base: String, tip: String },
    #[error("{path}: larger than {max} bytes")]
    TooLarge { path: PathBuf, max: u64 },
    #[error("malformed URDF: elements nested deeper than {max}")]
    XmlTooDeep { max: usize },
    #[error("malformed URDF: more than {max} links or joints")]
    TooManyLinks { max: usize },
    #[error("{path}: arms.{arm}.joints has {count} joints; at most {max} are supported")]
    TooManyJoints {
        path: PathBuf,
        arm: Side,
        count: usize,
        max: usize,
    },
    #[error("arms.{arm}.tip_link '{tip}' is not reached by the chain from base_frame '{base}'")]
    TipNotReached {
        arm: Side,
        tip: String,
        base: String,
    },
    #[error("collision {index} of link '{link}': {message}")]
    BadShape {
        link: String,
        index: usize,
        message: String,
    },
    #[error("{arm} arm: joint '{joint}' value {value:?} is not a number within {bound}")]
    JointValue {
        arm: Side,
        joint: String,
        value: f64,
        bound: String,
    },
    #[error("mesh '{path}' of link '{link}': {message}")]
    Mesh {
        link: String,
        path: String,
        message: String,
    },
}
