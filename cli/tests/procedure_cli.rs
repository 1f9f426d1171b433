//! `trocar procedure list | show | sample`: JSON contracts, determinism, and bad input (exit 2).

use serde_json::Value;
use std::process::{Command, Output};

fn trocar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(args)
        .output()
        .expect("run trocar")
}

fn ok_json(args: &[&str]) -> Value {
    let out = trocar(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn fails(args: &[&str]) -> String {
    let out = trocar(args);
    assert_eq!(out.status.code(), Some(2), "{args:?} must exit 2");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        err.starts_with("trocar: error: ") && err.trim_end().lines().count() == 1,
        "one line: {err}"
    );
    err
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("trocar_procedure_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn list_names_the_three_procedures() {
    let v = ok_json(&["procedure", "list", "--json"]);
    let names: Vec<&str> = v["procedures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for n in ["cholecystectomy", "inguinal_hernia", "sleeve_gastrectomy"] {
        assert!(names.contains(&n), "{names:?}");
    }
    let text = trocar(&["procedure", "list"]);
    assert!(
        text.status.success() && String::from_utf8_lossy(&text.stdout).contains("inguinal_hernia")
    );
}

#[test]
fn show_reports_ports_assignment_and_volumes() {
    let v = ok_json(&["procedure", "show", "cholecystectomy", "--json"]);
    let ports = v["ports"].as_array().unwrap();
    assert_eq!(ports.len(), 4);
    let want = [532.0, 532.0, 392.0, 532.0];
    for (p, w) in ports.iter().zip(want) {
        let vol = p["volume_cm3"].as_f64().unwrap();
        assert!((vol - w).abs() <= 0.01 * w, "{vol} vs {w}");
        assert!(["wristed", "endoscope"].contains(&p["tool"].as_str().unwrap()));
        assert!(["left", "right"].contains(&p["arm"].as_str().unwrap()));
        // World RCM = table RCM placed at the default height (0.8 m) with the tilt.
        let t = floats(&p["rcm_table"]);
        let w = floats(&p["rcm_world"]);
        let tilt = v["table"]["tilt_deg"].as_f64().unwrap().to_radians();
        let h = v["table"]["height"].as_f64().unwrap();
        let z = -tilt.sin() * t[0] + tilt.cos() * t[2] + h;
        assert!((w[2] - z).abs() < 1e-9 && (w[1] - t[1]).abs() < 1e-12);
    }
    assert_eq!(
        v["table"]["height"].as_f64(),
        v["table"]["default_height"].as_f64()
    );
    assert_eq!(v["humanoids"].as_array().unwrap().len(), 2);
    assert_eq!(v["tools"]["wristed"]["dof"], 3);
    assert_eq!(v["tools"]["endoscope"]["dof"], 0);
    // Another table height moves every RCM by the difference.
    let hi = ok_json(&[
        "procedure",
        "show",
        "cholecystectomy",
        "--json",
        "--table-height",
        "0.95",
    ]);
    let z = |v: &Value| v["ports"][0]["rcm_world"][2].as_f64().unwrap();
    assert!((z(&hi) - z(&v) - 0.15).abs() < 1e-9);
    let hernia = ok_json(&["procedure", "show", "inguinal_hernia", "--json"]);
    let groups: Vec<usize> = hernia["humanoids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["ports"].as_array().unwrap().len())
        .collect();
    assert_eq!(groups, vec![2, 1]);
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// `procedure sample cholecystectomy --port 1 -n 400 --seed <seed> --json <extra..>`.
fn sample_chole(seed: &str, extra: &[&str]) -> Value {
    let mut args = vec![
        "procedure",
        "sample",
        "cholecystectomy",
        "--port",
        "1",
        "-n",
        "400",
        "--seed",
        seed,
        "--json",
    ];
    args.extend_from_slice(extra);
    ok_json(&args)
}

#[test]
fn sample_writes_targets_candidates_and_statistics() {
    let out = tmp("targets.json");
    let summary = sample_chole("5", &["--out", out.to_str().unwrap()]);
    let full: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let targets = full["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 400);
    let stats = &full["stats"];
    assert_eq!(stats, &summary["stats"]);
    // The statistics agree with the written candidates.
    let counts: Vec<usize> = targets
        .iter()
        .map(|t| t["candidates"].as_array().unwrap().len())
        .collect();
    let count = |v: &Value| v.as_u64().unwrap() as usize;
    assert_eq!(count(&stats["candidates"]), counts.iter().sum::<usize>());
    assert_eq!(
        count(&stats["candidates_per_target"]["max"]),
        *counts.iter().max().unwrap()
    );
    assert_eq!(
        count(&stats["targets_without_candidate"]),
        counts.iter().filter(|&&c| c == 0).count()
    );
    assert!(stats["max_fk_position_error"].as_f64().unwrap() <= 1e-9);
    assert!(stats["max_rcm_error"].as_f64().unwrap() <= 1e-9);
    assert_eq!(stats["candidates_out_of_range"], 0);
    // Every candidate's shaft line passes through the RCM (recomputed from the written poses).
    let rcm = floats(&full["rcm"]);
    for t in targets {
        for c in t["candidates"].as_array().unwrap() {
            let p = floats(&c["world_from_t0"]);
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                p[6], p[3], p[4], p[5],
            ));
            let a = q * nalgebra::Vector3::x();
            let v = nalgebra::Vector3::new(rcm[0] - p[0], rcm[1] - p[1], rcm[2] - p[2]);
            assert!(v.cross(&a).norm() < 1e-9);
            assert_eq!(c["joints"].as_array().unwrap().len(), 3);
        }
    }
    // Uniformity statistics are reported.
    assert!(full["uniformity"]["depth_shells"]["p_value"]
        .as_f64()
        .is_some());
    // Deterministic for a seed; another seed gives other targets.
    let again = tmp("again.json");
    sample_chole("5", &["--out", again.to_str().unwrap()]);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
    assert_ne!(sample_chole("6", &[])["stats"], summary["stats"]);
    // The (roll-free, 0°) endoscope: one candidate per roll sample; more roll samples give more
    // wristed candidates.
    let endo = ok_json(&[
        "procedure",
        "sample",
        "inguinal_hernia",
        "--port",
        "2",
        "-n",
        "200",
        "--json",
    ]);
    assert_eq!(endo["stats"]["candidates_per_target"]["min"], 12);
    assert_eq!(endo["stats"]["candidates_per_target"]["max"], 12);
    let many = sample_chole("5", &["--roll-samples", "24"]);
    assert!(many["stats"]["candidates"].as_u64() > summary["stats"]["candidates"].as_u64());
    let text = trocar(&[
        "procedure",
        "sample",
        "sleeve_gastrectomy",
        "--port",
        "4",
        "-n",
        "100",
    ]);
    assert!(
        text.status.success()
            && String::from_utf8_lossy(&text.stdout).contains("candidates per target")
    );
}

/// `procedure sample cholecystectomy <extra..>`, which must fail.
fn fails_sample(extra: &[&str]) -> String {
    let mut args = vec!["procedure", "sample", "cholecystectomy"];
    args.extend_from_slice(extra);
    fails(&args)
}

#[test]
fn bad_input_exits_2_with_a_reason() {
    assert!(
        fails(&["procedure", "show", "appendectomy"]).contains("unknown procedure 'appendectomy'")
    );
    assert!(fails_sample(&["--port", "7", "-n", "5"]).contains("no port 7"));
    assert!(fails_sample(&["--port", "1", "-n", "0"]).contains("-n"));
    assert!(
        fails_sample(&["--port", "1", "-n", "5", "--roll-samples", "0"]).contains("--roll-samples")
    );
    // Counts past their bounds (unbounded, they aborted on allocation or ran without end).
    for (extra, needle) in [
        (
            &["-n", "1000001"][..],
            "-n/--count: 1000001 is more than the maximum 1000000",
        ),
        (
            &["-n", "18446744073709551615"],
            "-n/--count: 18446744073709551615 is more than",
        ),
        (
            &["-n", "5", "--roll-samples", "361"],
            "--roll-samples: 361 is more than the maximum 360",
        ),
        (
            &["-n", "10000", "--roll-samples", "360"],
            "-n/--count × --roll-samples: 3600000 is more than the maximum 2000000",
        ),
    ] {
        let e = fails_sample(&[&["--port", "1"][..], extra].concat());
        assert!(e.contains(needle), "{extra:?}: {e}");
    }
    assert!(fails(&[
        "procedure",
        "show",
        "cholecystectomy",
        "--table-height",
        "2.0"
    ])
    .contains("height range"));
    assert!(fails(&[
        "procedure",
        "show",
        "cholecystectomy",
        "--table-height",
        "NaN"
    ])
    .contains("table.height"));
    // A user-written procedure file with a bad cone names the file and the field.
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/procedures/inguinal_hernia.yaml"
    ))
    .unwrap();
    let bad = tmp("bad_hernia.yaml");
    std::fs::write(&bad, good.replacen("span_deg: 30", "span_deg: 180", 1)).unwrap();
    let err = fails(&["procedure", "show", bad.to_str().unwrap()]);
    assert!(
        err.contains("bad_hernia.yaml") && err.contains("ports[0].cone.span_deg"),
        "{err}"
    );
    std::fs::write(&bad, "name: [").unwrap();
    assert!(
        fails(&["procedure", "sample", bad.to_str().unwrap(), "--port", "1"])
            .contains("invalid YAML")
    );
    // A good user-written file works by path.
    let mine = tmp("my_hernia.yaml");
    std::fs::write(&mine, good.replace("tilt_deg: 20", "tilt_deg: 25")).unwrap();
    let v = ok_json(&["procedure", "show", mine.to_str().unwrap(), "--json"]);
    assert!((v["table"]["tilt_deg"].as_f64().unwrap() - 25.0).abs() < 1e-12);
}
