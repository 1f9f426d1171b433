//! The 3D stance test of S_B against hand-built cases: feet may go under the top's overhang, a
//! thigh through the top's edge and feet on the pedestal are refused, and two robots keep their
//! bodies apart.

use std::f64::consts::FRAC_PI_2;
use trocar::robot::{resolve_robot, Robot};
use trocar::task::base_region::{BasePose, BaseRegion};
use trocar::task::procedure::Procedure;
use trocar::task::stance::{bodies_clear, StanceBody};

fn g1() -> Robot {
    Robot::load(&resolve_robot("g1").unwrap()).unwrap()
}

fn chole() -> Procedure {
    Procedure::load_named("cholecystectomy").unwrap()
}

/// The procedure with its YAML `table:` section's `base:` replaced.
fn with_base(base: &str) -> Result<Procedure, trocar::task::TaskError> {
    let dir = trocar::task::procedure::procedures_dir();
    let path = dir.join("cholecystectomy.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.replace(
        "  default_height: 0.80\n",
        &format!("  default_height: 0.80\n  base: {base}\n"),
    );
    Procedure::from_yaml(&text, &path)
}

/// G1 on the patient's left (−y) facing the table (+y), its pelvis `d` from the midline.
fn facing(robot: &Robot, d: f64) -> BasePose {
    BasePose {
        x: 0.2,
        y: -d,
        z: robot.config.standing_base_height,
        yaw: FRAC_PI_2,
    }
}

/// The smallest distance from the midline (1 mm steps from 1 m in) that `region` admits.
fn closest(region: &BaseRegion, robot: &Robot, h: f64) -> f64 {
    let mut d = 1.0;
    while d > 0.0 && region.admits_at(&facing(robot, d - 0.001), h) {
        d -= 0.001;
    }
    d
}

#[test]
fn feet_go_under_the_overhang_of_the_top() {
    let (robot, p) = (g1(), chole());
    let footprint = BaseRegion::for_robot(&p, 0.8, &robot.config).unwrap();
    let body = footprint.clone().with_body(&robot, &p);
    let d_fp = closest(&footprint, &robot, 0.8);
    let d_body = closest(&body, &robot, 0.8);
    assert!(
        d_body < d_fp - 0.02,
        "body rule {d_body:.3} m vs footprint rule {d_fp:.3} m"
    );
    // At the body rule's closest stance, the feet (front of the footprint) are under the top.
    let fp = robot.config.footprint;
    let toes = d_body - (fp.x_offset + fp.length / 2.0);
    let edge = p.table.top.width / 2.0;
    assert!(toes < edge, "toes at {toes:.3} m, top edge at {edge:.3} m");
    // ... and the body keeps the clearance: the first inadmissible step names what it meets.
    let c = body
        .contact(&facing(&robot, d_body - 0.002), 0.8)
        .expect("one step closer meets something");
    assert!(c.distance < p.room.table_clearance, "{c:?}");
}

#[test]
fn a_thigh_through_the_top_edge_is_refused() {
    let (robot, p) = (g1(), chole());
    let body = BaseRegion::for_robot(&p, 0.6, &robot.config)
        .unwrap()
        .with_body(&robot, &p);
    // With the top at its lowest (0.52–0.60 m), it is at the height of the thighs.
    let d = closest(&body, &robot, 0.6);
    let c = body.contact(&facing(&robot, d - 0.01), 0.6).unwrap();
    assert_eq!(c.solid, "table top", "{c:?}");
    assert!(
        c.body_part.contains("hip") || c.body_part.contains("knee") || c.body_part == "pelvis",
        "{c:?}"
    );
    // Deep under the top the thighs are inside it.
    let c = body.contact(&facing(&robot, 0.2), 0.6).unwrap();
    assert_eq!(c.distance, 0.0, "{c:?}");
}

#[test]
fn the_pedestal_is_refused() {
    let robot = g1();
    // A pedestal nearly as wide as the top, down to the floor: the feet can no longer go under.
    let wide = with_base("{ centre: [0.2, 0.0, -0.44], size: [1.2, 0.52, 0.72] }").unwrap();
    let region = BaseRegion::for_robot(&wide, 0.8, &robot.config)
        .unwrap()
        .with_body(&robot, &wide);
    let narrow = chole();
    let default = BaseRegion::for_robot(&narrow, 0.8, &robot.config)
        .unwrap()
        .with_body(&robot, &narrow);
    let d = closest(&default, &robot, 0.8);
    let c = region
        .contact(&facing(&robot, d), 0.8)
        .expect("the wide pedestal meets the feet");
    assert_eq!(
        (c.body_part.as_str(), c.solid.as_str()),
        ("feet", "table base")
    );
    assert!(closest(&region, &robot, 0.8) > d + 0.01);
}

#[test]
fn a_pedestal_inside_the_top_or_with_nan_is_refused_by_name() {
    let e = with_base("{ centre: [0.0, 0.0, -0.05], size: [0.5, 0.3, 0.5] }").unwrap_err();
    assert!(e.to_string().contains("base"), "{e}");
    assert!(e.to_string().contains("inside the top"), "{e}");
    let e = with_base("{ centre: [0.0, 0.0, -0.5], size: [.nan, 0.3, 0.5] }").unwrap_err();
    assert!(e.to_string().contains("base.size"), "{e}");
    let e = with_base("{ centre: [0.0, .nan, -0.5], size: [0.5, 0.3, 0.5] }").unwrap_err();
    assert!(e.to_string().contains("base.centre"), "{e}");
}

#[test]
fn two_robots_keep_their_bodies_apart() {
    let robot = g1();
    let body = StanceBody::new(&robot);
    assert!(body.part_names().contains(&"feet"));
    assert!(!body.part_names().iter().any(|n| n.contains("elbow")));
    let a = facing(&robot, 0.6);
    // Side by side along x: clear at 60 cm, not at 30 cm (G1 is 40 cm wide at the shoulders' base).
    let b = |dx: f64| BasePose { x: a.x + dx, ..a };
    let clear = |dx: f64| {
        bodies_clear(
            &body,
            &a.world_from_base(),
            &body,
            &b(dx).world_from_base(),
            0.1,
        )
    };
    assert!(clear(0.7) && !clear(0.3) && !clear(0.0));
    // The region's spacing test agrees.
    let p = chole();
    let r = BaseRegion::for_robot(&p, 0.8, &robot.config)
        .unwrap()
        .with_body(&robot, &p);
    assert_eq!(r.clear_of(&a, &r, &b(0.7), 0.1), clear(0.7));
    assert_eq!(r.clear_of(&a, &r, &b(0.3), 0.1), clear(0.3));
}

#[test]
fn a_tool_shaft_through_the_body_is_caught() {
    let robot = g1();
    let body = StanceBody::new(&robot);
    use nalgebra::Vector3;
    // A shaft across the torso in front of the shoulders (B: x forward, z up), at chest height.
    let through = body.segment_contact(
        &Vector3::new(0.0, -0.4, 0.25),
        &Vector3::new(0.0, 0.4, 0.25),
        0.005,
    );
    assert!(
        through.is_some(),
        "a shaft through the chest was not caught"
    );
    // The same shaft half a metre in front of the robot touches nothing.
    let ahead = body.segment_contact(
        &Vector3::new(0.5, -0.4, 0.25),
        &Vector3::new(0.5, 0.4, 0.25),
        0.005,
    );
    assert_eq!(ahead, None);
    // A shaft through the pelvis, front to back.
    let pelvis = body.segment_contact(
        &Vector3::new(-0.3, 0.0, 0.0),
        &Vector3::new(0.3, 0.0, 0.0),
        0.005,
    );
    assert!(pelvis.is_some());
}
