//! Which link pairs self-collide most often over random configurations (diagnostics for robot.yaml).
//! `cargo run --release -p trocar-core --example collision_pairs -- g1 left`
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use trocar::kinematics::{fk_all, ArmScratch, CollisionScratch, SelfCollision};
use trocar::robot::{resolve_robot, Robot, Side};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let r = Robot::load(&resolve_robot(args.get(1).map(String::as_str).unwrap_or("g1")).unwrap())
        .unwrap();
    let side: Side = args
        .get(2)
        .map(String::as_str)
        .unwrap_or("left")
        .parse()
        .unwrap();
    let arm = r.arm(side);
    let c = SelfCollision::new(&r, side);
    let mut s = ArmScratch::new(arm);
    let mut cs = CollisionScratch::default();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let mut counts: BTreeMap<(String, String), usize> = BTreeMap::new();
    let n = 5000;
    for _ in 0..n {
        let q: Vec<f64> = (0..arm.dof())
            .map(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
            .collect();
        fk_all(arm, &mut s, &q);
        if let Some((a, b)) = c.first_collision(&s, &mut cs) {
            *counts
                .entry((r.tree.link_names[a].clone(), r.tree.link_names[b].clone()))
                .or_default() += 1;
        }
    }
    let mut v: Vec<_> = counts.into_iter().collect();
    v.sort_by_key(|e| std::cmp::Reverse(e.1));
    println!(
        "pairs checked (moving-static, moving-moving): {:?}",
        c.pair_counts()
    );
    for ((a, b), k) in v.iter().take(15) {
        println!("{:6.2}%  {a} - {b}", 100.0 * *k as f64 / n as f64);
    }
}
