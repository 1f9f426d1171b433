//! Shared helpers of the capmap tests: a small inline two-arm robot (no files needed) and the
//! project's robots.

#![allow(dead_code)]

use std::path::Path;
use trocar::robot::{resolve_robot, Robot, RobotConfig};

const TOY_URDF: &str = r#"<robot name="toy">
  <link name="pelvis"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.2 0.25 0.4"/></geometry></collision></link>
  <link name="head"><collision><geometry><sphere radius="0.08"/></geometry></collision></link>
  <joint name="neck" type="fixed"><parent link="pelvis"/><child link="head"/><origin xyz="0 0 0.42"/></joint>
  ARMS
</robot>"#;

fn arm(side: &str, y: f64) -> String {
    format!(
        r#"
  <link name="{s}_upper"><collision><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.03" length="0.16"/></geometry></collision></link>
  <link name="{s}_roll"/>
  <link name="{s}_fore"><collision><origin xyz="0.09 0 0"/><geometry><box size="0.14 0.04 0.04"/></geometry></collision></link>
  <link name="{s}_hand"/>
  <joint name="{s}_pitch" type="revolute"><parent link="pelvis"/><child link="{s}_roll"/><origin xyz="0 {y} 0.25"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="{s}_roll_j" type="revolute"><parent link="{s}_roll"/><child link="{s}_upper"/><axis xyz="1 0 0"/><limit lower="{rl}" upper="{ru}" effort="1" velocity="1"/></joint>
  <joint name="{s}_elbow" type="revolute"><parent link="{s}_upper"/><child link="{s}_fore"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-2.0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="{s}_wrist" type="revolute"><parent link="{s}_fore"/><child link="{s}_hand"/><origin xyz="0.18 0 0"/><axis xyz="1 0 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
"#,
        s = side,
        y = y,
        rl = if y > 0.0 { -0.3 } else { -1.6 },
        ru = if y > 0.0 { 1.6 } else { 0.3 },
    )
}

/// A 4-DoF-per-arm mirror-symmetric toy humanoid; `tag` goes into the URDF text (a comment), so two
/// tags give two model hashes.
pub fn toy_robot(tag: &str) -> Robot {
    let urdf = TOY_URDF.replace("ARMS", &(arm("left", 0.18) + &arm("right", -0.18)))
        + &format!("<!-- {tag} -->\n");
    let yaml = r#"name: toy
urdf: toy.urdf
base_frame: pelvis
standing_base_height: 1.0
footprint: { length: 0.3, width: 0.5 }
arms:
  left:
    tip_link: left_hand
    joints: [left_pitch, left_roll_j, left_elbow, left_wrist]
    ee_frame: left_ee
    nominal: [0.0, 0.3, -0.5, 0.0]
  right:
    tip_link: right_hand
    joints: [right_pitch, right_roll_j, right_elbow, right_wrist]
    ee_frame: right_ee
    nominal: [0.0, -0.3, -0.5, 0.0]
allowed_collisions:
  - [pelvis, left_upper]
  - [pelvis, right_upper]
"#;
    let cfg = RobotConfig::from_yaml(yaml, Path::new("toy.yaml")).unwrap();
    Robot::from_parts(cfg, &urdf, &|_| None).unwrap()
}

/// A project robot (robots/<name>, part of the repository: a required fixture).
pub fn project_robot(name: &str) -> Robot {
    Robot::load(&resolve_robot(name).unwrap()).unwrap()
}
