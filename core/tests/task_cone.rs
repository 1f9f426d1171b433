//! Cone task spaces (reference Sec. IV-C): the region matches the volume formula, samples are uniform in
//! it (χ² over depth shells, angular rings, azimuth sectors), tip orientations follow the tool.

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::{PI, TAU};
use trocar::task::cone::{uniformity_chi2, Chi2, Cone, Uniformity};
use trocar::task::perpendicular_basis;
use trocar::task::targets::sample_tip_pose;
use trocar::task::tool::Tool;

fn cones() -> Vec<Cone> {
    vec![
        Cone::new(
            Vector3::new(0.1, 0.2, 1.0),
            Vector3::new(0.2, 0.1, -1.0),
            24f64.to_radians(),
            0.197,
            0.2663,
        )
        .unwrap(),
        Cone::new(
            Vector3::zeros(),
            Vector3::new(-1.0, 0.0, 0.0),
            50f64.to_radians(),
            0.183,
            0.2684,
        )
        .unwrap(),
        Cone::new(
            Vector3::new(0.0, 0.0, 0.5),
            Vector3::z(),
            120f64.to_radians(),
            0.0,
            0.1,
        )
        .unwrap(),
    ]
}

const P_MIN: f64 = 1e-3;

fn assert_uniform(u: &Uniformity, what: &str) {
    assert_eq!(u.outside, 0, "{what}: points outside the cone");
    for (name, c) in [
        ("depth shells", u.depth_shells),
        ("angular rings", u.angular_rings),
        ("azimuth sectors", u.azimuth_sectors),
        ("shells x rings", u.shells_by_rings),
    ] {
        assert!(
            c.p_value > P_MIN,
            "{what}: {name} chi2 {:.1} (dof {}) p {:.2e}",
            c.statistic,
            c.dof,
            c.p_value
        );
    }
}

fn report(u: &Uniformity) -> String {
    let f = |c: Chi2| format!("{:.1}/{} (p {:.3})", c.statistic, c.dof, c.p_value);
    format!(
        "depth {} rings {} azimuth {} joint {}",
        f(u.depth_shells),
        f(u.angular_rings),
        f(u.azimuth_sectors),
        f(u.shells_by_rings)
    )
}

/// Uniform points in the cone by rejection from its bounding box: a sampler independent of the library's.
fn rejection_sample(cone: &Cone, n: usize, rng: &mut impl Rng) -> (Vec<Vector3<f64>>, usize) {
    let rad = cone.r_max * cone.half_angle.tan();
    let (m1, m2) = perpendicular_basis(&cone.axis);
    let mut pts = Vec::new();
    let mut tries = 0;
    while pts.len() < n {
        tries += 1;
        let z = rng.random_range(0.0..cone.r_max);
        let (u, v) = (rng.random_range(-rad..rad), rng.random_range(-rad..rad));
        let p = cone.apex + cone.axis.into_inner() * z + m1 * u + m2 * v;
        if cone.contains(&p) {
            pts.push(p);
        }
    }
    (pts, tries)
}

#[test]
fn the_region_has_the_reference_volume() {
    // Monte Carlo volume of the set `contains` describes, against V = π tan²α (r_max³ − r_min³)/3.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    for cone in cones() {
        let n = 20_000;
        let (_, tries) = rejection_sample(&cone, n, &mut rng);
        let rad = cone.r_max * cone.half_angle.tan();
        let box_volume = cone.r_max * (2.0 * rad) * (2.0 * rad);
        let frac = n as f64 / tries as f64;
        let est = box_volume * frac;
        let sigma = box_volume * (frac * (1.0 - frac) / tries as f64).sqrt();
        let v =
            PI * cone.half_angle.tan().powi(2) * (cone.r_max.powi(3) - cone.r_min.powi(3)) / 3.0;
        assert!((cone.volume() - v).abs() <= 1e-15 * v);
        assert!(
            (est - v).abs() < 4.0 * sigma,
            "MC volume {est:e} vs formula {v:e} (sigma {sigma:e})"
        );
    }
}

#[test]
fn samples_pass_chi_square_and_biased_samplers_fail() {
    let n = 20_000;
    for (i, cone) in cones().iter().enumerate() {
        let pts = cone.sample_points(n, 100 + i as u64);
        let u = uniformity_chi2(cone, &pts, 10, 10, 8);
        eprintln!(
            "cone {i} (span {:.0}°): library sampler, N = {n}: {}",
            cone.span().to_degrees(),
            report(&u)
        );
        assert_uniform(&u, "library sampler");

        // The χ² cells are right: an independent rejection sampler passes too.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(200 + i as u64);
        let (ref_pts, _) = rejection_sample(cone, n, &mut rng);
        let u = uniformity_chi2(cone, &ref_pts, 10, 10, 8);
        eprintln!("cone {i}: rejection sampler: {}", report(&u));
        assert_uniform(&u, "rejection sampler");

        // And the test can fail: depth uniform instead of ∝ z², lateral radius uniform instead of
        // ∝ sqrt, or a spherical sector (distance uniform in r³, angle uniform in cos) instead of the cone.
        let (m1, m2) = perpendicular_basis(&cone.axis);
        let t = cone.half_angle.tan();
        let mut biased = |mode: u8| -> Vec<Vector3<f64>> {
            (0..n)
                .map(|_| {
                    let (a, b, c) = (
                        rng.random::<f64>(),
                        rng.random::<f64>(),
                        TAU * rng.random::<f64>(),
                    );
                    let lat = m1 * c.cos() + m2 * c.sin();
                    match mode {
                        0 => {
                            let z = cone.r_min + a * (cone.r_max - cone.r_min);
                            cone.apex + cone.axis.into_inner() * z + lat * (z * t * b.sqrt())
                        }
                        1 => {
                            let z = (cone.r_min.powi(3)
                                + a * (cone.r_max.powi(3) - cone.r_min.powi(3)))
                            .cbrt();
                            cone.apex + cone.axis.into_inner() * z + lat * (z * t * b)
                        }
                        _ => {
                            let r = (cone.r_min.powi(3)
                                + a * (cone.r_max.powi(3) - cone.r_min.powi(3)))
                            .cbrt();
                            let cos_b = 1.0 - b * (1.0 - cone.half_angle.cos());
                            let sin_b = (1.0 - cos_b * cos_b).sqrt();
                            cone.apex + (cone.axis.into_inner() * cos_b + lat * sin_b) * r
                        }
                    }
                })
                .collect()
        };
        let depth_bias = uniformity_chi2(cone, &biased(0), 10, 10, 8);
        assert!(
            depth_bias.depth_shells.p_value < 1e-6,
            "uniform depth detected: {}",
            report(&depth_bias)
        );
        let radial_bias = uniformity_chi2(cone, &biased(1), 10, 10, 8);
        assert!(
            radial_bias.angular_rings.p_value < 1e-6,
            "uniform lateral radius detected: {}",
            report(&radial_bias)
        );
        if cone.r_min > 0.0 {
            // A spherical sector's points: those beyond r_max in depth do not exist, those near the rim are
            // fewer; the depth/angle tables see it.
            let sector = uniformity_chi2(cone, &biased(2), 10, 10, 8);
            assert!(
                sector.shells_by_rings.p_value < 1e-6 || sector.depth_shells.p_value < 1e-6,
                "spherical sector detected: {}",
                report(&sector)
            );
        }
    }
}

#[test]
fn sampling_is_deterministic_for_a_seed_and_frame_independent() {
    let cone = cones()[0];
    assert_eq!(cone.sample_points(500, 9), cone.sample_points(500, 9));
    assert_ne!(cone.sample_points(500, 9), cone.sample_points(500, 10));
    let w = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.1, 0.7, -0.3));
    let moved = cone.transformed(&w);
    assert!((moved.volume() - cone.volume()).abs() < 1e-18);
    for p in cone.sample_points(500, 3) {
        assert!(moved.contains(&w.transform_point(&p.into()).coords));
    }
}

#[test]
fn bad_cone_parameters_are_refused() {
    let apex = Vector3::zeros();
    let axis = Vector3::z();
    let d = |x: f64| x.to_radians();
    for (span, r0, r1, field) in [
        (d(180.0), 0.1, 0.2, "span"),
        (d(200.0), 0.1, 0.2, "span"),
        (0.0, 0.1, 0.2, "span"),
        (f64::NAN, 0.1, 0.2, "span"),
        (d(30.0), 0.2, 0.2, "r_max"),
        (d(30.0), 0.3, 0.2, "r_max"),
        (d(30.0), -0.1, 0.2, "r_min"),
        (d(30.0), f64::NAN, 0.2, "r_min"),
        (d(30.0), 0.1, f64::INFINITY, "r_max"),
    ] {
        let err = Cone::new(apex, axis, span, r0, r1).unwrap_err().to_string();
        assert!(err.starts_with(field), "{field}: {err}");
    }
    assert!(Cone::new(apex, Vector3::zeros(), d(30.0), 0.1, 0.2)
        .unwrap_err()
        .to_string()
        .starts_with("axis"));
    assert!(Cone::new(Vector3::new(f64::NAN, 0.0, 0.0), axis, d(30.0), 0.1, 0.2).is_err());
}

#[test]
fn tip_orientations_follow_the_tool() {
    let endo = Tool::load_named("endoscope").unwrap();
    let wristed = Tool::load_named("wristed").unwrap();
    let cone = cones()[0];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    // Endoscope: the viewing axis on the line from the RCM; the roll about it uniform (χ², 12 bins).
    let mut roll_bins = [0usize; 12];
    for _ in 0..12_000 {
        let tip = sample_tip_pose(&cone, &endo, &mut rng).unwrap();
        let d = (tip.translation.vector - cone.apex).normalize();
        let x = tip.rotation * Vector3::x();
        assert!((x - d).norm() < 1e-12);
        let y = tip.rotation * Vector3::y();
        let (m1, m2) = perpendicular_basis(&d);
        let roll = y.dot(&m2).atan2(y.dot(&m1)).rem_euclid(TAU);
        roll_bins[((roll / TAU * 12.0) as usize).min(11)] += 1;
    }
    let c = Chi2::equal_cells(&roll_bins);
    assert!(
        c.p_value > P_MIN,
        "endoscope roll not uniform: chi2 {} p {}",
        c.statistic,
        c.p_value
    );
    // Wristed: the tip axis within the wrist's reach of the shaft direction (pitch, yaw ±80° bend the
    // tip axis by at most acos(cos²80°) ≈ 88.3° from the shaft, which runs within ~3° of the RCM line).
    let mut max_bend = 0.0f64;
    for _ in 0..5_000 {
        let tip = sample_tip_pose(&cone, &wristed, &mut rng).unwrap();
        let x = tip.rotation * Vector3::x();
        let bend = x.angle(&(tip.translation.vector - cone.apex));
        max_bend = max_bend.max(bend);
    }
    assert!(
        max_bend < 92f64.to_radians(),
        "max bend {}",
        max_bend.to_degrees()
    );
    assert!(
        max_bend > 60f64.to_radians(),
        "orientations use the wrist range, max bend {}",
        max_bend.to_degrees()
    );
}
