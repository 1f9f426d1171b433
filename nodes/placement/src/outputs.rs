//! A plan as messages: per humanoid a `HumanoidPlacement`, the table pose, and the transforms of
//! `/tf_static`:
//!
//! ```text
//! world ─┬─ table ─── port_<id>                       (each port's RCM)
//!        └─ <h>/pelvis ─── <h>/<side>_ee ─── <h>/<side>_tool_base
//! ```
//!
//! Per humanoid also its URDF and planned joint states ([`description`](crate::description)), and
//! the scene markers ([`scene`](crate::scene)).
//!
//! `<h>/<side>_ee` is the arm's end effector at a representative IK solution for its port
//! ([`trocar::placement::exact::port_solution`]), or at the nominal configuration when the arm holds
//! no port or no target of it is solved (`PortReach.ik_solution` says which).

use crate::description::{joint_states, robot_description};
use crate::goal::humanoid_name;
use crate::scene::{scene, Shaft};
use nalgebra::{Isometry3, Point3, Vector3};
use trocar::kinematics::{fk, ArmScratch};
use trocar::placement::evaluate::PortReach as Reach;
use trocar::placement::exact::port_solution;
use trocar::placement::method::{HumanoidPlacement as Planned, Placement};
use trocar::placement::targets::TaskTargets;
use trocar::placement::RobotModel;
use trocar::robot::Side;
use trocar::task::procedure::Procedure;
use trocar_msgs::{
    builtin_interfaces::Time,
    geometry_msgs::{PoseStamped, TransformStamped},
    msg::{HumanoidPlacement, PortReach},
    sensor_msgs::JointState,
    std_msgs::{Header, StringMsg},
    tf2_msgs::TFMessage,
    visualization_msgs::MarkerArray,
};
use trocar_node::convert::{point_from_vector, pose_from_iso, transform_from_iso};

/// What a plan publishes.
pub struct Outputs {
    pub placements: Vec<HumanoidPlacement>,
    /// `world_from_table` at the planned height.
    pub table: PoseStamped,
    pub tf: TFMessage,
    /// Per humanoid, in the order of `placements`.
    pub views: Vec<RobotView>,
    pub scene: MarkerArray,
}

/// A humanoid for robot_state_publisher and RViz.
pub struct RobotView {
    /// `<h>/robot_description`: the prefixed URDF.
    pub description: StringMsg,
    /// `<h>/joint_states`: the posture of `HumanoidPlacement.left_joints` / `right_joints`.
    pub joint_states: JointState,
}

/// What the messages are built from.
pub struct Plan<'a> {
    pub placement: &'a Placement,
    pub robots: &'a [&'a RobotModel],
    pub procedure: &'a Procedure,
    /// The evaluation targets (RCMs at `h0`; the targets of the representative solutions).
    pub eval: &'a TaskTargets,
    /// IK-verified reach per port (only the ports verified so far when canceled).
    pub reach: &'a [Reach],
    /// Solve a representative IK solution per arm (false: the nominal configuration; a canceled
    /// goal answers at once).
    pub solve: bool,
}

fn transform(stamp: Time, parent: &str, child: String, t: &Isometry3<f64>) -> TransformStamped {
    TransformStamped {
        header: Header::new(stamp, parent),
        child_frame_id: child,
        transform: transform_from_iso(t),
    }
}

impl Plan<'_> {
    /// ᵂp of port `id`'s RCM at the planned table height.
    fn rcm(&self, id: usize) -> Option<Vector3<f64>> {
        let shift = self.placement.table_height - self.eval.h0;
        self.eval
            .port(id)
            .map(|p| p.rcm + Vector3::new(0.0, 0.0, shift))
    }

    /// The arm of `side` at its representative configuration: (q, solved).
    fn arm_configuration(&self, hp: &Planned, model: &RobotModel, side: Side) -> (Vec<f64>, bool) {
        let nominal = model.robot.arm(side).nominal.clone();
        let Some(&(id, _)) = hp.ports.iter().find(|(_, s)| *s == side) else {
            return (nominal, false);
        };
        let Some(port) = self.eval.port(id).filter(|_| self.solve) else {
            return (nominal, false);
        };
        let shift = self.placement.table_height - self.eval.h0;
        let t0_from_ee = hp.mounts[side.index()].t0_from_ee();
        let wb = hp.base.world_from_base();
        match port_solution(model.arm(side), port, &wb, &t0_from_ee, shift) {
            Some(q) => (q, true),
            None => (nominal, false),
        }
    }

    fn humanoid(
        &self,
        hp: &Planned,
        model: &RobotModel,
        stamp: Time,
        tf: &mut TFMessage,
    ) -> HumanoidPlacement {
        let name = humanoid_name(&hp.robot, hp.humanoid);
        let world_from_base = hp.base.world_from_base();
        let base_frame = format!("{name}/{}", model.robot.config.base_frame);
        tf.transforms.push(transform(
            stamp,
            "world",
            base_frame.clone(),
            &world_from_base,
        ));
        let mut ee = Vec::new();
        let mut mounts = Vec::new();
        let mut joints = Vec::new();
        let mut solved = [false; 2];
        for side in Side::BOTH {
            let chain = model.robot.arm(side);
            let (q, ok) = self.arm_configuration(hp, model, side);
            solved[side.index()] = ok;
            let base_from_ee: Isometry3<f64> = fk(chain, &mut ArmScratch::new(chain), &q);
            let ee_frame = format!("{name}/{side}_ee");
            let e = transform(stamp, &base_frame, ee_frame.clone(), &base_from_ee);
            let m = transform(
                stamp,
                &ee_frame,
                format!("{name}/{side}_tool_base"),
                &hp.mounts[side.index()].ee_from_t0(),
            );
            tf.transforms.push(e.clone());
            tf.transforms.push(m.clone());
            ee.push(e);
            mounts.push(m);
            joints.push(q);
        }
        let mut held = hp.ports.clone();
        held.sort_by_key(|p| p.0);
        let ports = held
            .iter()
            .map(|&(id, side)| {
                let r = self.reach.iter().find(|r| r.port == id);
                PortReach {
                    port: id as u32,
                    arm: side.name().into(),
                    rcm: point_from_vector(&self.rcm(id).unwrap_or_default()),
                    n_targets: r.map_or(0, |r| r.samples as u32),
                    predicted_reach: r.map_or(0.0, |r| r.predicted),
                    verified_reach: r.map_or(0.0, |r| r.rate),
                    ik_solution: solved[side.index()],
                }
            })
            .collect();
        let [right_joints, left_joints] =
            [joints.pop(), joints.pop()].map(Option::unwrap_or_default);
        let [right_ee, left_ee] = [ee.pop(), ee.pop()].map(Option::unwrap_or_default);
        let [right_mount, left_mount] = [mounts.pop(), mounts.pop()].map(Option::unwrap_or_default);
        HumanoidPlacement {
            name,
            robot: hp.robot.clone(),
            base: PoseStamped {
                header: Header::new(stamp, "world"),
                pose: pose_from_iso(&world_from_base),
            },
            left_ee,
            right_ee,
            left_mount,
            right_mount,
            left_joints,
            right_joints,
            table_height: self.placement.table_height,
            ports,
        }
    }

    /// The URDF and joint states of a placed humanoid, and the shafts of its arms at IK solutions.
    fn view(
        &self,
        msg: &HumanoidPlacement,
        model: &RobotModel,
        stamp: Time,
    ) -> (RobotView, Vec<Shaft>) {
        let robot = &model.robot;
        let arms = [msg.left_joints.as_slice(), msg.right_joints.as_slice()];
        let view = RobotView {
            description: StringMsg {
                data: robot_description(robot, &msg.name),
            },
            joint_states: joint_states(robot, &msg.name, arms, stamp),
        };
        let shafts = msg
            .ports
            .iter()
            .filter(|p| p.ik_solution)
            .filter_map(|p| {
                let tool = self.eval.port(p.port as usize)?.tool.as_str();
                Some(Shaft {
                    tool_base_frame: format!("{}/{}_tool_base", msg.name, p.arm),
                    length: self.procedure.tools.get(tool)?.shaft_length,
                })
            })
            .collect();
        (view, shafts)
    }

    /// The messages of the plan (see the module docs).
    pub fn outputs(&self) -> Result<Outputs, String> {
        let stamp = Time::now();
        let mut tf = TFMessage::default();
        let h = self.placement.table_height;
        let world_from_table = self
            .procedure
            .world_from_table(h)
            .map_err(|e| format!("table at {h} m: {e}"))?;
        tf.transforms
            .push(transform(stamp, "world", "table".into(), &world_from_table));
        let table_from_world = world_from_table.inverse();
        let mut ids: Vec<usize> = self.eval.ports.iter().map(|p| p.port).collect();
        ids.sort_unstable();
        for &id in &ids {
            let Some(rcm) = self.rcm(id) else { continue };
            let p = table_from_world * Point3::from(rcm);
            let t = Isometry3::translation(p.x, p.y, p.z);
            tf.transforms
                .push(transform(stamp, "table", format!("port_{id}"), &t));
        }
        let placements: Vec<HumanoidPlacement> = self
            .placement
            .humanoids
            .iter()
            .map(|hp| self.humanoid(hp, self.robots[hp.humanoid], stamp, &mut tf))
            .collect();
        let (views, shafts): (Vec<RobotView>, Vec<Vec<Shaft>>) = placements
            .iter()
            .zip(&self.placement.humanoids)
            .map(|(msg, hp)| self.view(msg, self.robots[hp.humanoid], stamp))
            .unzip();
        let shafts: Vec<Shaft> = shafts.into_iter().flatten().collect();
        Ok(Outputs {
            scene: scene(self.procedure, &ids, &shafts, stamp),
            views,
            placements,
            table: PoseStamped {
                header: Header::new(stamp, "world"),
                pose: pose_from_iso(&world_from_table),
            },
            tf,
        })
    }
}
