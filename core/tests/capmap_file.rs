//! The map file: save/load round trip, every kind of bad file refused with its own error, the
//! cache keyed by model hash, determinism of the build.

mod capmap_common;

use capmap_common::toy_robot;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::capmap::cache::{self, cache_path, load_or_build, CacheOutcome, EntryStatus};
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

/// `bytes` of a map file as written before the header recorded its build revision and settings
/// key: the two fields blanked (JSON whitespace, same length) and the checksum redone.
fn without_recorded_settings(bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for field in [&b"\"build_revision\":"[..], &b"\"settings_key\":"[..]] {
        let at = b
            .windows(field.len())
            .position(|w| w == field)
            .expect("the header records the field");
        // The field, its value and the comma after it (neither is the last field).
        let end = at
            + b[at..]
                .iter()
                .position(|&c| c == b',')
                .expect("a later field")
            + 1;
        b[at..end].fill(b' ');
    }
    rechecksum(b)
}

/// `bytes` with `from` replaced by `to` (the same length) in the header, checksum redone.
fn edited(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let mut b = bytes.to_vec();
    let at = b
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .expect("the header has the text");
    b[at..at + to.len()].copy_from_slice(to.as_bytes());
    rechecksum(b)
}

fn rechecksum(mut b: Vec<u8>) -> Vec<u8> {
    let mut h = crc32fast::Hasher::new();
    h.update(&b[..24]);
    h.update(&[0u8; 4]);
    h.update(&b[28..]);
    b[24..28].copy_from_slice(&h.finalize().to_le_bytes());
    b
}

/// The cache scan tells every kind of file apart, and `prune` removes exactly the stale ones:
/// what this trocar can still load through the cache stays.
#[test]
fn cache_scan_and_prune_remove_only_what_this_trocar_cannot_load() {
    let robot = toy_robot("scan");
    let dir = tempfile::tempdir().unwrap();
    let maps = dir.path().join("capmaps");
    let o = BuildOptions {
        samples: Some(1 << 18),
        ..opts()
    };
    let (_, out) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {}).unwrap();
    let CacheOutcome::Built { path: current, .. } = out else {
        panic!("expected a build")
    };
    let name = current.file_name().unwrap().to_string_lossy().into_owned();
    let key = o.settings_key();
    let bytes = std::fs::read(&current).unwrap();
    let put = |n: &str, b: &[u8]| {
        let p = maps.join(n);
        std::fs::write(&p, b).unwrap();
        p
    };
    let old = without_recorded_settings(&bytes);
    file::load(&put("probe.bin", &old)).expect("the blanked header still loads");
    std::fs::remove_file(maps.join("probe.bin")).unwrap();
    // Named for other settings than its header records.
    let renamed = put(&name.replace(&key, "deadbeef"), &bytes);
    // Written before headers recorded their build settings (under some older key): the cache
    // cannot tell what built it.
    let unrecorded = put(&name.replace(&key, "2c5a2418"), &old);
    // Built by a newer build revision, or written in a newer format (another trocar's).
    let revision = format!(
        "\"build_revision\":{}",
        trocar::capmap::build::BUILD_REVISION
    );
    let newer = put(
        &name.replace(&key, "0000beef"),
        &edited(&bytes, &revision, "\"build_revision\":9"),
    );
    let mut future = bytes.clone();
    future[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let future = put(&name.replace(&key, "0000f00d"), &rechecksum(future));
    let mut past = bytes.clone();
    past[8..12].copy_from_slice(&(FORMAT_VERSION - 1).to_le_bytes());
    let past = put(&name.replace(&key, "000001d0"), &rechecksum(past));
    // Another model of the robot (the same name, another hash).
    let other = toy_robot("scan-other");
    let (_, out) = load_or_build(dir.path(), &other, Side::Left, &o, &|_| {}).unwrap();
    let CacheOutcome::Built {
        path: other_model, ..
    } = out
    else {
        panic!("expected a build")
    };
    // Damaged.
    let mut bad = bytes.clone();
    let n = bad.len();
    bad[n / 3] ^= 0x40;
    let corrupt = put(&name.replace(&key, "0badf11e"), &bad);
    // Temporary files of saves: one just written (a save may be under way), one an hour old.
    let fresh_tmp = put(".capmap-fresh.tmp", b"partial");
    let old_tmp = put(".capmap-old.tmp", b"partial");
    std::fs::File::options()
        .write(true)
        .open(&old_tmp)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - std::time::Duration::from_secs(3600))
        .unwrap();
    let notes = put("notes.txt", b"mine");
    let scan = |named: &dyn Fn(&str) -> Option<Robot>| cache::scan(dir.path(), named).unwrap();
    let this_model = |n: &str| (n == "toy").then(|| toy_robot("scan"));
    let entries = scan(&this_model);
    let status = |p: &std::path::Path| {
        entries
            .iter()
            .find(|e| e.path == p)
            .unwrap_or_else(|| panic!("{} not listed: {entries:#?}", p.display()))
            .status
            .clone()
    };
    let reason = |p: &std::path::Path| match status(p) {
        EntryStatus::Stale(r) | EntryStatus::Unknown(r) => r,
        EntryStatus::Current => String::new(),
    };
    assert_eq!(entries.len(), 11, "{entries:#?}");
    assert_eq!(status(&current), EntryStatus::Current);
    assert!(
        matches!(status(&renamed), EntryStatus::Unknown(_)),
        "{:?}",
        status(&renamed)
    );
    assert!(matches!(status(&unrecorded), EntryStatus::Stale(_)));
    assert!(
        reason(&unrecorded).contains("does not record its build settings"),
        "{}",
        reason(&unrecorded)
    );
    assert!(matches!(status(&other_model), EntryStatus::Unknown(_)));
    assert!(matches!(status(&newer), EntryStatus::Unknown(_)));
    assert!(reason(&newer).contains("newer"), "{}", reason(&newer));
    assert!(matches!(status(&future), EntryStatus::Unknown(_)));
    assert!(reason(&future).contains("newer"), "{}", reason(&future));
    assert!(
        matches!(status(&past), EntryStatus::Stale(_)),
        "{:?}",
        status(&past)
    );
    assert!(
        reason(&other_model).contains("another model"),
        "{}",
        reason(&other_model)
    );
    assert!(matches!(status(&corrupt), EntryStatus::Stale(_)));
    assert!(
        reason(&corrupt).contains("unreadable"),
        "{}",
        reason(&corrupt)
    );
    assert!(matches!(status(&fresh_tmp), EntryStatus::Unknown(_)));
    assert!(matches!(status(&old_tmp), EntryStatus::Stale(_)));
    assert!(matches!(status(&notes), EntryStatus::Unknown(_)));
    // An unknown robot: nothing readable is stale.
    for e in scan(&|_| None) {
        if e.robot.is_some() {
            assert!(matches!(e.status, EntryStatus::Unknown(_)), "{e:?}");
        }
    }

    let mut want = vec![unrecorded.clone(), corrupt, old_tmp, past];
    want.sort();
    let want_bytes: u64 = want
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    let (removed, freed) = cache::prune(&entries).unwrap();
    assert_eq!(removed, want);
    assert_eq!(freed, want_bytes);
    for p in [
        &current,
        &renamed,
        &fresh_tmp,
        &notes,
        &other_model,
        &newer,
        &future,
    ] {
        assert!(p.is_file(), "{} removed", p.display());
    }
    for p in &want {
        assert!(!p.exists(), "{} kept", p.display());
    }
    let (_, out) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {
        panic!("must not rebuild")
    })
    .unwrap();
    assert!(matches!(out, CacheOutcome::Loaded(_)));
    // A map cached before the header recorded its settings, under this revision's key: stale,
    // and rebuilt (with the reason) rather than loaded.
    std::fs::write(&current, &old).unwrap();
    assert!(matches!(
        cache::scan(dir.path(), &this_model)
            .unwrap()
            .into_iter()
            .find(|e| e.path == current)
            .unwrap()
            .status,
        EntryStatus::Stale(_)
    ));
    let (_, out) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {}).unwrap();
    let CacheOutcome::Built {
        refused: Some(why), ..
    } = out
    else {
        panic!("expected a rebuild with a reason, got {out:?}")
    };
    assert!(
        matches!(why, CapmapError::SettingsMismatch { .. }),
        "{why:?}"
    );
    assert!(why.to_string().contains("not recorded"), "{why}");
    assert_eq!(std::fs::read(&current).unwrap().len(), bytes.len());
    let (_, out) = load_or_build(dir.path(), &robot, Side::Left, &o, &|_| {
        panic!("must not rebuild")
    })
    .unwrap();
    assert!(matches!(out, CacheOutcome::Loaded(_)));
}
