//! The seed corpus and the regression files: each gives a value or a clear error in every target,
//! and each regression file (a defect found by fuzzing, or one of issue 24's, now fixed) gives the
//! refusal that names what is wrong.

use std::path::{Path, PathBuf};
use trocar_fuzz::engine::{run_one, LOCK};
use trocar_fuzz::targets;

fn dir(sub: &str, target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(sub).join(target)
}

fn files(sub: &str, target: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir(sub, target))
        .map(|rd| rd.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn every_target_has_seeds_and_every_seed_runs_clean() {
    let _g = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    for t in targets::all() {
        let seeds = files("corpus", t.name);
        assert!(!seeds.is_empty(), "no seeds for {}", t.name);
        let mut ok = 0;
        for f in seeds.iter().chain(&files("regressions", t.name)) {
            let input = std::fs::read(f).unwrap();
            match run_one(&t, &input) {
                Ok(Ok(())) => ok += 1,
                Ok(Err(e)) => assert!(!e.trim().is_empty(), "{}", f.display()),
                Err(fail) => panic!("{}: {} {}", f.display(), fail.kind, fail.message),
            }
        }
        assert!(ok > 0, "no seed of {} gives a value", t.name);
    }
}

/// Each regression file with what its refusal must say.
const EXPECTED: &[(&str, &str, &str)] = &[
    (
        "robot",
        "issue24-13-joint-arm",
        "arms.left.joints has 13 joints; at most 12",
    ),
    (
        "robot",
        "issue24-negative-cylinder-length",
        "cylinder length: -0.2 is not a positive number",
    ),
    (
        "robot",
        "issue24-1e300-limit",
        "limit.upper: 1e300 is not a number within",
    ),
    (
        "robot",
        "issue24-1e300-origin",
        "origin.xyz: 1e300 is not a number within",
    ),
    (
        "robot",
        "issue24-1e300-ee-offset",
        "ee_offset.xyz: -1e300 is not a number within",
    ),
    ("robot", "issue24-urdf-dev-zero", "/dev/zero: larger than"),
    (
        "robot",
        "issue24-prismatic-travel",
        "limit.upper: 101.0 is not a number within ±100 m",
    ),
    (
        "robot",
        "issue24-tip-not-reached",
        "is not on the chain from 'base' to 'right_l1'",
    ),
    (
        "robot",
        "issue24-lower-above-upper",
        "limit: lower 1.0 > upper -1.0",
    ),
    (
        "robot",
        "issue24-zero-axis",
        "axis: [0.0, 0.0, 0.0] is zero or not finite",
    ),
    (
        "robot",
        "issue24-nan-origin",
        "origin.xyz: NaN is not a number within",
    ),
    ("urdf", "issue24-deeply-nested", "nested deeper than 32"),
    (
        "urdf",
        "issue24-too-many-links",
        "more than 4096 links or joints",
    ),
    (
        "robot_yaml",
        "fuzz-deep-flow-nesting",
        "collections nested deeper than 64",
    ),
    (
        "capmap_header",
        "fuzz-inverse-bits-past-voxels",
        "inverse_bits hold",
    ),
    (
        "capmap_header",
        "fuzz-grid-before-sections",
        "section 'voxel_bits' has 984 bytes",
    ),
    (
        "robot_yaml",
        "fuzz-apostrophe-then-deep-nesting",
        "collections nested deeper than 64",
    ),
    (
        "procedure",
        "fuzz-cone-aim-1e300",
        "cone.aim: -1e300 is not a finite number within ±100 m",
    ),
    (
        "procedure",
        "fuzz-room-100-km",
        "room.x: [-3, 100000] m leaves the bound of ±50 m",
    ),
    ("port_targets", "fuzz-long-tool-name", "is not a tool name"),
];

#[test]
fn regressions_are_refused_with_the_field_named() {
    let _g = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    for (target, file, expected) in EXPECTED {
        let t = targets::find(target).unwrap();
        let path = dir("regressions", target).join(file);
        let input = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let t0 = std::time::Instant::now();
        match run_one(&t, &input) {
            Ok(Err(e)) => assert!(e.contains(expected), "{target}/{file}: {e}"),
            Ok(Ok(())) => panic!("{target}/{file} was accepted"),
            Err(fail) => panic!("{target}/{file}: {} {}", fail.kind, fail.message),
        }
        assert!(
            t0.elapsed().as_secs_f64() < 1.0,
            "{target}/{file} took {:?}",
            t0.elapsed()
        );
    }
    // The long chain of issue 24 loads (in linear time).
    let chain = std::fs::read(dir("regressions", "urdf").join("issue24-long-chain")).unwrap();
    let t0 = std::time::Instant::now();
    assert!(matches!(
        run_one(&targets::find("urdf").unwrap(), &chain),
        Ok(Ok(()))
    ));
    assert!(t0.elapsed().as_secs_f64() < 1.0);
    for t in targets::all() {
        for f in files("regressions", t.name) {
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            let listed = EXPECTED
                .iter()
                .any(|(tt, ff, _)| *tt == t.name && *ff == name);
            assert!(
                listed || name == "issue24-long-chain",
                "{}/{name} has no expectation",
                t.name
            );
        }
    }
}
