//! The admissible base region S_B: table clearance, room bounds, base heights, spacing of two bases.

use nalgebra::{Point3, Vector2};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use std::path::Path;
use trocar::robot::{Footprint, RobotConfig};
use trocar::task::base_region::{
    base_height_range, bases_clear, rect_gap, BasePose, BaseRegion, OrientedRect, Rect2,
};
use trocar::task::procedure::Procedure;

const FP: Footprint = Footprint {
    length: 0.36,
    width: 0.56,
    x_offset: 0.0,
};

fn robot_config(crouch: [f64; 2]) -> RobotConfig {
    let text = format!(
        "name: test\nurdf: test.urdf\nbase_frame: pelvis\nstanding_base_height: 0.79\ncrouch_range: [{}, {}]\n\
         footprint: {{ length: 0.36, width: 0.56 }}\narms:\n  left: {{ tip_link: a, joints: [j], ee_frame: e, nominal: [0.0] }}\n  \
         right: {{ tip_link: b, joints: [k], ee_frame: f, nominal: [0.0] }}\n",
        crouch[0], crouch[1]
    );
    RobotConfig::from_yaml(&text, Path::new("test/robot.yaml")).unwrap()
}

fn chole() -> Procedure {
    Procedure::load_named("cholecystectomy").unwrap()
}

#[test]
fn obstacle_is_the_floor_outline_of_the_tilted_table_and_patient() {
    let p = chole();
    let h = 0.8;
    let region = BaseRegion::from_procedure(&p, h, FP, [0.79, 0.79]).unwrap();
    // Independent: the 8 corners of the table top in W.
    let w = p.world_from_table(h).unwrap();
    let (l, wd, t) = (p.table.top.length, p.table.top.width, p.table.top.thickness);
    let mut xs = Vec::new();
    for sx in [-0.5, 0.5] {
        for sz in [0.0, -t] {
            xs.push((w * Point3::new(sx * l, 0.0, sz)).x);
        }
    }
    let (xmin, xmax) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    // The tilt shortens the outline (cos 20° < 1); patient solids lie on the top (within ~1 cm).
    assert!(region.obstacle.min.x <= xmin + 1e-12 && region.obstacle.min.x > xmin - 0.02);
    assert!(region.obstacle.max.x >= xmax - 1e-12 && region.obstacle.max.x < xmax + 0.02);
    assert!(region.obstacle.max.x - region.obstacle.min.x < l);
    assert!(region.obstacle.max.y >= wd / 2.0 && region.obstacle.max.y < wd / 2.0 + 0.01);
}

#[test]
fn poses_next_to_the_table_are_admissible_and_under_it_or_outside_the_room_are_not() {
    let p = chole();
    let region = BaseRegion::for_robot(&p, 0.8, &robot_config([0.0, 0.0])).unwrap();
    let edge = region.obstacle.max.y;
    let clearance = p.room.table_clearance;
    // Yaw 0: the footprint's width runs along y, so its near side is at y − width/2.
    let at = |y: f64, yaw: f64| BasePose {
        x: 0.0,
        y,
        z: 0.79,
        yaw,
    };
    let y_ok = edge + clearance + FP.width / 2.0;
    assert!(region.admits(&at(y_ok + 1e-6, 0.0)));
    assert!(!region.admits(&at(y_ok - 1e-3, 0.0)));
    // Turned by 90° to face the table (on its +y side), the shorter length faces it: it may stand
    // closer. Facing away (back to the patient) is not admissible.
    let y_turned = edge + clearance + FP.length / 2.0;
    assert!(region.admits(&at(y_turned + 1e-6, -FRAC_PI_2)));
    assert!(!region.admits(&at(y_turned + 1e-6, FRAC_PI_2)));
    assert!(!region.admits(&at(y_turned + 1e-6, 0.0)));
    // Under the table, outside the room, wrong height, NaN.
    assert!(!region.contains_xy(0.0, 0.0) && !region.admits(&at(0.0, 0.0)));
    assert!(!region.contains_xy(0.0, p.room.y[1] + 0.1));
    assert!(
        !region.admits(&at(p.room.y[1] - 0.1, 0.0)),
        "footprint sticks out of the room"
    );
    assert!(!region.admits(&BasePose {
        z: 0.7,
        ..at(1.0, 0.0)
    }));
    assert!(!region.admits(&at(f64::NAN, 0.0)));
    // world_from_base puts the base origin at (x, y, z), yaw about z.
    let b = BasePose {
        x: 1.0,
        y: -1.0,
        z: 0.79,
        yaw: FRAC_PI_2,
    };
    let t = b.world_from_base();
    assert!((t * Point3::new(1.0, 0.0, 0.0) - Point3::new(1.0, 0.0, 0.79)).norm() < 1e-12);
}

#[test]
fn base_heights_follow_the_robot() {
    let cfg = robot_config([0.0, 0.12]);
    assert_eq!(base_height_range(&cfg), [0.79 - 0.12, 0.79]);
    let region = BaseRegion::for_robot(&chole(), 0.8, &cfg).unwrap();
    let b = |z: f64| BasePose {
        x: 0.0,
        y: -1.2,
        z,
        yaw: 0.0,
    };
    assert!(region.admits(&b(0.79)) && region.admits(&b(0.70)) && region.admits(&b(0.67)));
    assert!(!region.admits(&b(0.66)) && !region.admits(&b(0.80)));
}

#[test]
fn spacing_between_two_bases() {
    // Axis-aligned, side by side along x with a 0.2 m gap.
    let a = BasePose {
        x: 0.0,
        y: 0.0,
        z: 0.8,
        yaw: 0.0,
    };
    let b = BasePose {
        x: FP.length + 0.2,
        ..a
    };
    let gap = rect_gap(&a.footprint_rect(&FP), &b.footprint_rect(&FP));
    assert!((gap - 0.2).abs() < 1e-12);
    assert!(bases_clear((&FP, &a), (&FP, &b), 0.2 - 1e-9));
    assert!(!bases_clear((&FP, &a), (&FP, &b), 0.2 + 1e-9));
    // Overlap.
    assert!(!bases_clear(
        (&FP, &a),
        (&FP, &BasePose { x: 0.1, ..a }),
        0.0
    ));
    // A square turned by 45° with its corner towards another: gap = distance − half − half·√2.
    let sq = Footprint {
        length: 0.4,
        width: 0.4,
        x_offset: 0.0,
    };
    let c = BasePose {
        x: 1.0,
        y: 0.0,
        z: 0.8,
        yaw: FRAC_PI_4,
    };
    let g = rect_gap(&a.footprint_rect(&sq), &c.footprint_rect(&sq));
    assert!((g - (1.0 - 0.2 - 0.2 * 2f64.sqrt())).abs() < 1e-12, "{g}");
    assert!((g - rect_gap(&c.footprint_rect(&sq), &a.footprint_rect(&sq))).abs() < 1e-15);
    // Diagonal corner-to-corner gap.
    let r1 = OrientedRect {
        centre: Vector2::zeros(),
        half: Vector2::new(0.5, 0.5),
        yaw: 0.0,
    };
    let r2 = OrientedRect {
        centre: Vector2::new(2.0, 2.0),
        half: Vector2::new(0.5, 0.5),
        yaw: 0.0,
    };
    assert!((rect_gap(&r1, &r2) - 2f64.sqrt()).abs() < 1e-12);
    let room = Rect2 {
        min: Vector2::new(-1.0, -1.0),
        max: Vector2::new(1.0, 1.0),
    };
    assert!(
        (room.distance(&Vector2::new(2.0, 2.0)) - 2f64.sqrt()).abs() < 1e-12
            && room.distance(&Vector2::zeros()) == 0.0
    );
}

#[test]
fn grid_cells_are_admissible() {
    let p = chole();
    let region = BaseRegion::from_procedure(&p, 0.8, FP, [0.79, 0.79]).unwrap();
    let yaws: Vec<f64> = (0..8).map(|k| k as f64 * FRAC_PI_4).collect();
    let cells = region.grid(0.1, &yaws).unwrap();
    assert!(!cells.is_empty());
    for c in &cells {
        assert!(region.contains_xy(c.x, c.y));
        assert!(!c.yaws.is_empty());
        for (k, &yaw) in yaws.iter().enumerate() {
            assert_eq!(c.yaws.contains(&k), region.admits_planar(c.x, c.y, yaw));
        }
        assert!(region.obstacle.distance(&Vector2::new(c.x, c.y)) >= p.room.table_clearance);
    }
    // Point-only grid keeps more cells; a wider clearance keeps fewer.
    let xy = region.grid(0.1, &[]).unwrap();
    assert!(xy.len() > cells.len());
    let wide = BaseRegion {
        table_clearance: 0.5,
        ..region.clone()
    };
    assert!(wide.grid(0.1, &yaws).unwrap().len() < cells.len());
    assert!(region.grid(0.0, &yaws).is_err() && region.grid(f64::NAN, &yaws).is_err());
    // Bad region parameters.
    assert!(BaseRegion::from_procedure(
        &p,
        0.8,
        Footprint {
            length: 0.0,
            width: 0.5,
            x_offset: 0.0,
        },
        [0.79, 0.79]
    )
    .is_err());
    assert!(BaseRegion::from_procedure(&p, 0.8, FP, [0.8, 0.7]).is_err());
    assert!(BaseRegion::from_procedure(&p, 3.0, FP, [0.79, 0.79]).is_err());
}

/// An offset footprint (body ahead of the pelvis) moves with the base's yaw: facing +y, its centre is
/// `x_offset` ahead in world y; the corners follow.
#[test]
fn footprint_offset_turns_with_the_base() {
    let fp = Footprint {
        length: 0.2,
        width: 0.4,
        x_offset: 0.05,
    };
    let b = BasePose {
        x: 1.0,
        y: -2.0,
        z: 0.8,
        yaw: std::f64::consts::FRAC_PI_2,
    };
    let r = b.footprint_rect(&fp);
    assert!((r.centre.x - 1.0).abs() < 1e-12 && (r.centre.y + 1.95).abs() < 1e-12);
    let ys: Vec<f64> = r.corners().iter().map(|c| c.y).collect();
    let (lo, hi) = ys
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
    assert!(
        (lo + 2.05).abs() < 1e-12 && (hi + 1.85).abs() < 1e-12,
        "{lo} {hi}"
    );
}

/// S_B's heading constraint (room.heading_tolerance_deg, default 90°): beside the table a robot may
/// face the ports or stand sideways, never turn its back; 180° lifts it; a bad value is refused.
#[test]
fn bases_never_turn_their_back_to_the_patient() {
    let p = Procedure::load_named("cholecystectomy").unwrap();
    assert_eq!(p.room.heading_tolerance_deg, 90.0);
    let region = BaseRegion::from_procedure(&p, 0.8, FP, [0.79, 0.79]).unwrap();
    let f = region.facing.expect("a facing constraint");
    assert!((f.max_off - FRAC_PI_2).abs() < 1e-12);
    // Straight across the table from the ports' centroid.
    let (x, y) = (f.point.x, -0.8);
    assert!(region.admits_planar(x, y, FRAC_PI_2)); // facing the ports
    assert!(region.admits_planar(x, y, FRAC_PI_2 + FRAC_PI_4));
    assert!(region.admits_planar(x, y, 0.0)); // sideways: exactly 90°
    assert!(!region.admits_planar(x, y, -FRAC_PI_2)); // back to the patient
    assert!(!region.admits_planar(x, y, -FRAC_PI_4));
    let free = region.with_facing(f.point, std::f64::consts::PI);
    assert!(free.facing.is_none() && free.admits_planar(x, y, -FRAC_PI_2));
    // Bad values in the procedure file.
    let text = std::fs::read_to_string(&p.source).unwrap();
    for bad in ["0", "181", ".nan"] {
        let t = text.replace(
            "robot_spacing: 0.10",
            &format!("robot_spacing: 0.10\n  heading_tolerance_deg: {bad}"),
        );
        assert_ne!(t, text);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.yaml");
        std::fs::write(&path, t).unwrap();
        let e = Procedure::load_named(path.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("heading_tolerance_deg"), "{e}");
    }
}
