//! The `capmap build|info|compare|query|plot` JSON contracts on a tiny map, and bad input (exit 2, one line).
//! Every command runs with `TROCAR_CACHE_DIR` in a temporary directory: the user's cache is not touched.

mod common;

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn trocar(cache: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(args)
        .env("TROCAR_CACHE_DIR", cache)
        .output()
        .unwrap()
}

fn json(cache: &Path, args: &[&str]) -> Value {
    common::parsed(&trocar(cache, args), args)
}

/// Exit code 2 with a single-line message containing `needle`.
fn refused(cache: &Path, args: &[&str], needle: &str) {
    common::refused_in_one_line(&trocar(cache, args), args, needle);
}

const GRID: [&str; 6] = ["--voxel", "0.1", "--directions", "12", "--rolls", "4"];

/// `capmap build --json` of H1 with `samples` at `grid` into `out` ("": the cache), and `extra`
/// options.
fn build_h1(cache: &Path, out: &str, samples: &str, grid: &[&str], extra: &[&str]) -> Value {
    let mut args = vec![
        "capmap",
        "build",
        "--robot",
        "h1",
        "--samples",
        samples,
        "--json",
    ];
    if !out.is_empty() {
        args.extend(["--out", out]);
    }
    args.extend(grid);
    args.extend(extra);
    json(cache, &args)
}

/// The end-effector pose of H1's `side` arm at `q`, as the CLI's pose text.
fn fk_pose(cache: &Path, side: &str, q: &str) -> String {
    let v = json(
        cache,
        &[
            "fk", "--robot", "h1", "--arm", side, "--joints", q, "--json",
        ],
    );
    let p = v["position"].as_array().unwrap();
    let o = v["quaternion"].as_array().unwrap();
    p.iter()
        .chain(o)
        .map(|x| x.as_f64().unwrap().to_string())
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn build_info_query_plot_contracts() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let map = tmp.path().join("h1-left.capmap");
    let map_s = map.to_str().unwrap();
    let b = build_h1(&cache, map_s, "200000", &GRID, &[]);
    assert_eq!(b["file"], map_s);
    assert!(b["file_bytes"].as_u64().unwrap() > 64);
    let bins = b["report"]["reachable_bins"].as_u64().unwrap();
    assert!(bins > 0);
    assert!(b["report"]["samples"].as_u64().unwrap() >= 200_000);
    assert_eq!(b["report"]["outside_box"], 0);
    assert!(!b["report"]["convergence"].as_array().unwrap().is_empty());
    assert_eq!(b["stats"]["reachable_bins"].as_u64(), Some(bins));

    let i = json(&cache, &["capmap", "info", map_s, "--json"]);
    assert_eq!(i["header"]["robot"], "h1");
    assert_eq!(i["header"]["arm"], "left");
    assert_eq!(i["header"]["grid"]["directions"], 12);
    assert_eq!(i["header"]["reachable_bins"].as_u64(), Some(bins));
    assert_eq!(i["stats"]["reachable_bins"].as_u64(), Some(bins));
    assert!(i["format_version"].as_u64().unwrap() >= 1);
    assert_eq!(i["file_bytes"], b["file_bytes"]);

    // The nominal pose is reachable; the right arm is answered through the mirrored left map.
    for (side, q) in [("left", "0.0,0.2,0.0,1.2"), ("right", "0.0,-0.2,0.0,1.2")] {
        let pose = fk_pose(&cache, side, q);
        let q = json(
            &cache,
            &[
                "capmap", "query", "--robot", "h1", "--arm", side, "--map", map_s, "--pose", &pose,
                "--json",
            ],
        );
        assert_eq!(q["reachable"], true, "{side}: {q}");
        assert!(q["count"].as_u64().unwrap() >= 1);
        assert!(q["bin"]["voxel"].as_array().unwrap().len() == 3);
        let mirrored = if side == "left" {
            Value::Null
        } else {
            "left".into()
        };
        assert_eq!(q["mirrored_from"], mirrored);
    }
    let far = json(
        &cache,
        &[
            "capmap",
            "query",
            "--robot",
            "h1",
            "--map",
            map_s,
            "--pose",
            "5,0,0,0,0,0,1",
            "--json",
        ],
    );
    assert_eq!(far["reachable"], false);
    assert_eq!(far["count"], 0);
    assert_eq!(far["bin"], Value::Null);

    let out = tmp.path().join("plots");
    let p = trocar(
        &cache,
        &[
            "capmap",
            "plot",
            "--robot",
            "h1",
            "--map",
            map_s,
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let files: Vec<&str> = std::str::from_utf8(&p.stdout).unwrap().lines().collect();
    assert!(files.len() >= 2, "{files:?}");
    for f in files {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
    }

    // The right arm from the left arm's draws, reflected: `compare` (through the mirror) finds the
    // two maps all but equal; a map of another grid is refused.
    let right = tmp.path().join("h1-right.capmap");
    let right_s = right.to_str().unwrap();
    build_h1(
        &cache,
        right_s,
        "200000",
        &GRID,
        &["--arm", "right", "--mirrored-draws"],
    );
    let i = json(&cache, &["capmap", "info", right_s, "--json"]);
    assert_eq!(i["header"]["mirrored_draws"], true);
    let c = json(&cache, &["capmap", "compare", map_s, right_s, "--json"]);
    assert_eq!(c["agreement"]["mirrored"], true, "{c}");
    assert_eq!(c["agreement"]["first"].as_u64(), Some(bins));
    assert!(c["agreement"]["jaccard"].as_f64().unwrap() >= 0.99, "{c}");
    let self_c = json(&cache, &["capmap", "compare", map_s, map_s, "--json"]);
    assert_eq!(self_c["agreement"]["jaccard"], 1.0);
    let coarse = tmp.path().join("h1-coarse.capmap");
    let coarse_s = coarse.to_str().unwrap();
    let two_rolls = ["--voxel", "0.1", "--directions", "12", "--rolls", "2"];
    build_h1(&cache, coarse_s, "1000", &two_rolls, &[]);
    refused(
        &cache,
        &["capmap", "compare", map_s, coarse_s],
        "the maps' grids differ",
    );

    // Nothing was cached: every command used the given file.
    assert!(!cache.join("capmaps").exists());
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let c = cache.as_path();
    let missing = tmp.path().join("missing.capmap");
    refused(
        c,
        &["capmap", "info", missing.to_str().unwrap(), "--json"],
        "missing.capmap",
    );
    let junk = tmp.path().join("junk.capmap");
    std::fs::write(&junk, b"not a map at all, just some text").unwrap();
    let junk = junk.to_str().unwrap();
    let q = ["capmap", "query", "--robot", "h1"];
    let cases: [(Vec<&str>, &str); 7] = [
        (vec!["capmap", "info", junk], "not a trocar capability map"),
        (
            vec!["capmap", "compare", junk, junk],
            "not a trocar capability map",
        ),
        (
            [&q[..], &["--map", junk, "--pose", "0.3,0.2,0,0,0,0,1"]].concat(),
            "not a trocar capability map",
        ),
        ([&q[..], &["--pose", "1,2,3"]].concat(), "--pose"),
        (
            [&q[..], &["--arm", "middle", "--pose", "0,0,0,0,0,0,1"]].concat(),
            "middle",
        ),
        (
            vec![
                "capmap",
                "build",
                "--robot",
                "no_such_robot",
                "--samples",
                "10",
            ],
            "no_such_robot",
        ),
        (
            vec![
                "capmap",
                "build",
                "--robot",
                "h1",
                "--samples",
                "10",
                "--voxel",
                "0",
            ],
            "voxel",
        ),
    ];
    for (args, needle) in &cases {
        refused(c, args, needle);
    }
    assert!(!cache.join("capmaps").exists());
}

/// Every count has a bound, named when refused (unbounded, they aborted on allocation or ran
/// without end). Refused before anything is built or loaded.
#[test]
fn counts_past_their_bound_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let c = tmp.path();
    let build = ["capmap", "build", "--robot", "h1"];
    let bench = ["capmap", "bench", "--robot", "h1"];
    let cases: [(&[&str], &[&str], &str); 6] = [
        (
            &build,
            &["--samples", "17179869185"],
            "--samples: 17179869185 is more than the maximum 17179869184",
        ),
        (
            &build,
            &["--frontier-after", "18446744073709551615"],
            "--frontier-after: 18446744073709551615 is more than the maximum 17179869184",
        ),
        (
            &bench,
            &["--samples", "17179869185"],
            "--samples: 17179869185 is more than the maximum",
        ),
        (
            &bench,
            &["--recall", "100000001"],
            "--recall: 100000001 is more than the maximum 100000000",
        ),
        (
            &bench,
            &["--precision", "1000001"],
            "--precision: 1000001 is more than the maximum 1000000",
        ),
        (
            &bench,
            &["--queries", "1000000001"],
            "--queries: 1000000001 is more than the maximum 1000000000",
        ),
    ];
    for (cmd, extra, needle) in cases {
        refused(c, &[cmd, extra].concat(), needle);
    }
    assert!(!c.join("capmaps").exists());
}

/// `capmap cache` lists the cache and `--prune` removes only the stale files.
#[test]
fn cache_lists_and_prunes_stale_files() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path();
    let empty = json(cache, &["capmap", "cache", "--json"]);
    assert_eq!(empty["files"], 0, "{empty}");
    let built = build_h1(cache, "", "20000", &GRID, &[]);
    assert!(
        built["report"]["reachable_bins"].as_u64().unwrap() > 0,
        "{built}"
    );
    let maps = cache.join("capmaps");
    let damaged = maps.join("h1-0000000000000000-left-v100mm-d12-r4-s00000000-f4.capmap");
    std::fs::write(&damaged, b"TROCARCMnot a map").unwrap();
    let listed = json(cache, &["capmap", "cache", "--json"]);
    assert_eq!(
        (&listed["files"], &listed["current"], &listed["stale"]),
        (&2.into(), &1.into(), &1.into()),
        "{listed}"
    );
    let stale = listed["entries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["status"] == "stale")
        .unwrap();
    assert!(
        stale["reason"].as_str().unwrap().contains("unreadable"),
        "{stale}"
    );
    let text = trocar(cache, &["capmap", "cache"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("1 stale") && text.contains("--prune"),
        "{text}"
    );
    let pruned = json(cache, &["capmap", "cache", "--prune", "--json"]);
    assert_eq!(pruned["removed"].as_array().unwrap().len(), 1, "{pruned}");
    assert!(!damaged.exists());
    let after = json(cache, &["capmap", "cache", "--json"]);
    assert_eq!(
        (&after["files"], &after["current"]),
        (&1.into(), &1.into()),
        "{after}"
    );
}
