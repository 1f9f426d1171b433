//! Checks every Rust message type against its ROS definition file: field names, base types, order,
//! array-ness, constants and default values. Definitions: `msgs/trocar_msgs/{msg,srv,action}` for
//! trocar_msgs, `msgs/rust/definitions/` (verbatim copies, verified against the installed ROS
//! packages by `tests/ros/setup_env.sh`) for everything else.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use byteorder::LittleEndian;
use serde::{de::DeserializeOwned, Serialize};
use trocar_msgs::ros2_client::dds::rustdds::cdr_encoding;
use trocar_msgs::{
    action, builtin_interfaces, geometry_msgs, msg, rcl_interfaces, ros_message, sensor_msgs, srv,
    std_msgs, tf2_msgs, visualization_msgs, ArrayKind, ConstDesc, FieldDesc, FieldType, RosAction,
    RosMessage, RosService,
};

// ------------------------------------------------------------------------------------------------
// A small parser for .msg / .srv / .action files.

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

#[derive(Debug, Clone, PartialEq)]
struct ParsedField {
    name: String,
    base: String,
    array: ArrayKind,
    default: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
struct ParsedConst {
    name: String,
    base: String,
    value: String,
}

#[derive(Debug, Default)]
struct Parsed {
    fields: Vec<ParsedField>,
    constants: Vec<ParsedConst>,
}

fn resolve_base(base: &str, own_pkg: &str) -> String {
    assert!(
        !base.contains("<="),
        "bounded strings ({base}) are not supported by the Rust types"
    );
    if PRIMITIVES.contains(&base) {
        return base.to_string();
    }
    let parts: Vec<&str> = base.split('/').collect();
    match parts.as_slice() {
        [name] => format!("{own_pkg}/msg/{name}"),
        [pkg, name] => format!("{pkg}/msg/{name}"),
        [pkg, kind, name] => format!("{pkg}/{kind}/{name}"),
        _ => panic!("bad type {base}"),
    }
}

fn parse_type(ty: &str, own_pkg: &str) -> (String, ArrayKind) {
    if let Some(open) = ty.find('[') {
        assert!(ty.ends_with(']'), "bad array type {ty}");
        let inner = &ty[open + 1..ty.len() - 1];
        let base = resolve_base(&ty[..open], own_pkg);
        let array = if inner.is_empty() {
            ArrayKind::Unbounded
        } else if inner.starts_with("<=") {
            panic!("bounded sequences ({ty}) are not supported by the Rust types");
        } else {
            ArrayKind::Fixed(inner.parse().expect("array size"))
        };
        (base, array)
    } else {
        (resolve_base(ty, own_pkg), ArrayKind::Single)
    }
}

fn parse_section(text: &str, own_pkg: &str) -> Parsed {
    let mut out = Parsed::default();
    for raw in text.lines() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (ty, rest) = line.split_once(char::is_whitespace).expect("type and name");
        let rest = rest.trim();
        let is_string = ty.starts_with("string") || ty.starts_with("wstring");
        let uncommented = rest.split('#').next().unwrap();
        if let Some((name, value)) = uncommented.split_once('=') {
            // Constant. String constants keep '#' (they run to the end of the line).
            let value = if is_string {
                rest.split_once('=').unwrap().1.trim()
            } else {
                value.trim()
            };
            let (base, array) = parse_type(ty, own_pkg);
            assert_eq!(array, ArrayKind::Single, "array constant in {line}");
            out.constants.push(ParsedConst {
                name: name.trim().to_string(),
                base,
                value: value.to_string(),
            });
        } else {
            let rest = rest.split('#').next().unwrap().trim();
            let mut words = rest.splitn(2, char::is_whitespace);
            let name = words.next().unwrap().to_string();
            let default = words
                .next()
                .map(|d| d.trim().to_string())
                .filter(|d| !d.is_empty());
            let (base, array) = parse_type(ty, own_pkg);
            out.fields.push(ParsedField {
                name,
                base,
                array,
                default,
            });
        }
    }
    out
}

fn split_sections(text: &str) -> Vec<String> {
    let mut sections = vec![String::new()];
    for line in text.lines() {
        if line.trim() == "---" {
            sections.push(String::new());
        } else {
            let last = sections.last_mut().unwrap();
            last.push_str(line);
            last.push('\n');
        }
    }
    sections
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn package_dir(pkg: &str) -> PathBuf {
    if pkg == "trocar_msgs" {
        manifest_dir().join("../trocar_msgs")
    } else {
        manifest_dir().join("definitions").join(pkg)
    }
}

/// The definition of one message type (a .msg file, or a section of a .srv/.action file).
fn definition_of(type_name: &str) -> Parsed {
    let parts: Vec<&str> = type_name.split('/').collect();
    let [pkg, kind, name] = parts.as_slice() else {
        panic!("bad type name {type_name}")
    };
    let (file, section, n_sections) = match *kind {
        "msg" => (format!("msg/{name}.msg"), 0, 1),
        "srv" => {
            if let Some(base) = name.strip_suffix("_Request") {
                (format!("srv/{base}.srv"), 0, 2)
            } else if let Some(base) = name.strip_suffix("_Response") {
                (format!("srv/{base}.srv"), 1, 2)
            } else {
                panic!("{type_name}: a srv part must end in _Request or _Response")
            }
        }
        "action" => {
            let (base, section) = if let Some(b) = name.strip_suffix("_Goal") {
                (b, 0)
            } else if let Some(b) = name.strip_suffix("_Result") {
                (b, 1)
            } else if let Some(b) = name.strip_suffix("_Feedback") {
                (b, 2)
            } else {
                panic!("{type_name}: an action part must end in _Goal, _Result or _Feedback")
            };
            (format!("action/{base}.action"), section, 3)
        }
        _ => panic!("bad kind in {type_name}"),
    };
    let path = package_dir(pkg).join(&file);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{type_name}: cannot read {}: {e}", path.display()));
    let sections = split_sections(&text);
    assert_eq!(sections.len(), n_sections, "{}: sections", path.display());
    parse_section(&sections[section], pkg)
}

// ------------------------------------------------------------------------------------------------
// The registry of Rust types under test.

struct Entry {
    type_name: &'static str,
    fields: Vec<FieldDesc>,
    constants: Vec<ConstDesc>,
    default_json: serde_json::Value,
}

fn entry<M: RosMessage>() -> Entry {
    Entry {
        type_name: M::TYPE_NAME,
        fields: M::fields(),
        constants: M::constants(),
        default_json: serde_json::to_value(M::default()).unwrap(),
    }
}

// A mirror of rcl_interfaces/msg/Log, checked against the definition here and against
// ros2-client's `Log` (which ros2-client publishes on /rosout) on the wire below.
ros_message! {
    "rcl_interfaces/msg/Log";
    pub struct LogMirror {
        pub stamp: builtin_interfaces::Time,
        pub level: u8,
        pub name: String,
        pub msg: String,
        pub file: String,
        pub function: String,
        pub line: u32,
    }
    consts {
        DEBUG: u8 = 10,
        INFO: u8 = 20,
        WARN: u8 = 30,
        ERROR: u8 = 40,
        FATAL: u8 = 50,
    }
}

fn registry() -> Vec<Entry> {
    vec![
        entry::<builtin_interfaces::Time>(),
        entry::<builtin_interfaces::Duration>(),
        entry::<std_msgs::Header>(),
        entry::<std_msgs::ColorRGBA>(),
        entry::<std_msgs::StringMsg>(),
        entry::<geometry_msgs::Point>(),
        entry::<geometry_msgs::Quaternion>(),
        entry::<geometry_msgs::Pose>(),
        entry::<geometry_msgs::PoseArray>(),
        entry::<geometry_msgs::PoseStamped>(),
        entry::<geometry_msgs::Vector3>(),
        entry::<geometry_msgs::Transform>(),
        entry::<geometry_msgs::TransformStamped>(),
        entry::<sensor_msgs::CompressedImage>(),
        entry::<sensor_msgs::JointState>(),
        entry::<visualization_msgs::UVCoordinate>(),
        entry::<visualization_msgs::MeshFile>(),
        entry::<visualization_msgs::Marker>(),
        entry::<visualization_msgs::MarkerArray>(),
        entry::<tf2_msgs::TFMessage>(),
        entry::<LogMirror>(),
        entry::<msg::CapabilityMapMetadata>(),
        entry::<msg::CapabilityMapList>(),
        entry::<msg::PortTargets>(),
        entry::<msg::ToolBaseTargets>(),
        entry::<msg::PortReach>(),
        entry::<msg::HumanoidPlacement>(),
        entry::<msg::PortSpec>(),
        entry::<srv::QueryReachabilityRequest>(),
        entry::<srv::QueryReachabilityResponse>(),
        entry::<srv::PlanToolBaseRequest>(),
        entry::<srv::PlanToolBaseResponse>(),
        entry::<action::PlanPlacementGoal>(),
        entry::<action::PlanPlacementResult>(),
        entry::<action::PlanPlacementFeedback>(),
    ]
}

/// Every type name the definition files define.
fn defined_type_names() -> BTreeSet<String> {
    fn files(dir: &Path, ext: &str) -> Vec<String> {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return vec![];
        };
        let mut v: Vec<String> = rd
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
    let mut pkgs = vec![("trocar_msgs".to_string(), package_dir("trocar_msgs"))];
    for e in std::fs::read_dir(manifest_dir().join("definitions")).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            pkgs.push((p.file_name().unwrap().to_string_lossy().into_owned(), p));
        }
    }
    let mut out = BTreeSet::new();
    for (pkg, dir) in pkgs {
        for n in files(&dir.join("msg"), "msg") {
            out.insert(format!("{pkg}/msg/{n}"));
        }
        for n in files(&dir.join("srv"), "srv") {
            for part in ["Request", "Response"] {
                out.insert(format!("{pkg}/srv/{n}_{part}"));
            }
        }
        for n in files(&dir.join("action"), "action") {
            for part in ["Goal", "Result", "Feedback"] {
                out.insert(format!("{pkg}/action/{n}_{part}"));
            }
        }
    }
    out
}

// ------------------------------------------------------------------------------------------------

fn check_default(type_name: &str, field: &ParsedField, value: &serde_json::Value) -> Vec<String> {
    let mut errors = vec![];
    match &field.default {
        Some(d) => {
            let ok = match field.base.as_str() {
                "bool" => value.as_bool() == Some(d == "true" || d == "True" || d == "1"),
                "string" | "wstring" => {
                    value.as_str() == Some(d.trim_matches(|c| c == '"' || c == '\''))
                }
                _ if field.array == ArrayKind::Single => {
                    value.as_f64() == Some(d.parse::<f64>().expect("numeric default"))
                }
                _ => false, // array defaults: none in our definitions; fail so they get handled
            };
            if !ok {
                errors.push(format!(
                    "{type_name}.{}: default {value} but the definition says {d}",
                    field.name
                ));
            }
        }
        None => {
            // No default: the ROS zero value.
            let zero = match (field.array, field.base.as_str()) {
                (ArrayKind::Single, "bool") => Some(value == &serde_json::json!(false)),
                (ArrayKind::Single, "string" | "wstring") => Some(value == &serde_json::json!("")),
                (ArrayKind::Single, b) if PRIMITIVES.contains(&b) => {
                    Some(value.as_f64() == Some(0.0))
                }
                (ArrayKind::Unbounded, _) => Some(value == &serde_json::json!([])),
                _ => None, // nested messages are checked by their own entries
            };
            if zero == Some(false) {
                errors.push(format!(
                    "{type_name}.{}: default {value} but ROS default is zero/empty",
                    field.name
                ));
            }
        }
    }
    errors
}

#[test]
fn every_rust_type_matches_its_definition() {
    let mut errors = vec![];
    for e in registry() {
        let def = definition_of(e.type_name);
        let rust: Vec<(String, FieldType)> = e
            .fields
            .iter()
            .map(|f| (f.name.to_string(), f.ty))
            .collect();
        let ros: Vec<(String, FieldType)> = def
            .fields
            .iter()
            .map(|f| {
                (
                    f.name.clone(),
                    FieldType {
                        base: Box::leak(f.base.clone().into_boxed_str()),
                        array: f.array,
                    },
                )
            })
            .collect();
        if rust != ros {
            errors.push(format!(
                "{}: fields differ\n  rust: {rust:?}\n  ros:  {ros:?}",
                e.type_name
            ));
        }
        let rust_consts: Vec<(String, String, String)> = e
            .constants
            .iter()
            .map(|c| (c.name.to_string(), c.base.to_string(), c.value.clone()))
            .collect();
        let ros_consts: Vec<(String, String, String)> = def
            .constants
            .iter()
            .map(|c| (c.name.clone(), c.base.clone(), c.value.clone()))
            .collect();
        if rust_consts != ros_consts {
            errors.push(format!(
                "{}: constants differ\n  rust: {rust_consts:?}\n  ros:  {ros_consts:?}",
                e.type_name
            ));
        }
        for f in &def.fields {
            match e.default_json.get(&f.name) {
                Some(v) => errors.extend(check_default(e.type_name, f, v)),
                None => errors.push(format!(
                    "{}.{}: not in the JSON of Default",
                    e.type_name, f.name
                )),
            }
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn every_definition_has_a_rust_type_and_every_field_type_is_known() {
    let reg = registry();
    let names: BTreeSet<String> = reg.iter().map(|e| e.type_name.to_string()).collect();
    assert_eq!(
        names.len(),
        reg.len(),
        "duplicate type names in the registry"
    );
    let defined = defined_type_names();
    let missing: Vec<_> = defined.difference(&names).collect();
    assert!(
        missing.is_empty(),
        "definitions without a Rust type: {missing:?}"
    );
    let extra: Vec<_> = names.difference(&defined).collect();
    assert!(
        extra.is_empty(),
        "Rust types without a definition file: {extra:?}"
    );
    for e in &reg {
        for f in &e.fields {
            if !PRIMITIVES.contains(&f.ty.base) {
                assert!(
                    names.contains(f.ty.base),
                    "{}.{} has type {}, which has no checked Rust type",
                    e.type_name,
                    f.name,
                    f.ty.base
                );
            }
        }
    }
}

#[test]
fn cmakelists_lists_every_trocar_definition() {
    let cmake = std::fs::read_to_string(package_dir("trocar_msgs").join("CMakeLists.txt")).unwrap();
    let listed: BTreeSet<String> = cmake
        .split('"')
        .filter(|s| s.ends_with(".msg") || s.ends_with(".srv") || s.ends_with(".action"))
        .map(str::to_string)
        .collect();
    let mut on_disk = BTreeSet::new();
    for kind in ["msg", "srv", "action"] {
        for e in std::fs::read_dir(package_dir("trocar_msgs").join(kind)).unwrap() {
            let p = e.unwrap().path();
            on_disk.insert(format!(
                "{kind}/{}",
                p.file_name().unwrap().to_string_lossy()
            ));
        }
    }
    assert_eq!(
        listed, on_disk,
        "CMakeLists.txt rosidl_generate_interfaces list vs files"
    );
}

#[test]
fn services_and_actions_name_their_parts() {
    fn service<S: RosService>() {
        assert_eq!(S::Request::TYPE_NAME, format!("{}_Request", S::TYPE_NAME));
        assert_eq!(S::Response::TYPE_NAME, format!("{}_Response", S::TYPE_NAME));
        let n = S::service_type_name();
        assert_eq!(
            format!("{}/srv/{}", n.package_name(), n.type_name()),
            S::TYPE_NAME
        );
    }
    fn action<A: RosAction>() {
        assert_eq!(A::Goal::TYPE_NAME, format!("{}_Goal", A::TYPE_NAME));
        assert_eq!(A::Result::TYPE_NAME, format!("{}_Result", A::TYPE_NAME));
        assert_eq!(A::Feedback::TYPE_NAME, format!("{}_Feedback", A::TYPE_NAME));
        let n = A::action_type_name();
        assert_eq!(
            format!("{}/action/{}", n.package_name(), n.type_name()),
            A::TYPE_NAME
        );
    }
    service::<srv::QueryReachability>();
    service::<srv::PlanToolBase>();
    action::<action::PlanPlacement>();
    assert_eq!(
        srv::QueryReachability::TYPE_NAME,
        "trocar_msgs/srv/QueryReachability"
    );
    assert_eq!(
        action::PlanPlacement::TYPE_NAME,
        "trocar_msgs/action/PlanPlacement"
    );
    let t = <geometry_msgs::PoseArray as RosMessage>::message_type_name();
    assert_eq!(
        (t.package_name(), t.type_name()),
        ("geometry_msgs", "PoseArray")
    );
    assert_eq!(
        geometry_msgs::PoseArray::TYPE_NAME,
        "geometry_msgs/msg/PoseArray"
    );
    assert_eq!(rcl_interfaces::LOG_TYPE_NAME, LogMirror::TYPE_NAME);
}

// ------------------------------------------------------------------------------------------------
// Wire-level checks (CDR, as rustdds encodes it).

fn cdr<T: Serialize>(v: &T) -> Vec<u8> {
    cdr_encoding::to_vec::<T, LittleEndian>(v).unwrap()
}

fn roundtrip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(v: &T) {
    let bytes = cdr(v);
    let (back, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes).unwrap();
    assert_eq!(&back, v);
    assert_eq!(used, bytes.len());
}

#[test]
fn time_and_duration_match_ros2_client_on_the_wire() {
    use ros2_client::builtin_interfaces as rc;
    let t = builtin_interfaces::Time::new(1_700_000_000, 123_456_789);
    assert_eq!(cdr(&t), cdr(&rc::Time::new(1_700_000_000, 123_456_789)));
    assert_eq!(builtin_interfaces::Time::from(rc::Time::from(t)), t);
    let d = builtin_interfaces::Duration::new(-3, 250_000_000);
    assert_eq!(cdr(&d), cdr(&rc::Duration::from_nanos(d.to_nanos())));
    assert_eq!(builtin_interfaces::Duration::from(rc::Duration::from(d)), d);
    assert_eq!(d.to_nanos(), -2_750_000_000);
    assert_eq!(builtin_interfaces::Duration::from_secs_f64(-2.75), d);
}

#[test]
fn ros2_client_log_matches_rcl_interfaces_log_on_the_wire() {
    let log = rcl_interfaces::Log {
        stamp: ros2_client::builtin_interfaces::Time::new(12, 34),
        level: rcl_interfaces::Log::WARN,
        name: "node".into(),
        msg: "hello".into(),
        file: "main.rs".into(),
        function: "main".into(),
        line: 42,
    };
    let mirror = LogMirror {
        stamp: builtin_interfaces::Time::new(12, 34),
        level: LogMirror::WARN,
        name: "node".into(),
        msg: "hello".into(),
        file: "main.rs".into(),
        function: "main".into(),
        line: 42,
    };
    assert_eq!(cdr(&log), cdr(&mirror));
    assert_eq!(
        [
            rcl_interfaces::Log::DEBUG,
            rcl_interfaces::Log::INFO,
            rcl_interfaces::Log::ERROR,
            rcl_interfaces::Log::FATAL
        ],
        [
            LogMirror::DEBUG,
            LogMirror::INFO,
            LogMirror::ERROR,
            LogMirror::FATAL
        ]
    );
}

#[test]
fn fixed_arrays_have_no_length_prefix_and_sequences_do() {
    // uint32[3]: 12 bytes; uint64[]: 4-byte length, padding to 8, then elements.
    assert_eq!(cdr(&[1u32, 2, 3]).len(), 12);
    assert_eq!(cdr(&vec![1u32, 2, 3]).len(), 16);
    let m = msg::CapabilityMapMetadata {
        dims: [10, 20, 30],
        convergence_samples: vec![100, 200],
        convergence_reachable_bins: vec![5, 9],
        ..Default::default()
    };
    roundtrip(&m);
}

#[test]
fn populated_messages_roundtrip() {
    let header = std_msgs::Header::new(builtin_interfaces::Time::new(3, 4), "base");
    let pose = geometry_msgs::Pose {
        position: geometry_msgs::Point::new(0.1, -0.2, 0.3),
        orientation: geometry_msgs::Quaternion::new(0.0, 0.0, 0.6, 0.8),
    };
    let poses = geometry_msgs::PoseArray {
        header: header.clone(),
        poses: vec![pose, pose],
    };
    roundtrip(&visualization_msgs::MarkerArray {
        markers: vec![visualization_msgs::Marker {
            header: header.clone(),
            ns: "ns".into(),
            id: 7,
            r#type: visualization_msgs::Marker::SPHERE_LIST,
            points: vec![geometry_msgs::Point::new(1.0, 2.0, 3.0)],
            colors: vec![std_msgs::ColorRGBA::new(1.0, 0.0, 0.0, 1.0)],
            uv_coordinates: vec![visualization_msgs::UVCoordinate { u: 0.5, v: 0.25 }],
            mesh_file: visualization_msgs::MeshFile {
                filename: "m.stl".into(),
                data: vec![1, 2, 3],
            },
            ..Default::default()
        }],
    });
    roundtrip(&srv::QueryReachabilityRequest {
        robot: "r".into(),
        arm: "left".into(),
        poses: poses.clone(),
    });
    roundtrip(&action::PlanPlacementGoal {
        procedure: "p".into(),
        ports: vec![msg::PortSpec {
            id: 1,
            tip_targets: poses.clone(),
            ..Default::default()
        }],
        robots: vec!["a".into(), "b".into()],
        seed: u64::MAX,
        ..Default::default()
    });
    roundtrip(&action::PlanPlacementResult {
        success: true,
        placements: vec![msg::HumanoidPlacement {
            ports: vec![msg::PortReach {
                port: 2,
                predicted_reach: 0.5,
                ..Default::default()
            }],
            ..Default::default()
        }],
        elapsed_s: 1.5,
        warm_start: false,
        ..Default::default()
    });
    roundtrip(&tf2_msgs::TFMessage {
        transforms: vec![geometry_msgs::TransformStamped {
            header,
            child_frame_id: "tool".into(),
            transform: geometry_msgs::Transform::default(),
        }],
    });
}

#[test]
fn parser_self_check() {
    let p = parse_section(
        "# c\nint32 A=1 # x\nstring S=a # b\nfloat64 w 1 # d = e\nPoint[] ps # f=g\nuint8[4] q\n",
        "geometry_msgs",
    );
    assert_eq!(
        p.constants,
        vec![
            ParsedConst {
                name: "A".into(),
                base: "int32".into(),
                value: "1".into()
            },
            ParsedConst {
                name: "S".into(),
                base: "string".into(),
                value: "a # b".into()
            },
        ]
    );
    let got: BTreeMap<_, _> = p.fields.iter().map(|f| (f.name.as_str(), f)).collect();
    assert_eq!(got["w"].default.as_deref(), Some("1"));
    assert_eq!(got["ps"].base, "geometry_msgs/msg/Point");
    assert_eq!(got["ps"].array, ArrayKind::Unbounded);
    assert_eq!(got["q"].array, ArrayKind::Fixed(4));
}
