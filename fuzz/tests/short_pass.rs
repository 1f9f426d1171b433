//! The CI pass of the fuzzer: every target, seeds and regressions first, then a bounded number of
//! mutated inputs, each run by the driver in a supervised child process (so a hang, an abort on
//! the allocation limit or a stack overflow fails the test too). A longer run is recorded in
//! BENCHMARKS.md.

use std::process::Command;

/// Mutated inputs per target (the run also stops after [`SECONDS`]).
const INPUTS: u64 = 3000;
const SECONDS: f64 = 4.0;
/// Generous next to the 1 s of the long run: CI runs the other tests beside this one.
const TIMEOUT_MS: u64 = 5000;

fn pass(target: &str) {
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_trocar-fuzz"))
        .args(["run", target, "--seed", "7"])
        .args([
            "--inputs",
            &INPUTS.to_string(),
            "--seconds",
            &SECONDS.to_string(),
        ])
        .args(["--timeout-ms", &TIMEOUT_MS.to_string()])
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "{target}: {}\n{stdout}\n{stderr}",
        run.status
    );
    let summary = stdout
        .lines()
        .find(|l| l.contains("SUMMARY"))
        .unwrap_or_else(|| panic!("{target}: no summary\n{stdout}\n{stderr}"));
    let field = |name: &str| -> u64 {
        summary
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{target}: no {name} in {summary}"))
    };
    assert_eq!(field("failures"), 0, "{summary}");
    assert!(field("seeds") > 0, "{target} has no seeds: {summary}");
    // The budget is inputs or seconds: at least a few hundred mutated inputs ran either way.
    assert!(field("inputs") >= field("seeds") + 200, "{summary}");
    assert!(
        field("outcomes") >= 2,
        "{target} saw one kind of outcome only: {summary}"
    );
}

macro_rules! targets {
    ($($name:ident),*) => {$(
        #[test]
        fn $name() {
            pass(stringify!($name));
        }
    )*};
}

targets!(
    capmap_file,
    capmap_header,
    urdf,
    robot_yaml,
    robot,
    procedure,
    tool,
    plan_options,
    ros_args,
    query_reachability,
    plan_tool_base,
    port_targets,
    plan_placement,
    ros_wire
);

#[test]
fn every_target_is_in_the_short_pass() {
    let listed: Vec<String> = trocar_fuzz::targets::all()
        .iter()
        .map(|t| t.name.to_string())
        .collect();
    let here = include_str!("short_pass.rs");
    for name in &listed {
        assert!(
            here.contains(&format!("    {name},")) || here.contains(&format!("    {name}\n")),
            "{name} is not in the short pass"
        );
    }
}
