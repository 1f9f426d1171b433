//! Defects found by fuzzing (`fuzz/`, BENCHMARKS.md), each refused now with its own message; the
//! inputs are also replayed from `fuzz/regressions/` by the fuzz crate's tests.

mod capmap_common;

use std::path::Path;
use std::time::Instant;
use trocar::capmap::{build, file, BuildOptions, CapmapError, GridParams, Sampler};
use trocar::placement::method::PlanOptions;
use trocar::robot::{RobotConfig, Side};
use trocar::task::procedure::{procedures_dir, Procedure};
use trocar::task::tool::Tool;

/// Deep flow nesting made the YAML parser quadratic: 55 kB of '{' took over a second, 1 MiB
/// minutes. Every YAML reader now refuses it at once.
#[test]
fn deeply_nested_yaml_is_refused_at_once_by_every_reader() {
    let deep = "a: ".to_string() + &"{".repeat(1 << 20);
    let t0 = Instant::now();
    let robot = RobotConfig::from_yaml(&deep, Path::new("robot.yaml"))
        .unwrap_err()
        .to_string();
    let tool = Tool::from_yaml(&deep, Path::new("tool.yaml"))
        .unwrap_err()
        .to_string();
    let plan = PlanOptions::from_yaml(&deep).unwrap_err().to_string();
    let procedure = Procedure::from_yaml(&deep, Path::new("p.yaml"))
        .unwrap_err()
        .to_string();
    for e in [&robot, &tool, &plan, &procedure] {
        assert!(e.contains("collections nested deeper than 64"), "{e}");
    }
    assert!(t0.elapsed().as_secs_f64() < 1.0, "{:?}", t0.elapsed());
}

fn chole_with(from: &str, to: &str) -> String {
    let path = procedures_dir().join("cholecystectomy.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from}");
    let e = Procedure::from_yaml(&text.replacen(from, to, 1), &path).unwrap_err();
    e.to_string()
}

/// A cone aim of 1e300 overflowed the axis norm into NaN and panicked a clamp when sampling; a
/// room of 100 km made the base grid run for seconds (and the planner's for ever).
#[test]
fn procedure_lengths_and_room_are_bounded() {
    let e = chole_with("x: [-3.0, 3.0]", "x: [-3.0, 100000]");
    assert!(
        e.contains("room.x: [-3, 100000] m leaves the bound of ±50 m"),
        "{e}"
    );
    let e = chole_with("aim: [0.36, 0.08, 0.14]", "aim: [-1e300, 0.08, 0.14]");
    assert!(
        e.contains("cone.aim: -1e300 is not a finite number within ±100 m"),
        "{e}"
    );
    let e = chole_with("r_max: 0.2663", "r_max: 1e9");
    assert!(
        e.contains("cone.r_max: 1000000000.0 is not a finite number within ±100 m"),
        "{e}"
    );
}

/// A checksum-valid map whose inverse bits set a compact voxel past the map's voxels panicked
/// the inverse walk (index out of bounds); the loader now checks the bits against each other.
#[test]
fn inverse_bits_that_disagree_with_the_voxel_bits_are_refused() {
    let robot = capmap_common::toy_robot("fuzz");
    let opts = BuildOptions {
        grid: GridParams {
            voxel: 0.08,
            directions: 12,
            rolls: 2,
        },
        sampler: Sampler::Random,
        samples: Some(20_000),
        ..BuildOptions::default()
    };
    let (map, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
    let good = file::to_bytes(&map);
    file::from_bytes(&good, Path::new("good")).unwrap();
    let meta_len = u32::from_le_bytes(good[12..16].try_into().unwrap()) as usize;
    let inv = &map.meta().sections[6];
    assert_eq!(inv.name, "inverse_bits");
    // Set the last bit of the first orientation's row: a padding bit past the compact voxels.
    let voxels = map.reachable_voxel_count();
    assert!(voxels % 64 != 0, "the row has padding bits");
    let mut bad = good.clone();
    let word = 64 + meta_len + inv.offset as usize + 8 * voxels.div_ceil(64) - 8;
    bad[word + 7] |= 0x80;
    let mut h = crc32fast::Hasher::new();
    h.update(&bad[..24]);
    h.update(&[0; 4]);
    h.update(&bad[28..]);
    bad[24..28].copy_from_slice(&h.finalize().to_le_bytes());
    match file::from_bytes(&bad, Path::new("bad")) {
        Err(CapmapError::BadHeader { message, .. }) => {
            assert!(message.contains("inverse_bits hold"), "{message}");
        }
        other => panic!("accepted or another error: {other:?}"),
    }
}
