//! The 5D grid: exact direction lookup, lattice quality and symmetry, D round trips, mirror
//! equivariance of D.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::capmap::validate::random_unit;
use trocar::capmap::{DirectionLattice, Grid, GridParams, VoxelBox};
use trocar::geometry::mirror_y;

fn random_pose(rng: &mut impl Rng, half: f64) -> Isometry3<f64> {
    let p = Vector3::new(
        rng.random_range(-half..half),
        rng.random_range(-half..half),
        rng.random_range(-half..half),
    );
    let axis = random_unit(rng);
    let angle = rng.random_range(0.0..std::f64::consts::PI);
    Isometry3::from_parts(p.into(), UnitQuaternion::from_scaled_axis(axis * angle))
}

#[test]
fn nearest_direction_is_exact_against_brute_force() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    for n in [100usize, 20, 7, 2, 1, 257] {
        let l = DirectionLattice::new(n);
        let (cells, max_cands) = l.lookup_stats();
        assert!(
            max_cands <= 8,
            "n = {n}: {max_cands} candidates in a cell of {cells}"
        );
        // Uniform directions, unnormalized inputs, and adversarial ones near cell boundaries:
        // midpoints of lattice pairs (Voronoi edges) and cube-map edges, slightly perturbed.
        for _ in 0..200_000 {
            let u = random_unit(&mut rng) * rng.random_range(0.5..2.0);
            assert_eq!(
                l.nearest(&u),
                l.nearest_brute_force(&u),
                "n = {n}, u = {u:?}"
            );
        }
        for i in 0..n {
            for j in 0..n.min(40) {
                let m = l.direction(i) + l.direction(j);
                if m.norm() < 1e-6 {
                    continue;
                }
                for _ in 0..4 {
                    let u = m.normalize() + random_unit(&mut rng) * 1e-9;
                    assert_eq!(
                        l.nearest(&u),
                        l.nearest_brute_force(&u),
                        "n = {n}, near edge {i}-{j}"
                    );
                }
            }
        }
        for _ in 0..20_000 {
            // On cube-map cell edges: a coordinate ratio exactly at a cell boundary.
            let mut u = random_unit(&mut rng);
            let (a, b) = (rng.random_range(0..3), rng.random_range(0..3));
            u[a] = u[b].abs();
            assert_eq!(
                l.nearest(&u),
                l.nearest_brute_force(&u),
                "n = {n}, cube edge"
            );
        }
    }
}

#[test]
fn lattice_is_near_uniform_and_mirror_symmetric() {
    let n = 100;
    let l = DirectionLattice::new(n);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    // Covering radius (largest angle to the nearest point) and smallest separation, compared with
    // the ideal cap of area 4π/n (angular radius ≈ 2/√n).
    let ideal = (1.0 - 2.0 / n as f64).acos();
    let cover = (0..200_000)
        .map(|_| {
            let u = random_unit(&mut rng);
            u.dot(&l.direction(l.nearest(&u))).clamp(-1.0, 1.0).acos()
        })
        .fold(0.0, f64::max);
    let mut sep = f64::INFINITY;
    for i in 0..n {
        for j in i + 1..n {
            sep = sep.min(l.direction(i).dot(&l.direction(j)).clamp(-1.0, 1.0).acos());
        }
    }
    eprintln!("n = {n}: covering radius {cover:.3} rad, min separation {sep:.3} rad, ideal cap {ideal:.3} rad");
    // (The plain Fibonacci lattice of 100 points: covering radius 0.271 rad, separation 0.310 rad.)
    assert!(cover < 1.55 * ideal, "covering radius {cover}");
    assert!(sep > 0.9 * ideal, "min separation {sep}");
    for k in 0..n {
        let d = l.direction(k);
        let m = l.direction(l.mirror(k));
        assert!((m - Vector3::new(d.x, -d.y, d.z)).norm() < 1e-15);
    }
}

#[test]
fn discretize_round_trips_through_bin_centres() {
    let params = GridParams {
        voxel: 0.05,
        directions: 30,
        rolls: 6,
    };
    let g = Grid::new(
        params,
        VoxelBox {
            lo: [-3, -4, -2],
            dims: [6, 7, 5],
        },
    )
    .unwrap();
    // Every bin: D(centre(k)) = k.
    for k in 0..g.bin_count() {
        let b = g.bin(k);
        assert_eq!(g.index(b), k);
        assert_eq!(g.discretize(&g.center(b)), Some(b), "bin {k}");
    }
    // The reference resolution on a sample of bins.
    let g = Grid::new(
        GridParams::default(),
        VoxelBox {
            lo: [-20, -20, -20],
            dims: [40, 40, 40],
        },
    )
    .unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for _ in 0..100_000 {
        let b = g.bin(rng.random_range(0..g.bin_count()));
        assert_eq!(g.discretize(&g.center(b)), Some(b));
    }
    // Any pose is within the half-widths of its bin centre.
    let (hp, hr) = g.half_widths();
    let cell = g.direction_cell_radius();
    for _ in 0..100_000 {
        let pose = random_pose(&mut rng, 0.39);
        let b = g.discretize(&pose).unwrap();
        let c = g.center(b);
        let dp = pose.translation.vector - c.translation.vector;
        assert!(dp.iter().all(|x| x.abs() <= hp + 1e-12), "position {dp:?}");
        let (xa, xc) = (pose.rotation * Vector3::x(), c.rotation * Vector3::x());
        let (k, r) = g.split(b.orientation);
        assert_eq!(g.lattice().nearest(&xa), k as usize);
        assert!(xa.dot(&xc).clamp(-1.0, 1.0).acos() <= cell + 0.02);
        let roll = g.roll_of(k as usize, &xa, &(pose.rotation * Vector3::y()));
        let d = (roll - g.roll_center(r) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(d.abs() <= hr + 1e-12, "roll off by {d}");
    }
    // Outside the box: None.
    assert_eq!(g.discretize(&Isometry3::translation(0.41, 0.0, 0.0)), None);
    assert_eq!(
        g.discretize(&Isometry3::translation(f64::NAN, 0.0, 0.0)),
        None
    );
}

#[test]
fn discretize_commutes_with_the_mirror() {
    let g = Grid::new(
        GridParams::default(),
        VoxelBox {
            lo: [-20, -20, -20],
            dims: [40, 40, 40],
        },
    )
    .unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let mut same = 0;
    let n = 100_000;
    for _ in 0..n {
        let pose = random_pose(&mut rng, 0.39);
        let b = g.discretize(&pose).unwrap();
        let m = g.discretize(&mirror_y(&pose)).unwrap();
        let (c, o) = g.mirror_parts(g.voxel_coords(b.voxel), b.orientation);
        if g.voxel_coords(m.voxel) == c && m.orientation == o {
            same += 1;
        }
    }
    // Exact but for poses within rounding of a bin boundary.
    assert!(same as f64 >= n as f64 * 0.9999, "{same} of {n}");
    // Bin centres mirror onto bin centres exactly.
    for _ in 0..10_000 {
        let b = g.bin(rng.random_range(0..g.bin_count()));
        let (c, o) = g.mirror_parts(g.voxel_coords(b.voxel), b.orientation);
        let mb = trocar::capmap::Bin {
            voxel: g.voxel_number(c).unwrap(),
            orientation: o,
        };
        let (dp, da) = trocar::geometry::pose_error(&mirror_y(&g.center(b)), &g.center(mb));
        assert!(dp < 1e-12 && da < 1e-7, "{dp} {da}");
    }
}

#[test]
fn bad_grids_are_refused() {
    for p in [
        GridParams {
            voxel: 0.0,
            ..Default::default()
        },
        GridParams {
            voxel: f64::NAN,
            ..Default::default()
        },
        GridParams {
            directions: 0,
            ..Default::default()
        },
        GridParams {
            rolls: 0,
            ..Default::default()
        },
    ] {
        assert!(p.validate().is_err(), "{p:?}");
    }
}
