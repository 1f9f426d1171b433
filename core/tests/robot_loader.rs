//! Loader errors name the offending element; quirks of real files are tolerated.

use std::path::Path;
use trocar::robot::{RobotConfig, RobotError, UrdfTree};

fn tree(xml: &str) -> Result<UrdfTree, RobotError> {
    UrdfTree::from_xml(xml)
}

const LINKS: &str = r#"<link name="a"/><link name="b"/><link name="c"/>"#;

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    )
}

#[test]
fn malformed_xml_is_a_syntax_error() {
    let e = tree("<robot name='x'><link name='a'></robot>").unwrap_err();
    assert!(matches!(e, RobotError::UrdfSyntax(_)), "{e}");
}

#[test]
fn missing_link_is_named() {
    let xml = format!(
        "<robot name='x'>{LINKS}{}</robot>",
        joint("j1", "revolute", "a", "zz")
    );
    let e = tree(&xml).unwrap_err();
    assert!(
        e.to_string().contains("'j1'") && e.to_string().contains("'zz'"),
        "{e}"
    );
}

#[test]
fn unknown_joint_type_is_named() {
    let xml = format!(
        "<robot name='x'>{LINKS}{}</robot>",
        joint("j1", "floating", "a", "b")
    );
    let e = tree(&xml).unwrap_err();
    assert!(
        matches!(e, RobotError::UnsupportedJoint { ref joint, .. } if joint == "j1"),
        "{e}"
    );
}

#[test]
fn cycle_and_two_parents_are_refused() {
    let xml = format!(
        "<robot name='x'>{LINKS}{}{}</robot>",
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "a")
    );
    let e = tree(&xml).unwrap_err();
    assert!(matches!(e, RobotError::Cycle(_)), "{e}");
    let xml = format!(
        "<robot name='x'>{LINKS}{}{}</robot>",
        joint("j1", "revolute", "a", "c"),
        joint("j2", "revolute", "b", "c")
    );
    let e = tree(&xml).unwrap_err();
    assert!(
        matches!(e, RobotError::MultipleParents { ref link, .. } if link == "c"),
        "{e}"
    );
}

#[test]
fn unnamed_materials_are_tolerated() {
    let xml = format!(
        r#"<robot name='x'><link name="a"><visual><geometry><box size="1 1 1"/></geometry><material><color rgba="1 0 0 1"/></material></visual></link><link name="b"/>{}</robot>"#,
        joint("j1", "prismatic", "a", "b")
    );
    let t = tree(&xml).unwrap();
    assert_eq!(t.joints.len(), 1);
}

#[test]
fn robot_yaml_errors_name_the_field() {
    let base = "name: x\nurdf: x.urdf\nbase_frame: a\nstanding_base_height: 1.0\nfootprint: {length: 0.3, width: 0.4}\n";
    let arm = |n: usize| {
        format!(
            "    tip_link: b\n    joints: [j1]\n    ee_frame: e\n    nominal: [{}]\n",
            vec!["0"; n].join(",")
        )
    };
    let ok = format!("{base}arms:\n  left:\n{}  right:\n{}", arm(1), arm(1));
    RobotConfig::from_yaml(&ok, Path::new("r.yaml")).unwrap();
    let e = RobotConfig::from_yaml(
        &format!("{base}arms:\n  left:\n{}", arm(1)),
        Path::new("r.yaml"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("arms.right is missing"), "{e}");
    let e = RobotConfig::from_yaml(
        &format!("{base}arms:\n  left:\n{}  right:\n{}", arm(2), arm(1)),
        Path::new("r.yaml"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("arms.left.nominal"), "{e}");
    let e = RobotConfig::from_yaml(
        &ok.replace("standing_base_height: 1.0", "standing_base_height: .nan"),
        Path::new("r.yaml"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("standing_base_height"), "{e}");
    let e = RobotConfig::from_yaml(&format!("{ok}bogus: 1\n"), Path::new("r.yaml")).unwrap_err();
    assert!(e.to_string().contains("bogus"), "{e}");
}

#[test]
fn unknown_robot_lists_the_known_ones() {
    let e = trocar::robot::resolve_robot("no_such_robot").unwrap_err();
    assert!(e.to_string().contains("no_such_robot"), "{e}");
}

/// The model hash (which keys cached capability maps) follows what a map depends on: editing a
/// comment, the footprint or the standing height keeps it; changing an arm's nominal pose changes it.
/// Regression: footprint edits used to invalidate every cached map.
#[test]
fn model_hash_follows_the_kinematics_only() {
    let yaml_path = trocar::robot::resolve_robot("g1").unwrap();
    let dir = yaml_path.parent().unwrap();
    let yaml = std::fs::read_to_string(&yaml_path).unwrap();
    let urdf = std::fs::read_to_string(dir.join("g1.urdf")).unwrap();
    let load = |text: &str| {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("g1.urdf"), &urdf).unwrap();
        let p = tmp.path().join("robot.yaml");
        std::fs::write(&p, text).unwrap();
        trocar::robot::Robot::load(&p).unwrap().model_hash
    };
    let h0 = load(&yaml);
    let commented = format!("# an edit\n{yaml}");
    assert_eq!(load(&commented), h0);
    let fp = yaml.replace("x_offset: 0.035", "x_offset: 0.045");
    assert_ne!(fp, yaml);
    assert_eq!(load(&fp), h0);
    let height = yaml.replace("standing_base_height:", "standing_base_height: 0.5\n#");
    assert_eq!(load(&height), h0);
    let nominal = yaml.replacen("nominal: [0.0,", "nominal: [0.1,", 1);
    assert_ne!(nominal, yaml);
    assert_ne!(load(&nominal), h0);
}

/// Each project robot's arms are mirror images (signs found both ways, FK verified at random
/// configurations), and a model made asymmetric by a millimetre is not. Regression: with a 1 µm
/// tolerance G1 (shoulders at y = 0.10022 and −0.10021 m) was refused, so placement's mirrored
/// right arm got no IK seeds from the stored left map.
#[test]
fn project_arms_are_mirror_images() {
    use trocar::kinematics::{fk_all, ArmScratch};
    use trocar::robot::{Robot, Side, MIRROR_TOLERANCE};
    for name in ["g1", "h1", "h1_2"] {
        let path = trocar::robot::resolve_robot(name).unwrap();
        let robot = Robot::load(&path).unwrap();
        let s = robot
            .mirror_signs(Side::Left)
            .unwrap_or_else(|| panic!("{name}: arms not found mirror images"));
        assert_eq!(robot.mirror_signs(Side::Right).as_ref(), Some(&s), "{name}");
        let (l, r) = (robot.arm(Side::Left), robot.arm(Side::Right));
        let (mut sl, mut sr) = (ArmScratch::new(l), ArmScratch::new(r));
        let mut worst: f64 = 0.0;
        for k in 0..200u64 {
            let q: Vec<f64> = (0..l.dof())
                .map(|j| {
                    let u = ((k * 7919 + j as u64 * 104_729) % 1000) as f64 / 1000.0;
                    l.lower[j] + (l.upper[j] - l.lower[j]) * u
                })
                .collect();
            let qr: Vec<f64> = q.iter().zip(&s).map(|(a, b)| a * b).collect();
            let (fl, fr) = (fk_all(l, &mut sl, &q), fk_all(r, &mut sr, &qr));
            let m = fl.mirrored();
            worst = worst.max((m.p - fr.p).norm()).max((m.r - fr.r).norm());
        }
        eprintln!("{name}: mirror signs {s:?}, worst FK mismatch {worst:.2e}");
        assert!(worst < MIRROR_TOLERANCE, "{name}: {worst}");
    }
    // One millimetre off at the right elbow: not mirror images.
    let path = trocar::robot::resolve_robot("g1").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let yaml = std::fs::read_to_string(&path).unwrap();
    let urdf = std::fs::read_to_string(path.parent().unwrap().join("g1.urdf")).unwrap();
    let moved = urdf.replacen(
        r#"<origin xyz="0.015783 0 -0.080518" rpy="0 0 0"/>"#,
        r#"<origin xyz="0.015783 0 -0.081518" rpy="0 0 0"/>"#,
        2,
    );
    let one = urdf.replacen(
        r#"<origin xyz="0.015783 0 -0.080518" rpy="0 0 0"/>"#,
        r#"<origin xyz="0.015783 0 -0.081518" rpy="0 0 0"/>"#,
        1,
    );
    assert_ne!(moved, urdf);
    // And one limit of the right shoulder roll changed: mirror kinematics, but not mirror draws.
    let limit = urdf.replacen(r#"lower="-2.2515""#, r#"lower="-2.2""#, 1);
    assert_ne!(limit, urdf);
    let small = trocar::capmap::BuildOptions {
        grid: trocar::capmap::GridParams {
            voxel: 0.1,
            directions: 12,
            rolls: 4,
        },
        samples: Some(10_000),
        frontier: None,
        mirrored_draws: true,
        ..Default::default()
    };
    for (text, refusal) in [
        (&urdf, None),
        (&one, Some("(kinematics)")),
        (
            &limit,
            Some("joint 1: limits [-2.2, 1.5882] against the reflected [-2.2515, 1.5882]"),
        ),
    ] {
        std::fs::write(dir.path().join("g1.urdf"), text).unwrap();
        std::fs::write(dir.path().join("robot.yaml"), &yaml).unwrap();
        let robot = Robot::load(&dir.path().join("robot.yaml")).unwrap();
        let r = trocar::capmap::build(&robot, Side::Right, &small, &|_| {});
        match (r, refusal) {
            (Ok(_), None) => {}
            (Err(e), Some(why)) => {
                let text = e.to_string();
                assert!(
                    text.contains("not the mirror image of the left arm") && text.contains(why),
                    "{text}"
                );
            }
            (r, why) => panic!("expected refusal {why:?}, got {:?}", r.map(|(_, rep)| rep)),
        }
    }
    for (text, symmetric) in [(moved, true), (one, false)] {
        std::fs::write(dir.path().join("g1.urdf"), &text).unwrap();
        std::fs::write(dir.path().join("robot.yaml"), &yaml).unwrap();
        let robot = Robot::load(&dir.path().join("robot.yaml")).unwrap();
        assert_eq!(
            robot.mirror_signs(Side::Left).is_some(),
            symmetric,
            "elbows moved on {} side(s)",
            if symmetric { "both" } else { "one" }
        );
    }
}

// ---- Model limits checked at load (issue 24): each case a panic, an abort or a hang before. ----

use std::time::{Duration, Instant};
use trocar::robot::limits::{MAX_DOF, MAX_LINKS, MAX_URDF_BYTES, MAX_XML_DEPTH};
use trocar::robot::{Robot, Side};

/// A toy humanoid: link `base` with one box, and per arm a chain of `n` joints `{s}_j{i}` of
/// `kind` (limits ±1) over links `{s}_l{i}`, 0.1 m apart.
fn toy_urdf(n: usize, kind: &str) -> String {
    let mut x = String::from(
        r#"<robot name="toy"><link name="base"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>"#,
    );
    for (s, y) in [("left", 0.2), ("right", -0.2)] {
        for i in 0..n {
            let parent = if i == 0 {
                "base".to_string()
            } else {
                format!("{s}_l{}", i - 1)
            };
            let xyz = if i == 0 {
                format!("0 {y} 0")
            } else {
                "0 0 -0.1".to_string()
            };
            x += &format!(
                r#"<link name="{s}_l{i}"/><joint name="{s}_j{i}" type="{kind}"><origin xyz="{xyz}" rpy="0 0 0"/><parent link="{parent}"/><child link="{s}_l{i}"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
            );
        }
    }
    x + "</robot>"
}

fn toy_yaml(n: usize) -> String {
    let arm = |s: &str| {
        let joints: Vec<String> = (0..n).map(|i| format!("{s}_j{i}")).collect();
        format!(
            "  {s}:\n    tip_link: {s}_l{}\n    joints: [{}]\n    ee_frame: {s}_ee\n    ee_offset: {{xyz: [0, 0, -0.1]}}\n    nominal: [{}]\n",
            n - 1,
            joints.join(", "),
            vec!["0.1"; n].join(", ")
        )
    };
    format!(
        "name: toy\nurdf: toy.urdf\nbase_frame: base\nstanding_base_height: 1.0\nfootprint: {{length: 0.3, width: 0.4}}\narms:\n{}{}",
        arm("left"),
        arm("right")
    )
}

/// `Robot::load` of the two texts written to a temporary directory.
fn load_toy(urdf: &str, yaml: &str) -> Result<Robot, RobotError> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("toy.urdf"), urdf).unwrap();
    std::fs::write(dir.path().join("robot.yaml"), yaml).unwrap();
    Robot::load(&dir.path().join("robot.yaml"))
}

fn load_err(urdf: &str, yaml: &str) -> String {
    match load_toy(urdf, yaml) {
        Ok(_) => panic!("loaded"),
        Err(e) => e.to_string(),
    }
}

/// Regression: a 13-joint arm loaded, then `trocar ik` panicked on the solver's assertion.
#[test]
fn arms_of_more_than_max_dof_joints_are_refused_at_load() {
    use trocar::kinematics::ik::IkScratch;
    use trocar::kinematics::{ik, IkOptions, IkTarget};
    let r = load_toy(&toy_urdf(MAX_DOF, "revolute"), &toy_yaml(MAX_DOF)).unwrap();
    let arm = r.arm(Side::Left);
    let target = IkTarget::Position(nalgebra::Vector3::new(0.0, 0.2, -0.5));
    let out = ik(
        arm,
        &mut IkScratch::new(arm),
        &target,
        &IkOptions::default(),
        &[],
        &mut |_| true,
    );
    assert!(out.attempts > 0);
    let n = MAX_DOF + 1;
    match load_toy(&toy_urdf(n, "revolute"), &toy_yaml(n)).unwrap_err() {
        RobotError::TooManyJoints {
            arm, count, max, ..
        } => {
            assert_eq!((arm, count, max), (Side::Left, n, MAX_DOF));
        }
        e => panic!("{e}"),
    }
    let e = load_err(&toy_urdf(n, "revolute"), &toy_yaml(n));
    assert!(
        e.contains("arms.left.joints has 13 joints; at most 12"),
        "{e}"
    );
}

/// Regression: a `<cylinder>` of negative length panicked inside parry (`robot info`, `fk`,
/// `ik`). Every primitive's dimensions are checked first, naming the link and the field.
#[test]
fn collision_shapes_need_positive_bounded_dimensions() {
    let good = r#"<box size="0.1 0.1 0.1"/>"#;
    let urdf = toy_urdf(2, "revolute");
    load_toy(&urdf, &toy_yaml(2)).unwrap();
    for (geometry, field) in [
        (
            r#"<cylinder radius="0.1" length="-0.2"/>"#,
            "cylinder length",
        ),
        (r#"<cylinder radius="0" length="0.2"/>"#, "cylinder radius"),
        (r#"<capsule radius="0.1" length="-1"/>"#, "capsule length"),
        (r#"<sphere radius="-0.1"/>"#, "sphere radius"),
        (r#"<sphere radius="NaN"/>"#, "sphere radius"),
        (r#"<box size="0.1 -0.1 0.1"/>"#, "box size"),
        (r#"<box size="0.1 1e300 0.1"/>"#, "box size"),
        (r#"<mesh filename="m.stl" scale="0 1 1"/>"#, "mesh scale"),
    ] {
        let e = load_err(&urdf.replace(good, geometry), &toy_yaml(2));
        assert!(
            e.contains("collision 0 of link 'base'") && e.contains(field),
            "{geometry}: {e}"
        );
    }
    let far = urdf.replace(
        r#"<origin xyz="0 0 0" rpy="0 0 0"/><geometry>"#,
        r#"<origin xyz="0 0 1e300" rpy="0 0 0"/><geometry>"#,
    );
    let e = load_err(&far, &toy_yaml(2));
    assert!(e.contains("link 'base'") && e.contains("origin.xyz"), "{e}");
}

/// Regression: limits or offsets of 1e300 loaded, and `capmap build` panicked (a capacity overflow,
/// "the cropped box lies in the build box"). Each is refused with its field.
#[test]
fn huge_limits_and_offsets_are_refused() {
    let urdf = toy_urdf(2, "revolute");
    let yaml = toy_yaml(2);
    let first = r#"upper="1" effort"#;
    let e = load_err(&urdf.replacen(first, r#"upper="1e300" effort"#, 1), &yaml);
    assert!(e.contains("'left_j0'") && e.contains("limit.upper"), "{e}");
    let e = load_err(&urdf.replacen(r#"lower="-1""#, r#"lower="-13""#, 1), &yaml);
    assert!(
        e.contains("limit.lower: -13.0 is not a number within"),
        "{e}"
    );
    let prismatic = toy_urdf(2, "prismatic").replacen(first, r#"upper="101" effort"#, 1);
    let e = load_err(&prismatic, &yaml);
    assert!(e.contains("limit.upper: 101.0") && e.contains(" m"), "{e}");
    let e = load_err(
        &urdf.replacen(r#"xyz="0 0.2 0""#, r#"xyz="0 1e300 0""#, 1),
        &yaml,
    );
    assert!(e.contains("'left_j0'") && e.contains("origin.xyz"), "{e}");
    let e = load_err(
        &urdf.replacen(
            r#"xyz="0 0.2 0" rpy="0 0 0""#,
            r#"xyz="0 0.2 0" rpy="0 1e300 0""#,
            1,
        ),
        &yaml,
    );
    assert!(e.contains("origin.rpy"), "{e}");
    let e = load_err(
        &urdf,
        &yaml.replacen("xyz: [0, 0, -0.1]", "xyz: [0, 0, 1e300]", 1),
    );
    assert!(e.contains("arms.left.ee_offset.xyz"), "{e}");
    let e = load_err(
        &urdf,
        &yaml.replacen("nominal: [0.1, 0.1]", "nominal: [0.1, 1e300]", 1),
    );
    assert!(e.contains("left arm: joint 'left_j1' value 1e300"), "{e}");
    let e = load_err(
        &urdf,
        &format!("{yaml}locked_joints: {{right_j1: 1.0e+300}}\n"),
    );
    assert!(
        e.contains("'right_j1'") && e.contains("locked value"),
        "{e}"
    );
    let e = load_err(
        &urdf,
        &yaml.replace("standing_base_height: 1.0", "standing_base_height: 1e300"),
    );
    assert!(e.contains("standing_base_height"), "{e}");
    let e = load_err(&urdf, &yaml.replace("length: 0.3", "length: .inf"));
    assert!(e.contains("footprint.length"), "{e}");
}

/// A joint with lower > upper, a zero (or overflowing) axis, a NaN origin, and an arm whose
/// chain does not reach its tip link: each refused with the field named.
#[test]
fn bad_joints_and_unreached_tips_name_the_field() {
    let urdf = toy_urdf(2, "revolute");
    let yaml = toy_yaml(2);
    let e = load_err(
        &urdf.replacen(r#"lower="-1" upper="1""#, r#"lower="0.5" upper="0.2""#, 1),
        &yaml,
    );
    assert!(
        e.contains("'left_j0'") && e.contains("limit: lower 0.5 > upper 0.2"),
        "{e}"
    );
    for axis in ["0 0 0", "1e300 1e300 0", "NaN 0 1"] {
        let e = load_err(
            &urdf.replacen(
                r#"<axis xyz="0 1 0"/>"#,
                &format!(r#"<axis xyz="{axis}"/>"#),
                1,
            ),
            &yaml,
        );
        assert!(
            e.contains("'left_j0'") && e.contains("axis:"),
            "{axis}: {e}"
        );
    }
    let e = load_err(
        &urdf.replacen(r#"xyz="0 0.2 0""#, r#"xyz="0 NaN 0""#, 1),
        &yaml,
    );
    assert!(
        e.contains("'left_j0'") && e.contains("origin.xyz: NaN"),
        "{e}"
    );
    // The right tip named as the left arm's: not below the left chain's joints, and a link that is
    // not there at all.
    let swapped = yaml.replacen("tip_link: left_l1", "tip_link: nowhere", 1);
    let e = load_err(&urdf, &swapped);
    assert!(e.contains("arms.left.tip_link 'nowhere'"), "{e}");
    let detached = urdf.replace(
        r#"<parent link="base"/><child link="right_l0"/>"#,
        r#"<parent link="left_l1"/><child link="right_l0"/>"#,
    );
    let e = load_err(
        &detached,
        &yaml.replace("base_frame: base", "base_frame: right_l0"),
    );
    assert!(
        e.contains("arms.left.tip_link 'left_l1' is not reached"),
        "{e}"
    );
}

/// Regression: `urdf: /dev/zero` read until memory ran out. Reads are bounded: the URDF, the
/// robot.yaml and meshes each have their size bound, and a longer file is refused naming it.
#[test]
fn file_reads_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = toy_yaml(2);
    if Path::new("/dev/zero").exists() {
        let p = dir.path().join("zero.yaml");
        std::fs::write(&p, yaml.replace("urdf: toy.urdf", "urdf: /dev/zero")).unwrap();
        let e = Robot::load(&p).unwrap_err();
        assert!(matches!(e, RobotError::TooLarge { .. }), "{e}");
        assert!(e.to_string().contains("/dev/zero: larger than"), "{e}");
    }
    // A sparse file one byte past the bound.
    let big = dir.path().join("big.urdf");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(MAX_URDF_BYTES + 1)
        .unwrap();
    let p = dir.path().join("big.yaml");
    std::fs::write(&p, yaml.replace("urdf: toy.urdf", "urdf: big.urdf")).unwrap();
    let e = Robot::load(&p).unwrap_err();
    assert!(e.to_string().contains("big.urdf: larger than"), "{e}");
    let e = Robot::load(Path::new("/dev/zero")).unwrap_err();
    assert!(matches!(e, RobotError::TooLarge { .. }), "{e}");
    // A mesh past its bound: an error naming the link and the file.
    let mesh = dir.path().join("m.stl");
    std::fs::File::create(&mesh)
        .unwrap()
        .set_len(trocar::robot::limits::MAX_MESH_BYTES + 1)
        .unwrap();
    std::fs::write(
        dir.path().join("toy.urdf"),
        toy_urdf(2, "revolute").replace(
            r#"<box size="0.1 0.1 0.1"/>"#,
            r#"<mesh filename="m.stl"/>"#,
        ),
    )
    .unwrap();
    let p = dir.path().join("robot.yaml");
    std::fs::write(&p, &yaml).unwrap();
    let e = Robot::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("link 'base'") && e.contains("m.stl: larger than"),
        "{e}"
    );
}

/// Regression: a deeply nested URDF overflowed the stack inside urdf-rs. The nesting is
/// bounded before parsing, and so are the links.
#[test]
fn xml_depth_and_link_count_are_bounded_before_parsing() {
    let deep = format!(
        "<robot name='x'>{}</robot>",
        "<link name='a'>".repeat(100_000)
    );
    let e = tree(&deep).unwrap_err();
    assert!(
        matches!(e, RobotError::XmlTooDeep { max } if max == MAX_XML_DEPTH),
        "{e}"
    );
    let nested_ok = format!(
        "<robot name='x'><link name='a'>{}{}</link></robot>",
        "<visual>".repeat(3),
        "</visual>".repeat(3)
    );
    assert!(!matches!(
        tree(&nested_ok),
        Err(RobotError::XmlTooDeep { .. })
    ));
    let links: String = (0..=MAX_LINKS)
        .map(|i| format!("<link name='l{i}'/>"))
        .collect();
    let e = tree(&format!("<robot name='x'>{links}</robot>")).unwrap_err();
    assert!(
        matches!(e, RobotError::TooManyLinks { max } if max == MAX_LINKS),
        "{e}"
    );
    let links: String = (0..MAX_LINKS)
        .map(|i| format!("<link name='l{i}'/>"))
        .collect();
    tree(&format!("<robot name='x'>{links}</robot>")).unwrap();
}

/// Regression: the cycle check walked up from every link (quadratic: a 100k-link chain took
/// minutes), and link poses recursed once per chain link. Both are one pass now.
#[test]
fn a_long_chain_is_checked_and_posed_in_linear_time() {
    let n = 100_000;
    let small = urdf_rs::read_from_string(
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='fixed'><parent link='a'/><child link='b'/><origin xyz='0 0 0.001'/></joint></robot>",
    )
    .unwrap();
    let mut robot = small.clone();
    // Leaf first, so that every walk up is long. (Past the link bound for files: built here, for
    // the tree constructor, which that bound does not apply to.)
    robot.links = (0..n)
        .rev()
        .map(|i| {
            let mut l = small.links[0].clone();
            l.name = format!("l{i}");
            l
        })
        .collect();
    robot.joints = (1..n)
        .map(|i| {
            let mut j = small.joints[0].clone();
            j.name = format!("j{i}");
            j.parent.link = format!("l{}", i - 1);
            j.child.link = format!("l{i}");
            j
        })
        .collect();
    let mut cyclic = robot.clone();
    let t0 = Instant::now();
    let t = UrdfTree::from_robot(robot).unwrap();
    let root = t.link("l0").unwrap();
    let poses = t.link_poses(root, |_| 0.0);
    let elapsed = t0.elapsed();
    let leaf = poses[t.link(&format!("l{}", n - 1)).unwrap()].unwrap();
    assert!((leaf.translation.z - 0.001 * (n - 1) as f64).abs() < 1e-6);
    assert!(elapsed < Duration::from_secs(5), "{elapsed:?}");
    // A cycle far down a long chain is still found.
    let mut back = small.joints[0].clone();
    back.name = "back".into();
    back.parent.link = format!("l{}", n - 1);
    back.child.link = "l0".into();
    cyclic.joints.push(back);
    let e = UrdfTree::from_robot(cyclic).unwrap_err();
    assert!(matches!(e, RobotError::Cycle(_)), "{e}");
}

/// Regression: `reach_bound` ignored prismatic travel, so the grid box and the evaluation's reach
/// cut-off could miss what a prismatic arm reaches.
#[test]
fn reach_bound_counts_prismatic_travel() {
    use trocar::kinematics::{fk_all, ArmScratch};
    let revolute = load_toy(&toy_urdf(3, "revolute"), &toy_yaml(3)).unwrap();
    let prismatic = toy_urdf(3, "revolute").replacen(
        r#"name="left_j1" type="revolute""#,
        r#"name="left_j1" type="prismatic""#,
        1,
    );
    let r = load_toy(&prismatic, &toy_yaml(3)).unwrap();
    let arm = r.arm(Side::Left);
    let (bound, without) = (arm.reach_bound(), revolute.arm(Side::Left).reach_bound());
    assert!((bound - without - 1.0).abs() < 1e-12, "{bound} {without}");
    // The slide at its end reaches past the bound that ignores it, and within the bound.
    let mut s = ArmScratch::new(arm);
    let far = (fk_all(arm, &mut s, &[0.0, -1.0, 0.0]).p - arm.shoulder()).norm();
    assert!(
        far > without + 0.5 && far <= bound,
        "{far} vs {without}, {bound}"
    );
}

/// Joint values past their kind's physical bound are refused naming the joint (`fk --json` printed
/// null positions for them).
#[test]
fn arm_values_past_the_physical_bound_are_refused() {
    let r = load_toy(&toy_urdf(2, "revolute"), &toy_yaml(2)).unwrap();
    r.check_arm_values(Side::Left, &[3.0, -12.0]).unwrap();
    let e = r
        .check_arm_values(Side::Left, &[0.0, 1e300])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("left arm: joint 'left_j1' value 1e300 is not a number within ±4π rad"),
        "{e}"
    );
}
