//! Procedures (`config/procedures/*.yaml`, reference Sec. IV-A): the table and patient, the room, and the
//! ports — each an RCM point with a tool, a cone task space, and the humanoid and arm that hold it. The
//! schema is documented in `config/procedures/README.md`; the list of procedures is the list of YAML
//! files in `<config>/procedures`, and any path to a procedure YAML is accepted too.
//!
//! Reading files happens only in [`Procedure::load`], [`resolve_procedure`], [`list_procedures`] (and
//! the tool loader they call); [`Procedure::from_parts`] checks already-parsed values.
//!
//! ```
//! use trocar::task::procedure::{list_procedures, Procedure};
//! assert!(list_procedures().iter().any(|n| n == "inguinal_hernia"));
//! let p = Procedure::load_named("inguinal_hernia").unwrap();
//! assert_eq!(p.humanoid_ports(), vec![vec![1, 2], vec![3]]);
//! let placed = p.placed(p.table.default_height).unwrap();
//! // Trendelenburg lowers the head end: world z of the ports depends on the height and tilt.
//! assert!(placed.ports.iter().all(|port| port.rcm.z > p.table.default_height));
//! assert!(p.placed(5.0).is_err());
//! ```

use super::cone::Cone;
use super::table::{BodySolid, Solid, Table, TableTop};
use super::tool::{resolve_tool, Tool};
use super::{config_dir, finite, finite3, length, length3, TaskError};
use crate::robot::Side;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a port is used for (informational; the tool decides the kinematics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PortRole {
    Camera,
    Tool,
    Retraction,
}

impl PortRole {
    pub fn name(self) -> &'static str {
        match self {
            PortRole::Camera => "camera",
            PortRole::Tool => "tool",
            PortRole::Retraction => "retraction",
        }
    }
}

/// One port: in the table frame `T` in a [`Procedure`], in `W` in a [`PlacedProcedure`].
#[derive(Debug, Clone, PartialEq)]
pub struct Port {
    /// 1-based, as in the reference's Table II.
    pub id: usize,
    pub role: PortRole,
    /// Key into [`Procedure::tools`] (the `tool:` value of the YAML).
    pub tool: String,
    /// ᵀp_rcm; also the cone apex.
    pub rcm: Vector3<f64>,
    pub cone: Cone,
    /// Index of the humanoid holding it (from 0).
    pub humanoid: usize,
    pub arm: Side,
    /// The YAML left the humanoid (`humanoid: any`) or the arm (`arm: any`) to the planner;
    /// `humanoid` and `arm` then hold a provisional free slot.
    pub humanoid_open: bool,
    pub arm_open: bool,
}

/// A port's `humanoid` or `arm` in YAML: a value, or `any` (the planner chooses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot<T> {
    Fixed(T),
    Any,
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Slot<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw<T> {
            Fixed(T),
            Word(String),
        }
        match Raw::<T>::deserialize(d)? {
            Raw::Fixed(v) => Ok(Slot::Fixed(v)),
            Raw::Word(w) if w == "any" => Ok(Slot::Any),
            Raw::Word(w) => Err(serde::de::Error::custom(format!(
                "expected a value or 'any', got '{w}'"
            ))),
        }
    }
}

/// A complete assignment: (port id, humanoid, arm) for every port.
pub type Assignment = Vec<(usize, usize, Side)>;

/// Assignments enumerated at most (open ports beyond this are refused).
pub const MAX_ASSIGNMENTS: usize = 5040;

/// Floor area around the table where bases may go, and the clearances (also the YAML `room:` section).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// World x and y bounds of the floor area (m).
    pub x: [f64; 2],
    pub y: [f64; 2],
    /// Minimum floor gap between a robot footprint and the table/patient outline (m).
    pub table_clearance: f64,
    /// Minimum floor gap between two robots' footprints (m).
    pub robot_spacing: f64,
    /// Largest angle (deg) between a base's heading and the direction from the base to the ports'
    /// centroid: 90 (default) never turns a robot's back to the patient (its head cameras and the
    /// teleoperator's view face the field); 180 allows any heading.
    #[serde(default = "default_heading_tolerance")]
    pub heading_tolerance_deg: f64,
}

fn default_heading_tolerance() -> f64 {
    90.0
}

/// A loaded, checked procedure.
#[derive(Debug, Clone, PartialEq)]
pub struct Procedure {
    pub name: String,
    pub description: String,
    /// The file it came from (messages only).
    pub source: PathBuf,
    pub table: Table,
    pub patient: Vec<BodySolid>,
    pub room: Room,
    /// Sorted by id (1..=n).
    pub ports: Vec<Port>,
    pub tools: BTreeMap<String, Tool>,
}

/// A procedure placed in `W` for one table height.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedProcedure {
    pub table_height: f64,
    pub world_from_table: Isometry3<f64>,
    /// The ports with their RCM points and cones in `W`.
    pub ports: Vec<Port>,
}

impl Procedure {
    /// ᵂT_T for table height `h` (must be within the table's range).
    pub fn world_from_table(&self, h: f64) -> Result<Isometry3<f64>, TaskError> {
        self.table
            .world_from_table(h)
            .map_err(|e| e.in_file(&self.source, "table"))
    }

    /// Every port's RCM and cone in `W` for table height `h`.
    pub fn placed(&self, h: f64) -> Result<PlacedProcedure, TaskError> {
        let world_from_table = self.world_from_table(h)?;
        let ports = self
            .ports
            .iter()
            .map(|p| Port {
                rcm: (world_from_table * Point3::from(p.rcm)).coords,
                cone: p.cone.transformed(&world_from_table),
                ..p.clone()
            })
            .collect();
        Ok(PlacedProcedure {
            table_height: h,
            world_from_table,
            ports,
        })
    }

    pub fn port(&self, id: usize) -> Result<&Port, TaskError> {
        self.ports
            .iter()
            .find(|p| p.id == id)
            .ok_or_else(|| TaskError::UnknownPort {
                procedure: self.name.clone(),
                id,
                known: self
                    .ports
                    .iter()
                    .map(|p| p.id.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The tool at port `id`.
    pub fn tool_of(&self, id: usize) -> Result<&Tool, TaskError> {
        let port = self.port(id)?;
        Ok(&self.tools[&port.tool])
    }

    /// Number of humanoids.
    pub fn humanoid_count(&self) -> usize {
        self.ports.iter().map(|p| p.humanoid + 1).max().unwrap_or(0)
    }

    /// Whether some port leaves its humanoid or arm to the planner.
    pub(crate) fn has_open_ports(&self) -> bool {
        self.ports.iter().any(|p| p.humanoid_open || p.arm_open)
    }

    /// Every assignment of the ports to the arms of `robots` humanoids that keeps the fixed parts,
    /// gives each arm at most one port and each humanoid at least one. With `identical` robots
    /// and no fixed humanoid, relabellings of the humanoids are listed once. Just the current
    /// assignment when no port is open.
    pub fn assignments(
        &self,
        robots: usize,
        identical: bool,
    ) -> Result<Vec<Assignment>, TaskError> {
        let current: Assignment = self
            .ports
            .iter()
            .map(|p| (p.id, p.humanoid, p.arm))
            .collect();
        if !self.has_open_ports() {
            return Ok(vec![current]);
        }
        let relabel = identical && self.ports.iter().all(|p| p.humanoid_open);
        let mut out = Vec::new();
        let mut cur = Vec::new();
        self.assign_from(0, robots, relabel, &mut cur, &mut out)?;
        if out.is_empty() {
            return Err(TaskError::param(
                "humanoid",
                format!(
                    "procedure '{}': no assignment of its {} ports ('any') to the {} arms of {robots} robot(s) gives every arm at most one port and every robot one",
                    self.name,
                    self.ports.len(),
                    2 * robots
                ),
            ));
        }
        Ok(out)
    }

    fn assign_from(
        &self,
        i: usize,
        robots: usize,
        relabel: bool,
        cur: &mut Assignment,
        out: &mut Vec<Assignment>,
    ) -> Result<(), TaskError> {
        if i == self.ports.len() {
            let every = (0..robots).all(|h| cur.iter().any(|a| a.1 == h));
            if every {
                if out.len() >= MAX_ASSIGNMENTS {
                    return Err(TaskError::param(
                        "humanoid",
                        format!("more than {MAX_ASSIGNMENTS} port assignments; fix some ports' humanoid or arm"),
                    ));
                }
                out.push(cur.clone());
            }
            return Ok(());
        }
        let p = &self.ports[i];
        // With relabelling, a new humanoid label is only the next unused one.
        let next = cur.iter().map(|a| a.1 + 1).max().unwrap_or(0);
        let humanoids: Vec<usize> = match (p.humanoid_open, relabel) {
            (false, _) => vec![p.humanoid],
            (true, false) => (0..robots).collect(),
            (true, true) => (0..robots.min(next + 1)).collect(),
        };
        let sides: Vec<Side> = if p.arm_open {
            Side::BOTH.to_vec()
        } else {
            vec![p.arm]
        };
        for &h in &humanoids {
            for &side in &sides {
                if cur.iter().any(|a| a.1 == h && a.2 == side) {
                    continue;
                }
                cur.push((p.id, h, side));
                self.assign_from(i + 1, robots, relabel, cur, out)?;
                cur.pop();
            }
        }
        Ok(())
    }

    /// The procedure with its ports on the arms of `assignment` (checked like a loaded file).
    pub(crate) fn with_assignment(&self, assignment: &Assignment) -> Result<Procedure, TaskError> {
        let mut out = self.clone();
        for &(id, h, side) in assignment {
            let port = out
                .ports
                .iter_mut()
                .find(|p| p.id == id)
                .ok_or_else(|| TaskError::param("id", format!("no port {id}")))?;
            port.humanoid = h;
            port.arm = side;
        }
        check_ids_and_assignment(&out.ports)?;
        Ok(out)
    }

    /// Port ids per humanoid (index = humanoid).
    pub fn humanoid_ports(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.humanoid_count()];
        for p in &self.ports {
            out[p.humanoid].push(p.id);
        }
        out
    }

    /// Check parsed values and assemble; `tools` maps every `tool:` value to its loaded tool and `path`
    /// names the file in messages.
    pub fn from_parts(
        file: ProcedureFile,
        tools: BTreeMap<String, Tool>,
        path: &Path,
    ) -> Result<Procedure, TaskError> {
        let invalid = |field: &str, message: String| TaskError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        let in_file = |prefix: String| move |e: TaskError| e.in_file(path, &prefix);
        if file.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty".into()));
        }
        let table = file.table.check().map_err(in_file("table".into()))?;
        let mut patient = Vec::new();
        for (i, s) in file.patient.into_iter().enumerate() {
            patient.push(s.check().map_err(in_file(format!("patient[{i}]")))?);
        }
        let room = check_room(file.room, &table).map_err(in_file("room".into()))?;
        if file.ports.is_empty() {
            return Err(invalid("ports", "at least one port is needed".into()));
        }
        let mut ports = Vec::new();
        for (i, pf) in file.ports.into_iter().enumerate() {
            let prefix = format!("ports[{i}]");
            let tool = tools.get(&pf.tool).ok_or_else(|| {
                invalid(
                    &format!("{prefix}.tool"),
                    format!("tool '{}' was not loaded", pf.tool),
                )
            })?;
            let port = pf.check(tool, &table, &patient).map_err(in_file(prefix))?;
            ports.push(port);
        }
        fill_open_slots(&mut ports).map_err(in_file("ports".into()))?;
        check_ids_and_assignment(&ports).map_err(in_file("ports".into()))?;
        ports.sort_by_key(|p| p.id);
        Ok(Procedure {
            name: file.name,
            description: file.description,
            source: path.to_path_buf(),
            table,
            patient,
            room,
            ports,
            tools,
        })
    }

    /// Parse a procedure YAML text; `path` names it in messages and anchors relative tool paths.
    /// Tools are resolved with [`resolve_tool`] and read from disk.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Procedure, TaskError> {
        let file: ProcedureFile = crate::yaml::from_str(text).map_err(|e| TaskError::Yaml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut tools = BTreeMap::new();
        for (i, p) in file.ports.iter().enumerate() {
            if tools.contains_key(&p.tool) {
                continue;
            }
            let tool_path =
                resolve_tool(&p.tool, path.parent()).map_err(|e| TaskError::Invalid {
                    path: path.to_path_buf(),
                    field: format!("ports[{i}].tool"),
                    message: e.to_string(),
                })?;
            tools.insert(p.tool.clone(), Tool::load(&tool_path)?);
        }
        Procedure::from_parts(file, tools, path)
    }

    /// Read a procedure file (and its tools).
    pub fn load(path: &Path) -> Result<Procedure, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Procedure::from_yaml(&text, path)
    }

    /// Load by name (`<config>/procedures/<name>.yaml`) or path.
    pub fn load_named(name_or_path: &str) -> Result<Procedure, TaskError> {
        Procedure::load(&resolve_procedure(name_or_path)?)
    }
}

/// Give every open port a provisional free slot (in id order: the lowest humanoid, left before
/// right), consistent with its fixed part.
fn fill_open_slots(ports: &mut [Port]) -> Result<(), TaskError> {
    let mut order: Vec<usize> = (0..ports.len()).collect();
    order.sort_by_key(|&i| ports[i].id);
    let mut used: Vec<(usize, Side)> = ports
        .iter()
        .filter(|p| !p.humanoid_open && !p.arm_open)
        .map(|p| (p.humanoid, p.arm))
        .collect();
    for pass in [true, false] {
        // Ports with a fixed humanoid first, so that `any` humanoids take what is left.
        for &i in &order {
            let p = &ports[i];
            if !(p.humanoid_open || p.arm_open) || p.humanoid_open == pass {
                continue;
            }
            let humanoids: Vec<usize> = if p.humanoid_open {
                (0..MAX_HUMANOIDS).collect()
            } else {
                vec![p.humanoid]
            };
            let sides: Vec<Side> = if p.arm_open {
                Side::BOTH.to_vec()
            } else {
                vec![p.arm]
            };
            let slot = humanoids
                .iter()
                .flat_map(|&h| sides.iter().map(move |&s| (h, s)))
                .find(|slot| !used.contains(slot));
            let Some((h, side)) = slot else {
                return Err(TaskError::param(
                    "arm",
                    format!(
                        "port {}: every arm of humanoid {} is taken ('any')",
                        p.id, p.humanoid
                    ),
                ));
            };
            used.push((h, side));
            ports[i].humanoid = h;
            ports[i].arm = side;
        }
    }
    Ok(())
}

/// Humanoid indices must be below this.
pub const MAX_HUMANOIDS: usize = 64;

/// Largest floor coordinate of a room (m): its base grids stay within what a plan can search.
pub const MAX_ROOM: f64 = 50.0;

fn check_ids_and_assignment(ports: &[Port]) -> Result<(), TaskError> {
    let mut ids: Vec<usize> = ports.iter().map(|p| p.id).collect();
    ids.sort_unstable();
    if ids != (1..=ports.len()).collect::<Vec<_>>() {
        return Err(TaskError::param(
            "id",
            format!(
                "port ids must be 1..={} each once, got {ids:?}",
                ports.len()
            ),
        ));
    }
    let count = ports.iter().map(|p| p.humanoid + 1).max().unwrap_or(0);
    for h in 0..count {
        let mine: Vec<&Port> = ports.iter().filter(|p| p.humanoid == h).collect();
        if mine.is_empty() {
            return Err(TaskError::param(
                "humanoid",
                format!(
                    "humanoid indices must be 0..{count} without gaps; no port uses humanoid {h}"
                ),
            ));
        }
        for side in Side::BOTH {
            let on_arm: Vec<usize> = mine
                .iter()
                .filter(|p| p.arm == side)
                .map(|p| p.id)
                .collect();
            if on_arm.len() > 1 {
                return Err(TaskError::param(
                    "arm",
                    format!(
                        "humanoid {h} has its {side} arm on ports {on_arm:?}; one port per arm"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The procedures directory: `<config>/procedures` (where it is expected when no config directory
/// is found: see [`crate::data_dir::located_or_expected`]).
pub fn procedures_dir() -> PathBuf {
    crate::data_dir::located_or_expected(crate::data_dir::DataDir::Config).join("procedures")
}

/// File stems of the `*.yaml` files of a directory, sorted (empty when unreadable).
pub(crate) fn yaml_stems(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(std::result::Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "yaml" || x == "yml"))
                .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The procedure names: YAML files in [`procedures_dir`].
pub fn list_procedures() -> Vec<String> {
    config_dir()
        .map(|d| yaml_stems(&d.join("procedures")))
        .unwrap_or_default()
}

/// An existing file path, else `<config>/procedures/<name>.yaml`.
pub fn resolve_procedure(name_or_path: &str) -> Result<PathBuf, TaskError> {
    let p = Path::new(name_or_path);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    let dir = config_dir()?.join("procedures");
    if !name_or_path.contains('/') {
        for ext in ["yaml", "yml"] {
            let candidate = dir.join(format!("{name_or_path}.{ext}"));
            if candidate.is_file() {
                return Ok(candidate);
            }
        }
    }
    let known = list_procedures();
    Err(TaskError::UnknownProcedure {
        name: name_or_path.to_string(),
        known: if known.is_empty() {
            format!("none in {}", dir.display())
        } else {
            known.join(", ")
        },
    })
}

// ---------------------------------------------------------------------------------------------------
// The YAML schema (raw, unchecked values).

/// A procedure file as parsed (see `config/procedures/README.md`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcedureFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub table: TableFile,
    #[serde(default)]
    pub patient: Vec<SolidFile>,
    pub room: Room,
    pub ports: Vec<PortFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableFile {
    pub top: TableTop,
    pub height_range: [f64; 2],
    pub default_height: f64,
    pub tilt_deg: f64,
    /// The pedestal, a box in `T` below the top (default [`Table::default_base`]).
    #[serde(default)]
    pub base: Option<BoxFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidFile {
    pub name: String,
    #[serde(default, rename = "box")]
    pub cuboid: Option<BoxFile>,
    #[serde(default)]
    pub capsule: Option<CapsuleFile>,
    #[serde(default)]
    pub sphere: Option<SphereFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxFile {
    pub centre: [f64; 3],
    pub size: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleFile {
    pub a: [f64; 3],
    pub b: [f64; 3],
    pub radius: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereFile {
    pub centre: [f64; 3],
    pub radius: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortFile {
    pub id: usize,
    pub role: PortRole,
    pub tool: String,
    pub rcm: [f64; 3],
    pub cone: ConeFile,
    pub humanoid: Slot<usize>,
    pub arm: Slot<Side>,
}

/// Cone parameters: exactly one of `axis` (a direction) or `aim` (a point the axis passes through).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeFile {
    #[serde(default)]
    pub axis: Option<[f64; 3]>,
    #[serde(default)]
    pub aim: Option<[f64; 3]>,
    pub span_deg: f64,
    pub r_min: f64,
    pub r_max: f64,
}

fn positive(field: &str, v: f64) -> Result<f64, TaskError> {
    let v = finite(field, v)?;
    if v <= 0.0 {
        return Err(TaskError::param(
            field,
            format!("must be positive, got {v}"),
        ));
    }
    Ok(v)
}

fn interval(field: &str, [lo, hi]: [f64; 2]) -> Result<[f64; 2], TaskError> {
    finite(field, lo)?;
    finite(field, hi)?;
    if lo >= hi {
        return Err(TaskError::param(
            field,
            format!("[{lo}, {hi}] must have lo < hi"),
        ));
    }
    Ok([lo, hi])
}

impl TableFile {
    fn check(&self) -> Result<Table, TaskError> {
        let top = TableTop {
            length: positive("top.length", self.top.length)?,
            width: positive("top.width", self.top.width)?,
            thickness: positive("top.thickness", self.top.thickness)?,
        };
        let height_range = interval("height_range", self.height_range)?;
        if height_range[0] <= 0.0 {
            return Err(TaskError::param(
                "height_range",
                "heights must be above the floor (> 0)",
            ));
        }
        let default_height = finite("default_height", self.default_height)?;
        if default_height < height_range[0] || default_height > height_range[1] {
            return Err(TaskError::param(
                "default_height",
                format!("{default_height} is outside height_range {height_range:?}"),
            ));
        }
        let tilt_deg = finite("tilt_deg", self.tilt_deg)?;
        if tilt_deg.abs() > 60.0 {
            return Err(TaskError::param(
                "tilt_deg",
                format!("must be within [-60, 60], got {tilt_deg}"),
            ));
        }
        let base = match &self.base {
            None => Table::default_base(&top, default_height),
            Some(b) => check_base(b, &top)?,
        };
        let table = Table {
            top,
            height_range,
            default_height,
            tilt: tilt_deg.to_radians(),
            base,
        };
        let lowest = table
            .top_solid()
            .lowest_z(&table.world_from_table(height_range[0])?);
        if lowest < 0.0 {
            return Err(TaskError::param(
                "height_range",
                format!(
                    "at {} m the tilted table top reaches {lowest:.3} m, below the floor",
                    height_range[0]
                ),
            ));
        }
        Ok(table)
    }
}

/// The pedestal box: finite, positive, and wholly below the top's underside.
fn check_base(b: &BoxFile, top: &TableTop) -> Result<Solid, TaskError> {
    let size = finite3("base.size", b.size)?;
    if size.min() <= 0.0 {
        return Err(TaskError::param(
            "base.size",
            format!("must be positive, got {:?}", b.size),
        ));
    }
    let centre = finite3("base.centre", b.centre)?;
    let top_of_base = centre.z + size.z / 2.0;
    if top_of_base > -top.thickness + 1e-9 {
        return Err(TaskError::param(
            "base",
            format!(
                "reaches z = {top_of_base} m in T, inside the top (its underside is at z = {} m)",
                -top.thickness
            ),
        ));
    }
    Ok(Solid::Box {
        centre,
        half_extents: size / 2.0,
    })
}

impl SolidFile {
    fn check(self) -> Result<BodySolid, TaskError> {
        let solid = match (self.cuboid, self.capsule, self.sphere) {
            (Some(b), None, None) => {
                let size = finite3("box.size", b.size)?;
                if size.min() <= 0.0 {
                    return Err(TaskError::param(
                        "box.size",
                        format!("must be positive, got {:?}", b.size),
                    ));
                }
                Solid::Box {
                    centre: finite3("box.centre", b.centre)?,
                    half_extents: size / 2.0,
                }
            }
            (None, Some(c), None) => Solid::Capsule {
                a: finite3("capsule.a", c.a)?,
                b: finite3("capsule.b", c.b)?,
                radius: positive("capsule.radius", c.radius)?,
            },
            (None, None, Some(s)) => {
                let centre = finite3("sphere.centre", s.centre)?;
                Solid::Capsule {
                    a: centre,
                    b: centre,
                    radius: positive("sphere.radius", s.radius)?,
                }
            }
            _ => {
                return Err(TaskError::param(
                    "name",
                    format!("'{}': give exactly one of box, capsule, sphere", self.name),
                ))
            }
        };
        Ok(BodySolid {
            name: self.name,
            solid,
        })
    }
}

/// Check the `room:` section against the table.
fn check_room(room: Room, table: &Table) -> Result<Room, TaskError> {
    for (field, [lo, hi]) in [("x", room.x), ("y", room.y)] {
        interval(field, [lo, hi])?;
        if lo.abs().max(hi.abs()) > MAX_ROOM {
            return Err(TaskError::param(
                field,
                format!("[{lo}, {hi}] m leaves the bound of ±{MAX_ROOM} m"),
            ));
        }
    }
    let h = room.heading_tolerance_deg;
    if !(h.is_finite() && h > 0.0 && h <= 180.0) {
        return Err(TaskError::param(
            "heading_tolerance_deg",
            format!("must be in (0, 180] degrees, got {h}"),
        ));
    }
    for (field, v) in [
        ("table_clearance", room.table_clearance),
        ("robot_spacing", room.robot_spacing),
    ] {
        if finite(field, v)? < 0.0 {
            return Err(TaskError::param(field, "must not be negative"));
        }
    }
    let (hx, hy) = (table.top.length / 2.0, table.top.width / 2.0);
    if room.x[0] > -hx || room.x[1] < hx || room.y[0] > -hy || room.y[1] < hy {
        return Err(TaskError::param(
            "x",
            format!(
                "the room [{:?} x {:?}] must contain the table top (±{hx} x ±{hy} m)",
                room.x, room.y
            ),
        ));
    }
    Ok(room)
}

impl PortFile {
    fn check(self, tool: &Tool, table: &Table, patient: &[BodySolid]) -> Result<Port, TaskError> {
        if self.id == 0 {
            return Err(TaskError::param("id", "port ids start at 1"));
        }
        if let Slot::Fixed(h) = self.humanoid {
            if h >= MAX_HUMANOIDS {
                return Err(TaskError::param(
                    "humanoid",
                    format!("must be below {MAX_HUMANOIDS} or 'any', got {h}"),
                ));
            }
        }
        let rcm = length3("rcm", self.rcm)?;
        if table.top_contains(&rcm) {
            return Err(TaskError::param(
                "rcm",
                format!("{:?} is inside the table top", self.rcm),
            ));
        }
        if let Some(body) = patient.iter().find(|b| b.solid.contains(&rcm)) {
            return Err(TaskError::param(
                "rcm",
                format!("{:?} is inside the patient solid '{}' (ports sit on the insufflated wall, outside the body)", self.rcm, body.name),
            ));
        }
        let c = &self.cone;
        let axis = match (c.axis, c.aim) {
            (Some(axis), None) => length3("cone.axis", axis)?,
            (None, Some(aim)) => length3("cone.aim", aim)? - rcm,
            _ => return Err(TaskError::param("cone", "give exactly one of axis, aim")),
        };
        let span = finite("cone.span_deg", c.span_deg)?.to_radians();
        let cone = Cone::new(
            rcm,
            axis,
            span,
            length("cone.r_min", c.r_min)?,
            length("cone.r_max", c.r_max)?,
        )
        .map_err(|e| match e {
            TaskError::Param { field, message } => {
                let field = match field.as_str() {
                    "span" => "span_deg".to_string(),
                    "apex" => "rcm".to_string(),
                    "axis" if c.aim.is_some() => "aim".to_string(),
                    _ => field,
                };
                TaskError::param(format!("cone.{field}"), message)
            }
            other => other,
        })?;
        let [d0, d1] = cone.distance_range();
        let [t0, t1] = tool.safe_tip_distance();
        if d0 < t0 || d1 > t1 {
            return Err(TaskError::param(
                "cone",
                format!(
                    "tip distances [{d0:.4}, {d1:.4}] m from the RCM (r_min, r_max / cos α) leave tool '{}' range [{t0:.4}, {t1:.4}] m \
                     allowed by its insertion_range {:?}",
                    tool.name, tool.insertion_range
                ),
            ));
        }
        Ok(Port {
            id: self.id,
            role: self.role,
            tool: self.tool,
            rcm,
            cone,
            humanoid: match self.humanoid {
                Slot::Fixed(h) => h,
                Slot::Any => usize::MAX,
            },
            arm: match self.arm {
                Slot::Fixed(a) => a,
                Slot::Any => Side::Left,
            },
            humanoid_open: self.humanoid == Slot::Any,
            arm_open: self.arm == Slot::Any,
        })
    }
}
