//! `trocar place` and `trocar reproduce`: the JSON contract, bad input, an independent re-evaluation
//! of a reported reach from scratch, and the reference's qualitative findings on a quick reproduce.
//!
//! Quick maps are built once into a cache under the test target directory (`TROCAR_CACHE_DIR`).

use nalgebra::Isometry3;
mod common;

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};
use trocar::geometry::iso_xyz_rpy;
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{
    fk_all, ik, ArmScratch, CollisionScratch, IkOptions, IkTarget, SelfCollision,
};
use trocar::placement::targets::{ConeTargets, TargetGenerator};
use trocar::robot::{resolve_robot, Robot, Side};
use trocar::task::base_region::BasePose;
use trocar::task::procedure::Procedure;

fn cache() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("place-cli-cache")
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(args)
        .env("TROCAR_CACHE_DIR", cache())
        .output()
        .unwrap()
}

/// Build the quick maps once (other tests wait), so parallel tests do not all build them.
fn warm() {
    static DONE: OnceLock<()> = OnceLock::new();
    static LOCK: Mutex<()> = Mutex::new(());
    let _g = LOCK.lock().unwrap();
    DONE.get_or_init(|| {
        for r in ["g1", "h1", "h1_2"] {
            let out = run(&[
                "place",
                "--procedure",
                "inguinal_hernia",
                "--robots",
                &format!("{r},{r}"),
                "--method",
                "heuristic",
                "--quick",
                "--samples",
                "5",
                "--json",
            ]);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    });
}

fn json(args: &[&str]) -> Value {
    warm();
    common::parsed(&run(args), args)
}

/// Exit code 2 with a single-line message containing `needle`.
fn refused(args: &[&str], needle: &str) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    let last = err.trim_end().lines().last().unwrap_or("");
    assert!(last.starts_with("trocar: error:"), "{args:?}: '{err}'");
    assert!(err.contains(needle), "{args:?}: '{err}' lacks '{needle}'");
}

#[test]
fn place_json_contract() {
    let v = json(&[
        "place",
        "--procedure",
        "cholecystectomy",
        "--robots",
        "h1_2,h1_2",
        "--method",
        "base-mount",
        "--quick",
        "--samples",
        "60",
        "--json",
    ]);
    assert_eq!(v["status"], "feasible");
    assert_eq!(v["method"], "base-mount");
    let h = v["table_height"].as_f64().unwrap();
    assert!((0.6..=1.0).contains(&h));
    let humanoids = v["humanoids"].as_array().unwrap();
    assert_eq!(humanoids.len(), 2);
    let mut ports = Vec::new();
    for hu in humanoids {
        for k in ["x", "y", "z", "yaw"] {
            assert!(hu["base"][k].as_f64().unwrap().is_finite());
        }
        for side in ["left", "right"] {
            let m = &hu["mounts"][side];
            assert_eq!(m["rpy"].as_array().unwrap().len(), 3);
            assert_eq!(m["translation"].as_array().unwrap().len(), 3);
            for a in m["rpy_deg"].as_array().unwrap() {
                assert!(a.as_f64().unwrap().abs() <= 30.0 + 1e-9);
            }
        }
        for p in hu["ports"].as_array().unwrap() {
            let reach = p["reach"].as_f64().unwrap();
            let pred = p["predicted"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&reach) && (0.0..=1.0).contains(&pred));
            assert_eq!(p["samples"], 60);
            ports.push(p["port"].as_u64().unwrap());
        }
    }
    ports.sort();
    assert_eq!(ports, vec![1, 2, 3, 4]);
    assert_eq!(v["evaluation"]["tolerance"]["position_m"], 0.001);
    assert_eq!(v["evaluation"]["tolerance"]["angle_deg"], 1.0);
}

#[test]
fn bad_input_is_refused_with_one_line() {
    // Counts past their bounds, refused before any map is loaded.
    let place = [
        "place",
        "--procedure",
        "cholecystectomy",
        "--robots",
        "g1,g1",
        "--quick",
    ];
    refused(
        &[&place[..], &["--samples", "100001"]].concat(),
        "--samples: 100001 is more than the maximum 100000",
    );
    refused(
        &[&place[..], &["--verify", "18446744073709551615"]].concat(),
        "--verify: 18446744073709551615 is more than the maximum 100000",
    );
    refused(
        &["reproduce", "--quick", "--samples", "100001"],
        "--samples: 100001 is more than the maximum 100000",
    );
    refused(
        &["place", "--procedure", "appendectomy", "--robots", "g1,g1"],
        "unknown procedure 'appendectomy'",
    );
    refused(
        &[
            "place",
            "--procedure",
            "cholecystectomy",
            "--robots",
            "g1,r2d2",
        ],
        "unknown robot 'r2d2'",
    );
    refused(
        &["place", "--procedure", "cholecystectomy", "--robots", "g1"],
        "has 4 ports, but 1 robot(s) have only 2 arms",
    );
    refused(
        &[
            "place",
            "--procedure",
            "cholecystectomy",
            "--robots",
            "g1,g1,g1",
        ],
        "2 humanoid(s), but 3 robot(s)",
    );
    refused(
        &[
            "place",
            "--procedure",
            "cholecystectomy",
            "--robots",
            "g1,g1",
            "--method",
            "teleport",
        ],
        "unknown method 'teleport'",
    );
    // A procedure whose room leaves no floor beside the table.
    let src = trocar::task::procedure::resolve_procedure("cholecystectomy").unwrap();
    let text = std::fs::read_to_string(&src)
        .unwrap()
        .replace("x: [-3.0, 3.0]", "x: [-1.0, 1.0]")
        .replace("y: [-2.5, 2.5]", "y: [-0.4, 0.4]")
        .replace(
            "tool: wristed",
            &format!(
                "tool: {}",
                trocar::task::tool::resolve_tool("wristed", None)
                    .unwrap()
                    .display()
            ),
        )
        .replace(
            "tool: endoscope",
            &format!(
                "tool: {}",
                trocar::task::tool::resolve_tool("endoscope", None)
                    .unwrap()
                    .display()
            ),
        );
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tight.yaml");
    std::fs::write(&p, text).unwrap();
    warm();
    refused(
        &[
            "place",
            "--procedure",
            p.to_str().unwrap(),
            "--robots",
            "g1,g1",
            "--quick",
            "--samples",
            "5",
        ],
        "empty admissible base region",
    );
}

/// Fresh IK (random restarts only, no map) for the first `n` targets of a port at a placement.
fn fresh_rate(
    robot: &Robot,
    side: Side,
    world_from_base: &Isometry3<f64>,
    ee_from_t0: &Isometry3<f64>,
    targets: &[trocar::placement::targets::Target],
    shift: f64,
    n: usize,
) -> f64 {
    let arm = robot.arm(side);
    let coll = SelfCollision::new(robot, side);
    let base_from_world = world_from_base.inverse();
    let t0_from_ee = ee_from_t0.inverse();
    let hits: usize = std::thread::scope(|s| {
        let chunks: Vec<_> = targets[..n].chunks(n.div_ceil(2)).collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .enumerate()
            .map(|(ci, chunk)| {
                let (arm, coll) = (arm.clone(), &coll);
                s.spawn(move || {
                    let mut scratch = IkScratch::new(&arm);
                    let mut fk = ArmScratch::new(&arm);
                    let mut cs = CollisionScratch::default();
                    let mut hits = 0;
                    for (i, t) in chunk.iter().enumerate() {
                        let reached = t.world_from_t0.iter().enumerate().any(|(k, t0)| {
                            let mut w = *t0;
                            w.translation.vector.z += shift;
                            let pose = base_from_world * w * t0_from_ee;
                            let opts = IkOptions {
                                max_attempts: 32,
                                max_iterations: 100,
                                position_tolerance: 1e-3,
                                angle_tolerance: 1f64.to_radians(),
                                seed: (ci * 100_000 + i * 64 + k) as u64 ^ 0xabcd,
                                ..IkOptions::default()
                            };
                            let mut accept = |q: &[f64]| {
                                fk_all(&arm, &mut fk, q);
                                !coll.check(&fk, &mut cs)
                            };
                            !ik(
                                &arm,
                                &mut scratch,
                                &IkTarget::Pose(pose),
                                &opts,
                                &[],
                                &mut accept,
                            )
                            .solutions
                            .is_empty()
                        });
                        hits += usize::from(reached);
                    }
                    hits
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).sum()
    });
    hits as f64 / n as f64
}

#[test]
fn reported_reach_agrees_with_a_fresh_ik_re_evaluation() {
    const N: usize = 500;
    let seed = 3;
    let v = json(&[
        "place",
        "--procedure",
        "cholecystectomy",
        "--robots",
        "h1_2,h1_2",
        "--method",
        "base-mount",
        "--quick",
        "--samples",
        "500",
        "--seed",
        "3",
        "--json",
    ]);
    assert_eq!(v["status"], "feasible");
    let robot = Robot::load(&resolve_robot("h1_2").unwrap()).unwrap();
    let p = Procedure::load_named("cholecystectomy").unwrap();
    // The same evaluation targets as `trocar place --samples 500 --seed 3`.
    let eval = ConeTargets::default().generate(&p, N, seed).unwrap();
    let h = v["table_height"].as_f64().unwrap();
    for hu in v["humanoids"].as_array().unwrap() {
        let b = &hu["base"];
        let base = BasePose {
            x: b["x"].as_f64().unwrap(),
            y: b["y"].as_f64().unwrap(),
            z: b["z"].as_f64().unwrap(),
            yaw: b["yaw"].as_f64().unwrap(),
        };
        for port in hu["ports"].as_array().unwrap() {
            let id = port["port"].as_u64().unwrap() as usize;
            let side: Side = port["arm"].as_str().unwrap().parse().unwrap();
            let m = &hu["mounts"][side.name()];
            let rpy: Vec<f64> = m["rpy"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let t: Vec<f64> = m["translation"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let ee_from_t0 = iso_xyz_rpy([t[0], t[1], t[2]], [rpy[0], rpy[1], rpy[2]]);
            let targets = &eval.port(id).unwrap().targets;
            let fresh = fresh_rate(
                &robot,
                side,
                &base.world_from_base(),
                &ee_from_t0,
                targets,
                h - eval.h0,
                N,
            );
            let reported = port["reach"].as_f64().unwrap();
            assert!(
                (fresh - reported).abs() <= 0.03,
                "port {id}: reported {reported:.3}, fresh IK {fresh:.3}"
            );
        }
    }
}

#[test]
fn quick_reproduce_writes_the_report_and_shows_the_findings() {
    warm();
    let dir = tempfile::tempdir().unwrap();
    let out = run(&[
        "reproduce",
        "--quick",
        "--samples",
        "120",
        "--procedures",
        "inguinal_hernia",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["table.md", "comparison.md", "table.json"] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let figs = std::fs::read_dir(dir.path().join("figures"))
        .unwrap()
        .count();
    assert_eq!(
        figs,
        3 * 3,
        "a Base+Mount, an exact and an every-port figure per robot"
    );
    let md = std::fs::read_to_string(dir.path().join("table.md")).unwrap();
    assert!(md.contains("Optimize Base+Mount") && md.contains("Workspace volume"));
    assert!(md.contains("Every port (ours)") && md.contains("The worst port of each setup"));
    assert!(md.contains("position-only bound"), "{md}");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("table.json")).unwrap())
            .unwrap();
    let cells = v["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 3 * 5);
    let bounds = v["bounds"].as_array().unwrap();
    assert_eq!(bounds.len(), 3, "one bound per robot");
    for b in bounds {
        let w = b["worst"].as_f64().unwrap();
        assert!(
            (0.0..=1.0).contains(&w) && b["port"].as_u64().is_some(),
            "{b}"
        );
    }
    // Mean IK-verified reach per robot over the three reference methods: H1 far below the others.
    let mean = |robot: &str| {
        let r: Vec<f64> = cells
            .iter()
            .filter(|c| {
                c["robot"] == robot && c["method"] != "exact" && c["method"] != "every-port"
            })
            .flat_map(|c| {
                c["reach"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| r["rate"].as_f64().unwrap())
            })
            .collect();
        r.iter().sum::<f64>() / r.len().max(1) as f64
    };
    let (g1, h1, h12) = (mean("g1"), mean("h1"), mean("h1_2"));
    assert!(
        h1 < 0.5 * g1 && h1 < 0.5 * h12,
        "g1 {g1:.3} h1 {h1:.3} h1_2 {h12:.3}"
    );
    // Base+Mount ≥ Base on most ports.
    let rate = |robot: &str, method: &str, port: u64| {
        cells
            .iter()
            .find(|c| c["robot"] == robot && c["method"] == method)
            .and_then(|c| {
                c["reach"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|r| r["port"] == port)
                    .map(|r| r["rate"].as_f64().unwrap())
            })
    };
    let (mut ge, mut n) = (0, 0);
    for robot in ["g1", "h1", "h1_2"] {
        for port in 1..=3 {
            if let (Some(a), Some(b)) = (rate(robot, "base-mount", port), rate(robot, "base", port))
            {
                n += 1;
                ge += usize::from(a >= b - 0.01);
            }
        }
    }
    assert!(2 * ge > n, "Base+Mount ≥ Base on {ge} of {n} ports");
}

#[test]
fn every_port_is_the_default_and_short_ports_are_explained() {
    let v = json(&[
        "place",
        "--procedure",
        "cholecystectomy",
        "--robots",
        "g1,g1",
        "--quick",
        "--samples",
        "60",
        "--json",
    ]);
    assert_eq!(v["method"], "every-port");
    assert_eq!(v["status"], "feasible");
    for h in v["humanoids"].as_array().unwrap() {
        for p in h["ports"].as_array().unwrap() {
            let reach = p["reach"].as_f64().unwrap();
            let s = &p["shortfall"];
            if reach < 0.9 {
                let n = |k: &str| s[k].as_u64().unwrap();
                let sum =
                    n("out_of_reach") + n("orientation") + n("self_collision") + n("wrist_limits");
                assert_eq!(sum, n("classified"), "{s}");
                assert!(
                    n("classified") > 0 && s["summary"].as_str().unwrap().contains("unreached")
                );
            } else {
                assert!(s.is_null(), "{p}");
            }
        }
    }
}

#[test]
fn bound_json_contract_and_bad_options() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let cfg = dir.join("bound-coarse.yaml");
    std::fs::write(&cfg, "step: 0.12\nyaw_step_deg: 30\nheight_step: 0.2\n").unwrap();
    let v = json(&[
        "bound",
        "--procedure",
        "inguinal_hernia",
        "--robots",
        "h1_2,h1_2",
        "--samples",
        "12",
        "--config",
        cfg.to_str().unwrap(),
        "--json",
    ]);
    let a = &v["assignments"][0];
    let worst = a["worst"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&worst), "{v}");
    let hs = a["humanoids"].as_array().unwrap();
    assert_eq!(hs.len(), 2);
    // The procedure's figure is its worst humanoid's, and each humanoid's its worst port's.
    let min_h = hs
        .iter()
        .map(|h| h["worst"].as_f64().unwrap())
        .fold(1.0, f64::min);
    assert_eq!(worst, min_h);
    for h in hs {
        let ports = h["ports"].as_array().unwrap();
        assert!(!ports.is_empty(), "{h}");
        let min_p = ports
            .iter()
            .map(|p| p["reach"].as_f64().unwrap())
            .fold(1.0, f64::min);
        if h["proven"].as_bool().unwrap() {
            assert_eq!(h["worst"].as_f64().unwrap(), min_p, "{h}");
        }
        assert!(h["base"]["yaw"].as_f64().is_some(), "{h}");
    }
    let bad = dir.join("bound-bad.yaml");
    std::fs::write(&bad, "step: .nan\n").unwrap();
    refused(
        &[
            "bound",
            "--procedure",
            "inguinal_hernia",
            "--robots",
            "h1_2,h1_2",
            "--config",
            bad.to_str().unwrap(),
        ],
        "bound.step",
    );
    refused(
        &[
            "bound",
            "--procedure",
            "inguinal_hernia",
            "--robots",
            "h1_2",
            "--samples",
            "10",
        ],
        "robot",
    );
}

/// `place --json` read back by `--warm-from`: the same goal re-plans warm and keeps its ports'
/// arms; a moved port still re-plans; another robot plans cold; a bad file or a method without a
/// warm start is refused naming what is wrong.
#[test]
fn warm_from_a_previous_plan() {
    let dir = tempfile::tempdir().unwrap();
    let place = |procedure: &str, robots: &str, extra: &[&str]| -> Value {
        let mut args = vec![
            "place",
            "--procedure",
            procedure,
            "--robots",
            robots,
            "--quick",
            "--samples",
            "40",
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&args)
    };
    let first = place("inguinal_hernia", "g1,g1", &[]);
    assert_eq!(first["warm_start"], false);
    let prev = dir.path().join("prev.json");
    std::fs::write(&prev, first.to_string()).unwrap();
    let prev_s = prev.to_str().unwrap();
    let again = place("inguinal_hernia", "g1,g1", &["--warm-from", prev_s]);
    assert_eq!(again["status"], "feasible");
    assert_eq!(again["warm_start"], true);
    let arms = |v: &Value| -> Vec<(u64, String)> {
        let mut out: Vec<(u64, String)> = v["humanoids"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|h| h["ports"].as_array().unwrap().clone())
            .map(|p| {
                (
                    p["port"].as_u64().unwrap(),
                    p["arm"].as_str().unwrap().into(),
                )
            })
            .collect();
        out.sort();
        out
    };
    assert_eq!(arms(&again), arms(&first));
    // Port 1 moved by 3 cm along the table.
    let path = trocar::task::procedure::procedures_dir().join("inguinal_hernia.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let p = Procedure::from_yaml(&text, &path).unwrap();
    let old = p.ports[0].rcm;
    let fmt = |v: &nalgebra::Vector3<f64>| format!("[{}, {}, {}]", v.x, v.y, v.z);
    let needle = text
        .lines()
        .find(|l| l.trim_start().starts_with("rcm:"))
        .unwrap()
        .to_string();
    let moved = text.replacen(
        needle.trim_start().split('#').next().unwrap().trim_end(),
        &format!(
            "rcm: {}",
            fmt(&(old + nalgebra::Vector3::new(0.03, 0.0, 0.0)))
        ),
        1,
    );
    let moved_path = dir.path().join("moved.yaml");
    std::fs::write(&moved_path, moved).unwrap();
    let re = place(
        moved_path.to_str().unwrap(),
        "g1,g1",
        &["--warm-from", prev_s],
    );
    assert_eq!(re["status"], "feasible");
    // Another robot: the warm start does not fit, so the plan is cold.
    let other = place("inguinal_hernia", "h1_2,h1_2", &["--warm-from", prev_s]);
    assert_eq!(other["warm_start"], false);
    // Refusals.
    let mut broken = first.clone();
    broken["humanoids"][0]["base"]["yaw"] = Value::Null;
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, broken.to_string()).unwrap();
    let quick = [
        "place",
        "--procedure",
        "inguinal_hernia",
        "--robots",
        "g1,g1",
        "--quick",
        "--json",
        "--warm-from",
    ];
    let with = |f: &str, extra: &[&'static str]| -> Vec<String> {
        let mut a: Vec<String> = quick.iter().map(std::string::ToString::to_string).collect();
        a.push(f.to_string());
        a.extend(extra.iter().map(std::string::ToString::to_string));
        a
    };
    let refuse = |a: Vec<String>, needle: &str| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        refused(&a, needle);
    };
    refuse(with(bad.to_str().unwrap(), &[]), "humanoids[0].base.yaw");
    refuse(
        with("/nonexistent/prev.json", &[]),
        "/nonexistent/prev.json",
    );
    refuse(with(prev_s, &["--method", "exact"]), "every-port");
}

/// `trocar bench --json`: every timing row is there, positive, with the core count.
#[test]
fn bench_reports_every_timing() {
    let v = json(&[
        "bench",
        "--robot",
        "g1",
        "--quick",
        "--samples",
        "30",
        "--build-samples",
        "20000",
        "--json",
    ]);
    assert!(v["cores"].as_u64().unwrap() >= 1);
    let rows = v["rows"].as_array().unwrap();
    let find = |what: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r["what"].as_str().unwrap().starts_with(what))
            .unwrap_or_else(|| panic!("no row '{what}' in {rows:?}"));
        r["value"].as_f64().unwrap()
    };
    for what in [
        "cold every-port plan",
        "warm re-plan",
        "cold plan of the moved goal",
        "IK evaluation, slowest port",
        "IK starts per second in the evaluation",
        "IK solve of a reachable pose",
        "map build",
        "map query",
    ] {
        let x = find(what);
        assert!(x.is_finite() && x > 0.0, "{what}: {x}");
    }
    refused(&["bench", "--port-move", "nan"], "--port-move");
}
