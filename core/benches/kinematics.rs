//! FK and IK benchmarks, side by side with the `k` crate on the same chain (built from our URDF tree).
//!
//! `cargo bench -p trocar-core --bench kinematics` — prints a summary table (success rates, median IK
//! latency) before criterion's timings. Figures go in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use k::nalgebra as kn;
use k::InverseKinematicsSolver;
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use std::time::Instant;
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{fk_all, fk_ee, ik, ArmChain, ArmScratch, IkOptions, IkTarget};
use trocar::robot::urdf::JointKind;
use trocar::robot::{resolve_robot, Robot, Side};

fn to_k(t: &Isometry3<f64>) -> kn::Isometry3<f64> {
    let q = t.rotation.quaternion();
    let v = t.translation.vector;
    kn::Isometry3::from_parts(
        kn::Translation3::new(v.x, v.y, v.z),
        kn::UnitQuaternion::from_quaternion(kn::Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

/// The same arm as a `k` serial chain.
/// (k's nodes hold weak references to their parents: keep them all alive in `nodes`.)
fn k_chain(robot: &Robot, side: Side) -> k::SerialChain<f64> {
    let arm = robot.arm(side);
    let tree = &robot.tree;
    let tip = tree.link(&arm.tip_link).unwrap();
    let path = tree.path(robot.base_link, tip).unwrap();
    let mut nodes: Vec<k::Node<f64>> = Vec::new();
    for &ji in &path {
        let j = &tree.joints[ji];
        let actuated = arm.joint_names.contains(&j.name);
        let (origin, jt, limits) = if actuated && j.kind == JointKind::Revolute {
            let a = j.axis.into_inner();
            (
                j.parent_from_joint,
                k::JointType::Rotational {
                    axis: kn::Unit::new_normalize(kn::Vector3::new(a.x, a.y, a.z)),
                },
                Some(k::joint::Range::new(j.lower, j.upper)),
            )
        } else {
            (
                j.parent_from_joint * j.motion(robot.locked_value(&j.name)),
                k::JointType::Fixed,
                None,
            )
        };
        let node: k::Node<f64> = k::NodeBuilder::new()
            .name(&j.name)
            .origin(to_k(&origin))
            .joint_type(jt)
            .limits(limits)
            .into_node();
        if let Some(p) = nodes.last() {
            node.set_parent(p);
        }
        nodes.push(node);
    }
    let end: k::Node<f64> = k::NodeBuilder::new()
        .name("ee")
        .origin(to_k(&arm.ee_offset))
        .into_node();
    end.set_parent(nodes.last().unwrap());
    nodes.push(end);
    k::SerialChain::new_unchecked(k::Chain::from_nodes(nodes))
}

fn random_q(arm: &ArmChain, rng: &mut impl Rng) -> Vec<f64> {
    (0..arm.dof())
        .map(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
        .collect()
}

struct Case {
    name: &'static str,
    robot: Robot,
}

fn cases() -> Vec<Case> {
    ["g1", "h1_2"]
        .into_iter()
        .map(|name| Case {
            name,
            robot: Robot::load(&resolve_robot(name).unwrap()).unwrap(),
        })
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Success rate and median latency on FK-generated targets, trocar vs k (k gets random restarts
/// with the same attempt budget and its own default tolerance of 1 mm / 0.005 rad).
fn ik_summary() {
    println!("\nIK summary (200 FK-generated full-pose targets per arm, single thread)");
    println!(
        "{:8} {:>14} {:>12} {:>14} {:>12}",
        "robot", "trocar ok", "median us", "k ok", "median us"
    );
    for c in cases() {
        let arm = c.robot.arm(Side::Left);
        let kc = k_chain(&c.robot, Side::Left);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
        let mut s = ArmScratch::new(arm);
        let mut is = IkScratch::new(arm);
        let opts = IkOptions::default();
        let solver = k::JacobianIkSolver::default();
        let (mut ok_t, mut ok_k, mut t_t, mut t_k) = (0, 0, Vec::new(), Vec::new());
        let n = 200;
        for _ in 0..n {
            let q0 = random_q(arm, &mut rng);
            let target = fk_all(arm, &mut s, &q0).to_iso();
            let t = Instant::now();
            let out = ik(
                arm,
                &mut is,
                &IkTarget::Pose(target),
                &opts,
                &[],
                &mut |_| true,
            );
            t_t.push(t.elapsed().as_secs_f64() * 1e6);
            ok_t += !out.solutions.is_empty() as usize;
            let kt = to_k(&target);
            let t = Instant::now();
            let mut found = false;
            for _ in 0..opts.max_attempts {
                kc.set_joint_positions_clamped(&random_q(arm, &mut rng));
                if solver.solve(&kc, &kt).is_ok() {
                    found = true;
                    break;
                }
            }
            t_k.push(t.elapsed().as_secs_f64() * 1e6);
            ok_k += found as usize;
        }
        println!(
            "{:8} {:>13.1}% {:>12.1} {:>13.1}% {:>12.1}",
            c.name,
            100.0 * ok_t as f64 / n as f64,
            median(&mut t_t),
            100.0 * ok_k as f64 / n as f64,
            median(&mut t_k)
        );
    }
}

fn bench(cr: &mut Criterion) {
    ik_summary();
    for c in cases() {
        let arm = c.robot.arm(Side::Left);
        let kc = k_chain(&c.robot, Side::Left);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let qs: Vec<Vec<f64>> = (0..1024).map(|_| random_q(arm, &mut rng)).collect();
        // Same chain, same numbers.
        let mut s = ArmScratch::new(arm);
        for q in qs.iter().take(16) {
            kc.set_joint_positions_unchecked(q);
            let a = kc.end_transform();
            let b = fk_all(arm, &mut s, q);
            assert!(
                (a.translation.vector.x - b.p.x).abs() < 1e-12,
                "k chain differs from ours: {a} vs {:?} (k dof {})",
                b.p,
                kc.dof()
            );
        }
        let mut g = cr.benchmark_group(format!("fk_{}_left", c.name));
        let mut i = 0;
        g.bench_function("trocar_ee", |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(fk_ee(arm, black_box(&qs[i])))
            });
        });
        g.bench_function("trocar_all_frames", |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(fk_all(arm, &mut s, black_box(&qs[i])))
            });
        });
        g.bench_function("k", |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                kc.set_joint_positions_unchecked(black_box(&qs[i]));
                black_box(kc.end_transform())
            });
        });
        g.finish();
        let targets: Vec<Isometry3<f64>> =
            qs.iter().map(|q| fk_all(arm, &mut s, q).to_iso()).collect();
        let mut is = IkScratch::new(arm);
        let opts = IkOptions::default();
        let mut g = cr.benchmark_group(format!("ik_{}_left", c.name));
        g.bench_function("trocar", |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(ik(
                    arm,
                    &mut is,
                    &IkTarget::Pose(targets[i]),
                    &opts,
                    &[],
                    &mut |_| true,
                ))
            });
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
