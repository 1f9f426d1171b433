//! Mesh collision geometry: STL convex hulls, `package://` and relative paths, missing meshes reported.

use std::path::Path;
use trocar::robot::{Robot, RobotConfig};

const CUBE_STL: &str = "solid c
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0.1 0.2 0.3
endloop
endfacet
facet normal 0 0 1
outer loop
vertex 0 0.2 0
vertex 0 0 0.3
vertex 0.1 0.2 0
endloop
endfacet
endsolid c
";

fn yaml(urdf: &str) -> String {
    format!(
        "name: t\nurdf: {urdf}\nbase_frame: base\nstanding_base_height: 1.0\nfootprint: {{length: 0.3, width: 0.3}}\narms:\n  left:\n    tip_link: l\n    joints: [jl]\n    ee_frame: le\n    nominal: [0]\n  right:\n    tip_link: r\n    joints: [jr]\n    ee_frame: re\n    nominal: [0]\n"
    )
}

fn urdf(mesh_uri: &str) -> String {
    let j = |n: &str, c: &str| {
        format!(
            r#"<joint name="{n}" type="revolute"><parent link="base"/><child link="{c}"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
        )
    };
    format!(
        r#"<robot name="t"><link name="base"><collision><geometry><mesh filename="{mesh_uri}" scale="2 2 2"/></geometry></collision></link><link name="l"/><link name="r"/>{}{}</robot>"#,
        j("jl", "l"),
        j("jr", "r")
    )
}

#[test]
fn package_and_relative_mesh_paths_resolve_to_hulls() {
    let dir = std::env::temp_dir().join(format!("trocar-mesh-{}", std::process::id()));
    let pkg = dir.join("my_robot_description");
    std::fs::create_dir_all(pkg.join("urdf")).unwrap();
    std::fs::create_dir_all(pkg.join("meshes")).unwrap();
    std::fs::write(pkg.join("meshes/part.stl"), CUBE_STL).unwrap();
    for uri in [
        "package://my_robot_description/meshes/part.stl",
        "../meshes/part.stl",
    ] {
        std::fs::write(pkg.join("urdf/t.urdf"), urdf(uri)).unwrap();
        std::fs::write(pkg.join("urdf/robot.yaml"), yaml("t.urdf")).unwrap();
        let r = Robot::load(&pkg.join("urdf/robot.yaml")).unwrap();
        assert!(r.missing_meshes.is_empty(), "{uri}: {:?}", r.missing_meshes);
        assert_eq!(r.shapes.len(), 1);
        let aabb = r.shapes[0].shape.compute_local_aabb();
        // scale 2: the hull spans 0.2 x 0.4 x 0.6.
        assert!(
            (aabb.maxs.x - 0.2).abs() < 1e-6
                && (aabb.maxs.y - 0.4).abs() < 1e-6
                && (aabb.maxs.z - 0.6).abs() < 1e-6,
            "{uri}: {aabb:?}"
        );
    }
    // A missing mesh is reported, not fatal.
    std::fs::write(
        pkg.join("urdf/t.urdf"),
        urdf("package://my_robot_description/meshes/nope.stl"),
    )
    .unwrap();
    let r = Robot::load(&pkg.join("urdf/robot.yaml")).unwrap();
    assert_eq!(r.missing_meshes.len(), 1);
    // A corrupt mesh is an error naming the link.
    std::fs::write(pkg.join("meshes/part.stl"), "solid broken\nfacet normal\n").unwrap();
    std::fs::write(pkg.join("urdf/t.urdf"), urdf("../meshes/part.stl")).unwrap();
    let e = Robot::load(&pkg.join("urdf/robot.yaml")).unwrap_err();
    assert!(e.to_string().contains("link 'base'"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A capability map is keyed by the model hash: a robot whose URDF is unchanged but whose
/// collision mesh was replaced must not match the maps built on the old mesh.
#[test]
fn the_model_hash_follows_the_collision_meshes() {
    let dir = std::env::temp_dir().join(format!("trocar-mesh-hash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("t.urdf"), urdf("part.stl")).unwrap();
    std::fs::write(dir.join("robot.yaml"), yaml("t.urdf")).unwrap();
    std::fs::write(dir.join("part.stl"), CUBE_STL).unwrap();
    let first = Robot::load(&dir.join("robot.yaml")).unwrap().model_hash;
    let again = Robot::load(&dir.join("robot.yaml")).unwrap().model_hash;
    assert_eq!(first, again, "the hash is not deterministic");
    std::fs::write(
        dir.join("part.stl"),
        CUBE_STL.replace("vertex 0.1 0.2 0.3", "vertex 0.1 0.2 0.31"),
    )
    .unwrap();
    let moved = Robot::load(&dir.join("robot.yaml")).unwrap().model_hash;
    assert_ne!(first, moved, "a changed mesh kept the model hash");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn original_g1_loads_with_its_stl_meshes() {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots/unitree/g1_description");
    assert!(
        dir.is_dir(),
        "{} is missing: this test needs the shared fixtures",
        dir.display()
    );
    let y = "name: g1o\nurdf: g1_29dof_rev_1_0.urdf\nbase_frame: pelvis\nstanding_base_height: 0.79\nfootprint: {length: 0.3, width: 0.5}\narms:\n  left:\n    tip_link: left_wrist_yaw_link\n    joints: [left_shoulder_pitch_joint]\n    ee_frame: le\n    nominal: [0]\n  right:\n    tip_link: right_wrist_yaw_link\n    joints: [right_shoulder_pitch_joint]\n    ee_frame: re\n    nominal: [0]\n";
    let cfg = RobotConfig::from_yaml(y, Path::new("inline")).unwrap();
    let text = std::fs::read_to_string(dir.join("g1_29dof_rev_1_0.urdf")).unwrap();
    let r = Robot::from_parts(cfg, &text, &|uri| {
        let p = dir.join(uri);
        p.is_file().then_some(p)
    })
    .unwrap();
    assert!(r.missing_meshes.is_empty(), "{:?}", r.missing_meshes);
    let meshes = r
        .shapes
        .iter()
        .filter(|s| s.shape.as_convex_polyhedron().is_some())
        .count();
    assert!(meshes >= 20, "{meshes} mesh hulls");
}
