//! The `robot info`, `fk` and `ik` JSON contracts and their bad-input behaviour (exit 2, one line).

mod common;

use serde_json::Value;
use std::process::{Command, Output};

fn trocar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(args)
        .output()
        .unwrap()
}

fn json(args: &[&str]) -> Value {
    common::parsed(&trocar(args), args)
}

/// Exit code 2 with a single-line message containing `needle`.
fn refused(args: &[&str], needle: &str) {
    common::refused_in_one_line(&trocar(args), args, needle);
}

#[test]
fn robot_info_lists_arms() {
    let v = json(&["robot", "info", "--robot", "g1", "--json"]);
    assert_eq!(v["base_frame"], "pelvis");
    for side in ["left", "right"] {
        let arm = &v["arms"][side];
        assert_eq!(arm["joints"].as_array().unwrap().len(), 7);
        assert_eq!(arm["limits"].as_array().unwrap().len(), 7);
        assert!(arm["ee_frame"].as_str().unwrap().starts_with(side));
    }
    let v = json(&["robot", "info", "--robot", "h1", "--json"]);
    assert_eq!(v["arms"]["left"]["dof"], 4);
}

#[test]
fn fk_then_ik_round_trip_through_the_cli() {
    let q = "0.2,0.3,-0.1,0.8,0.1,-0.2,0.3";
    let v = json(&[
        "fk", "--robot", "g1", "--arm", "left", "--joints", q, "--json",
    ]);
    assert_eq!(v["frame"], "pelvis");
    assert!(v["collision"].is_boolean());
    let p: Vec<f64> = v["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let o: Vec<f64> = v["quaternion"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!((p.len(), o.len()), (3, 4));
    let pose = format!(
        "{},{},{},{},{},{},{}",
        p[0], p[1], p[2], o[0], o[1], o[2], o[3]
    );
    let v = json(&[
        "ik",
        "--robot",
        "g1",
        "--arm",
        "left",
        "--pose",
        &pose,
        "--max-solutions",
        "3",
        "--json",
    ]);
    let sols = v["solutions"].as_array().unwrap();
    assert!(!sols.is_empty());
    for s in sols {
        assert!(s["position_error"].as_f64().unwrap() < 1e-4);
        assert!(s["angle_error"].as_f64().unwrap() < 1e-3);
        assert!(s["collision"].is_boolean());
        // Re-check by FK through the CLI.
        let joints: Vec<String> = s["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(std::string::ToString::to_string)
            .collect();
        let w = json(&[
            "fk",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--joints",
            &joints.join(","),
            "--json",
        ]);
        for k in 0..3 {
            assert!((w["position"][k].as_f64().unwrap() - p[k]).abs() < 1e-4);
        }
    }
}

#[test]
fn unreachable_is_an_empty_list_not_an_error() {
    let v = json(&[
        "ik",
        "--robot",
        "g1",
        "--arm",
        "right",
        "--pose",
        "3,0,0,0,0,0,1",
        "--json",
    ]);
    assert_eq!(v["solutions"].as_array().unwrap().len(), 0);
    let v = json(&[
        "ik",
        "--robot",
        "h1",
        "--arm",
        "left",
        "--pose",
        "0.2,0.25,0.0,0,0,0,1",
        "--position-only",
        "--json",
    ]);
    assert!(v["solutions"].is_array());
}

#[test]
fn quaternion_is_normalized_within_tolerance_and_refused_beyond() {
    json(&[
        "ik",
        "--robot",
        "g1",
        "--arm",
        "left",
        "--pose",
        "0.2,0.2,0.1,0,0,0,1.0000005",
        "--json",
    ]);
    refused(
        &[
            "ik",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--pose",
            "0.2,0.2,0.1,0,0,0,1.01",
            "--json",
        ],
        "quaternion norm",
    );
}

#[test]
fn bad_input_exits_2_with_one_line() {
    refused(
        &[
            "fk", "--robot", "nosuch", "--arm", "left", "--joints", "0", "--json",
        ],
        "unknown robot 'nosuch'",
    );
    refused(
        &[
            "fk", "--robot", "g1", "--arm", "middle", "--joints", "0", "--json",
        ],
        "unknown arm 'middle'",
    );
    refused(
        &[
            "fk", "--robot", "g1", "--arm", "left", "--joints", "0,0,0", "--json",
        ],
        "has 7 joints, got 3",
    );
    refused(
        &[
            "fk",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--joints",
            "0,0,0,NaN,0,0,0",
            "--json",
        ],
        "not finite",
    );
    refused(
        &[
            "fk",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--joints",
            "0,0,x,0,0,0,0",
            "--json",
        ],
        "not a number",
    );
    refused(
        &[
            "ik",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--pose",
            "0,0,0,0,0,1",
            "--json",
        ],
        "7 numbers",
    );
    refused(
        &[
            "ik",
            "--robot",
            "g1",
            "--arm",
            "left",
            "--pose",
            "0,0,inf,0,0,0,1",
            "--json",
        ],
        "not finite",
    );
}

#[test]
fn robot_can_be_a_path_to_a_robot_yaml() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/h1/robot.yaml");
    let v = json(&["robot", "info", "--robot", path, "--json"]);
    assert_eq!(v["name"], "h1");
}

/// Regression: `trocar robot info --json | head -c 10` panicked with "failed printing to stdout:
/// Broken pipe". A closed stdout must end the process quietly.
#[cfg(unix)]
#[test]
fn closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(["robot", "info", "--robot", "g1", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before the first write
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// The project's G1 copied into a fresh temporary directory with `edit(urdf, robot.yaml)`
/// applied; the path of the robot.yaml.
fn edited_g1(edit: impl Fn(&mut String, &mut String)) -> (tempfile::TempDir, String) {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/g1");
    let mut urdf = std::fs::read_to_string(format!("{src}/g1.urdf")).unwrap();
    let mut yaml = std::fs::read_to_string(format!("{src}/robot.yaml")).unwrap();
    edit(&mut urdf, &mut yaml);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("g1.urdf"), urdf).unwrap();
    std::fs::write(dir.path().join("robot.yaml"), yaml).unwrap();
    let path = dir.path().join("robot.yaml").to_str().unwrap().to_string();
    (dir, path)
}

/// Regressions of a mutation run of the CLI, each a panic or `null` output before: a 13-joint arm
/// (`ik` asserted), a cylinder of negative length (parry panicked in `robot info`, `fk`, `ik`),
/// joint values too large for the output (`fk --json` printed null positions), and an unbounded
/// `--max-solutions`.
#[test]
fn hostile_robots_values_and_counts_are_refused_in_one_line() {
    let (_d, ok) = edited_g1(|_, _| ());
    let q7 = "0,0,0,0,0,0,0";
    json(&[
        "fk", "--robot", &ok, "--arm", "left", "--joints", q7, "--json",
    ]);
    // (The count is checked before the names or the nominal values.)
    let (_d, thirteen) = edited_g1(|_, yaml| {
        let seven = yaml.lines().find(|l| l.contains("joints: [left_")).unwrap();
        let names = vec!["left_elbow_joint"; 13].join(", ");
        *yaml = yaml.replace(seven, &format!("    joints: [{names}]"));
    });
    let pose = ["--pose", "0.3,0.2,0,0,0,0,1", "--position-only"];
    refused(
        &[&["ik", "--robot", &thirteen, "--arm", "left"][..], &pose].concat(),
        "arms.left.joints has 13 joints; at most 12 are supported",
    );
    let (_d, cylinder) = edited_g1(|urdf, _| {
        *urdf = urdf.replacen(r#"length="0.0515""#, r#"length="-0.0515""#, 1);
    });
    let needle = "cylinder length: -0.0515 is not a positive number";
    refused(&["robot", "info", "--robot", &cylinder, "--json"], needle);
    refused(
        &["fk", "--robot", &cylinder, "--arm", "left", "--joints", q7],
        needle,
    );
    refused(
        &[&["ik", "--robot", &cylinder, "--arm", "left"][..], &pose].concat(),
        needle,
    );
    for (q, needle) in [
        (
            "0,0,0,0,0,0,1e300",
            "--joints: left arm: joint 'left_wrist_yaw_joint' value 1e300 is not a number within ±4π rad",
        ),
        ("-13,0,0,0,0,0,0", "joint 'left_shoulder_pitch_joint' value -13.0"),
    ] {
        refused(
            &[
                "fk", "--robot", &ok, "--arm", "left", "--joints", q, "--json",
            ],
            needle,
        );
    }
    refused(
        &[
            "ik",
            "--robot",
            &ok,
            "--arm",
            "left",
            "--pose",
            "1e300,0,0,0,0,0,1",
        ],
        "--pose: position 1e300 is not within ±100 m",
    );
    let ik = |n: &'static str| {
        [
            &["ik", "--robot", &ok, "--arm", "left", "--max-solutions", n][..],
            &pose,
        ]
        .concat()
    };
    refused(
        &ik("1001"),
        "--max-solutions: 1001 is more than the maximum 1000",
    );
    refused(&ik("18446744073709551615"), "the maximum 1000");
    json(&[&ik("3")[..], &["--json"]].concat());
}
