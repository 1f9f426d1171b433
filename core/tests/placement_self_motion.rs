//! The self-motion walk of the evaluation's IK: from a converged but self-colliding solution, a
//! redundant arm steps along its self-motion and re-converges. Poses of collision-free random
//! configurations that one random start misses (its solution collides) are reached this way; every
//! such solution passes the FK, limit and self-collision re-checks, and a solve that succeeds
//! without the walk returns the same configuration with it.

mod placement_common;

use placement_common::model;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::kinematics::{fk_all, ArmScratch, CollisionScratch};
use trocar::placement::evaluate::{EvalOptions, IkSolver, LmIk, SolverScratch};
use trocar::robot::Side;

#[test]
fn the_self_motion_walk_reaches_poses_a_colliding_solution_misses() {
    let m = model("g1");
    let arm = m.arm(Side::Left);
    let chain = &arm.chain;
    assert!(chain.dof() > 6, "the fixture needs a redundant arm");
    let walk = LmIk::from_eval(&EvalOptions::default());
    assert!(walk.self_motion_steps > 0);
    let plain = LmIk {
        self_motion_steps: 0,
        ..walk.clone()
    };
    let (tol_p, tol_a) = (walk.opts.position_tolerance, walk.opts.angle_tolerance);
    let mut scratch = SolverScratch::new(arm);
    let (mut fk, mut cs) = (ArmScratch::new(chain), CollisionScratch::default());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let (mut poses, mut only_walk) = (0, 0);
    for i in 0..3000u64 {
        let q = chain.random_configuration(&mut rng);
        let pose = fk_all(chain, &mut fk, &q).to_iso();
        if arm.collision.check(&fk, &mut cs) {
            continue;
        }
        poses += 1;
        let a = plain.solve(arm, &pose, &[], 1, i, &mut scratch);
        let b = walk.solve(arm, &pose, &[], 1, i, &mut scratch);
        match (a, b) {
            (Some(a), b) => assert_eq!(Some(a), b, "pose {i}: the walk changed a success"),
            (None, Some(b)) => {
                only_walk += 1;
                let f = fk_all(chain, &mut fk, &b).to_iso();
                let err = f.inverse() * pose;
                assert!(err.translation.vector.norm() <= tol_p, "pose {i}: position");
                assert!(err.rotation.angle() <= tol_a + 1e-12, "pose {i}: angle");
                assert!(chain.within_limits(&b, 1e-9), "pose {i}: limits");
                assert!(!arm.collision.check(&fk, &mut cs), "pose {i}: collides");
            }
            (None, None) => {}
        }
    }
    assert!(poses > 500, "only {poses} collision-free configurations");
    assert!(
        only_walk >= 3,
        "the walk reached {only_walk} of {poses} poses one start missed"
    );
}
