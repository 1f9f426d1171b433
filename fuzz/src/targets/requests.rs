//! Every request and goal the nodes accept, as arbitrary messages ([`crate::arb`]) handed to the
//! functions that turn them into core calls, and as CDR bytes off the wire ([`wire`]).

use crate::arb;
use crate::targets::{fixtures, Outcome};
use byteorder::LittleEndian;
use serde::de::DeserializeOwned;
use trocar_msgs::action::PlanPlacementGoal;
use trocar_msgs::msg::PortTargets;
use trocar_msgs::srv::{PlanToolBaseRequest, QueryReachabilityRequest};
use trocar_placement_node::goal;
use trocar_placement_node::stop::Stop;

fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    arb::from_bytes(data).map_err(|e| format!("arbitrary message: {e}"))
}

/// `capmap_server`'s `~/query_reachability`.
pub fn query_reachability(data: &[u8]) -> Outcome {
    on_query(decode(data)?)
}

fn on_query(req: QueryReachabilityRequest) -> Outcome {
    let states = fixtures::served();
    let r = trocar_capmap_server::answer(states, &req, fixtures::MAX_POSES);
    if !r.success {
        return Err(r.message);
    }
    let n = req.poses.poses.len();
    assert!(
        (r.reachable.len(), r.score.len(), r.count.len()) == (n, n, n),
        "an answer has one entry per pose"
    );
    Ok(())
}

/// `port_planner`'s `~/plan_tool_base`.
pub fn plan_tool_base(data: &[u8]) -> Outcome {
    on_plan_tool_base(decode(data)?)
}

fn on_plan_tool_base(req: PlanToolBaseRequest) -> Outcome {
    fixtures::plan_tool_base(&req.targets, req.roll_samples)
}

/// `port_planner`'s `~/port_targets` topic (a refusal is published as every target invalid).
pub fn port_targets(data: &[u8]) -> Outcome {
    on_port_targets(decode(data)?)
}

fn on_port_targets(t: PortTargets) -> Outcome {
    match fixtures::plan_tool_base(&t, 0) {
        Ok(()) => Ok(()),
        Err(why) => {
            let out = trocar_port_planner::refused(&t, &why);
            std::hint::black_box(out);
            Err(why)
        }
    }
}

/// `placement`'s `~/plan_placement` goal: checked, its procedure loaded and its targets sampled (the
/// planning itself is not run).
pub fn plan_placement(data: &[u8]) -> Outcome {
    on_goal(decode(data)?)
}

fn on_goal(g: PlanPlacementGoal) -> Outcome {
    let cfg = fixtures::placement_config();
    let stop = |s: Stop| match s {
        Stop::Ended { message, .. } => message,
        Stop::Canceled(_) => "canceled".into(),
    };
    let checked = goal::check(&g, cfg).map_err(stop)?;
    let (opt, eval) = goal::targets(&g, &checked, fixtures::OPTIMIZATION_SAMPLES).map_err(stop)?;
    std::hint::black_box((opt, eval));
    Ok(())
}

/// CDR off the wire: the first byte picks the message (query, plan_tool_base request, port
/// targets, placement goal), the rest is its little-endian CDR encoding.
pub fn wire(data: &[u8]) -> Outcome {
    let Some((&kind, body)) = data.split_first() else {
        return Err("empty input".into());
    };
    fn cdr<T: DeserializeOwned>(b: &[u8]) -> Result<T, String> {
        cdr_encoding::from_bytes::<T, LittleEndian>(b)
            .map(|(v, _)| v)
            .map_err(|e| format!("undecodable CDR: {e}"))
    }
    match kind % 4 {
        0 => on_query(cdr(body)?),
        1 => on_plan_tool_base(cdr(body)?),
        2 => on_port_targets(cdr(body)?),
        _ => on_goal(cdr(body)?),
    }
}
