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
    let Ok(yaml_path) = trocar::robot::resolve_robot("g1") else {
        eprintln!("skipped: robots/g1 not present");
        return;
    };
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
        let Ok(path) = trocar::robot::resolve_robot(name) else {
            eprintln!("skipped: robots/{name} not present");
            continue;
        };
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
    let Ok(path) = trocar::robot::resolve_robot("g1") else {
        return;
    };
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
