//! The map file: save/load round trip, every kind of bad file refused with its own error, the
//! cache keyed by model hash, determinism of the build.

mod capmap_common;

use capmap_common::toy_robot;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::capmap::cache::{cache_path, load_or_build, CacheOutcome};
use trocar::capmap::file::{self, Expect, FORMAT_VERSION};
use trocar::capmap::{
    build, BuildOptions, CapabilityMap, CapmapError, Frontier, GridParams, Sampler,
};
use trocar::kinematics::{fk, ArmScratch};
use trocar::robot::{Robot, Side};

fn opts() -> BuildOptions {
    BuildOptions {
        grid: GridParams {
            voxel: 0.04,
            directions: 24,
            rolls: 6,
        },
        samples: Some(300_000),
        ..Default::default()
    }
}

fn toy_map(robot: &Robot) -> CapabilityMap {
    build(robot, Side::Left, &opts(), &|_| {}).unwrap().0
}

fn expect(robot: &Robot) -> Expect<'_> {
    Expect {
        robot: robot.name(),
        model_hash: &robot.model_hash,
        arm: Side::Left,
        grid: Some(opts().grid),
    }
}

fn same_lookups(a: &CapabilityMap, b: &CapabilityMap, robot: &Robot) {
    let arm = robot.arm(Side::Left);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let mut s = ArmScratch::new(arm);
    for _ in 0..5000 {
        let q: Vec<f64> = (0..arm.dof())
            .map(|j| rng.random_range(arm.lower[j]..=arm.upper[j]))
            .collect();
        let pose = fk(arm, &mut s, &q);
        assert_eq!(a.lookup(&pose), b.lookup(&pose));
        let b0 = a.lookup(&pose).bin;
        if let Some(bin) = b0 {
            assert_eq!(a.representative(bin), b.representative(bin));
        }
    }
}

#[test]
fn save_load_round_trip_is_exact() {
    let robot = toy_robot("a");
    let map = toy_map(&robot);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("toy-left.capmap");
    file::save(&map, &path).unwrap();
    let back = file::load_expecting(&path, &expect(&robot)).unwrap();
    assert_eq!(back.meta(), map.meta());
    assert_eq!(back.payload(), map.payload());
    assert_eq!(
        back.reachable_bins().collect::<Vec<_>>(),
        map.reachable_bins().collect::<Vec<_>>()
    );
    let inv_a: Vec<_> = map.inverse().iter().collect();
    let inv_b: Vec<_> = back.inverse().iter().collect();
    assert_eq!(inv_a, inv_b);
    same_lookups(&map, &back, &robot);
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        file::to_bytes(&map).len() as u64
    );
    // No temporary files left behind by the atomic write.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

fn write(dir: &std::path::Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn bad_files_are_refused_each_with_its_own_message() {
    let robot = toy_robot("b");
    let map = toy_map(&robot);
    let dir = tempfile::tempdir().unwrap();
    let good = file::to_bytes(&map);
    let want = expect(&robot);
    let mut messages = Vec::new();
    let mut refuse =
        |name: &str, bytes: &[u8], want: &Expect, check: &dyn Fn(&CapmapError) -> bool| {
            let p = write(dir.path(), name, bytes);
            let e = file::load_expecting(&p, want).expect_err(name);
            assert!(check(&e), "{name}: unexpected error {e}");
            let msg = e.to_string();
            assert!(
                msg.contains(name),
                "{name}: message does not name the file: {msg}"
            );
            eprintln!("{name}: {msg}");
            messages.push(msg.replace(name, ""));
        };
    // A flipped byte anywhere in the payload (and in the header).
    let mut flipped = good.clone();
    let at = good.len() - 1000;
    flipped[at] ^= 0x10;
    refuse("flipped.capmap", &flipped, &want, &|e| {
        matches!(e, CapmapError::Corrupt { .. })
    });
    let mut flipped_header = good.clone();
    flipped_header[80] ^= 0x01;
    refuse("flipped-header.capmap", &flipped_header, &want, &|e| {
        matches!(e, CapmapError::Corrupt { .. })
    });
    refuse("truncated.capmap", &good[..good.len() - 7], &want, &|e| {
        matches!(e, CapmapError::Truncated { .. })
    });
    refuse("stub.capmap", &good[..20], &want, &|e| {
        matches!(e, CapmapError::Truncated { .. })
    });
    let mut version = good.clone();
    version[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    refuse(
        "version.capmap",
        &version,
        &want,
        &|e| matches!(e, CapmapError::WrongVersion { found, .. } if *found == FORMAT_VERSION + 1),
    );
    refuse(
        "notamap.capmap",
        b"PNG\x89 this is not a capability map at all, padding padding padding",
        &want,
        &|e| matches!(e, CapmapError::NotAMap { .. }),
    );
    // Intact files for something else: another model (robot.yaml changed), arm, grid.
    let other = toy_robot("changed robot.yaml");
    assert_ne!(other.model_hash, robot.model_hash);
    let other_want = Expect {
        model_hash: &other.model_hash,
        ..want.clone()
    };
    refuse("model.capmap", &good, &other_want, &|e| {
        matches!(e, CapmapError::ModelMismatch { .. })
    });
    let arm_want = Expect {
        arm: Side::Right,
        ..want.clone()
    };
    refuse("arm.capmap", &good, &arm_want, &|e| {
        matches!(e, CapmapError::ArmMismatch { .. })
    });
    let grid_want = Expect {
        grid: Some(GridParams::default()),
        ..want.clone()
    };
    refuse("grid.capmap", &good, &grid_want, &|e| {
        matches!(e, CapmapError::GridMismatch { .. })
    });
    // Every message is different (each tells what is wrong).
    let kinds: std::collections::BTreeSet<String> = messages
        .iter()
        .map(|m| {
            m.split_once(": ")
                .map_or("", |x| x.1)
                .split_whitespace()
                .take(5)
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    assert!(kinds.len() >= 7, "messages not distinct: {messages:#?}");
    // The good bytes still load.
    let p = write(dir.path(), "good.capmap", &good);
    file::load_expecting(&p, &want).unwrap();
}

#[test]
fn cache_builds_once_and_refuses_a_damaged_file() {
    let robot = toy_robot("c");
    let dir = tempfile::tempdir().unwrap();
    let o = opts();
    let (m1, out1) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {}).unwrap();
    let path = match out1 {
        CacheOutcome::Built {
            path,
            refused: None,
        } => path,
        other => panic!("expected a build, got {other:?}"),
    };
    assert_eq!(path, cache_path(dir.path(), &robot, Side::Left, &o));
    assert!(path.to_string_lossy().contains(&robot.model_hash[..16]));
    let (m2, out2) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {
        panic!("must not rebuild")
    })
    .unwrap();
    assert!(matches!(out2, CacheOutcome::Loaded(_)));
    assert_eq!(m1.payload(), m2.payload());
    // Another model gets its own file, and so do other build settings (but not another memory
    // limit, which does not change the map).
    let other = toy_robot("other");
    assert_ne!(cache_path(dir.path(), &other, Side::Left, &o), path);
    let mut settings = vec![
        BuildOptions {
            seed: o.seed + 1,
            ..o.clone()
        },
        BuildOptions {
            samples: o.samples.map(|n| n + 1),
            ..o.clone()
        },
        BuildOptions {
            frontier: None,
            ..o.clone()
        },
    ];
    if let Some(fr) = &o.frontier {
        settings.push(BuildOptions {
            frontier: Some(Frontier {
                iterations: fr.iterations + 1,
                ..fr.clone()
            }),
            ..o.clone()
        });
    }
    for s in &settings {
        assert_ne!(cache_path(dir.path(), &robot, Side::Left, s), path, "{s:?}");
    }
    let more_memory = BuildOptions {
        max_memory: o.max_memory * 2,
        ..o.clone()
    };
    assert_eq!(
        cache_path(dir.path(), &robot, Side::Left, &more_memory),
        path
    );
    // A damaged cached file is refused (with the reason) and rebuilt, never used.
    let mut bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    std::fs::write(&path, &bytes).unwrap();
    let (m3, out3) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {}).unwrap();
    assert!(
        matches!(
            out3,
            CacheOutcome::Built {
                refused: Some(CapmapError::Corrupt { .. }),
                ..
            }
        ),
        "{out3:?}"
    );
    assert_eq!(m3.payload(), m1.payload());
}

#[test]
fn builds_are_deterministic_across_thread_counts() {
    let robot = toy_robot("d");
    let completion = Some(Frontier {
        after: 0,
        ..Frontier::default()
    });
    for (sampler, frontier) in [
        (Sampler::Stratified, None),
        (Sampler::Random, None),
        (Sampler::Stratified, completion.clone()),
        (Sampler::Random, completion),
    ] {
        let o = BuildOptions {
            sampler,
            frontier: frontier.clone(),
            ..opts()
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| build(&robot, Side::Left, &o, &|_| {}).unwrap().0)
        };
        let (a, b) = (run(1), run(3));
        assert_eq!(a.payload(), b.payload(), "{sampler:?} {frontier:?}");
        assert_eq!(a.meta().frontier_from.is_some(), frontier.is_some());
        let mut ma = a.meta().clone();
        let mut mb = b.meta().clone();
        ma.build_seconds = 0.0;
        mb.build_seconds = 0.0;
        for p in ma.convergence.iter_mut().chain(mb.convergence.iter_mut()) {
            p.seconds = 0.0;
        }
        assert_eq!(ma, mb);
        let c = build(
            &robot,
            Side::Left,
            &BuildOptions {
                seed: 7,
                ..o.clone()
            },
            &|_| {},
        )
        .unwrap()
        .0;
        assert_ne!(
            a.payload(),
            c.payload(),
            "another seed samples other configurations"
        );
    }
}
