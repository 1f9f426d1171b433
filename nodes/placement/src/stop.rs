//! Why a goal ended without a plan, with the result `code` it reports.

use trocar::placement::PlacementError;
use trocar_msgs::action::PlanPlacementResult as R;

/// A goal's early end: each carries the result code of `PlanPlacement.action`.
pub enum Stop {
    /// The client canceled; the partial best when there is one.
    Canceled(Option<Box<crate::outputs::Outputs>>),
    /// Refused or failed: `code` (BAD_GOAL, INFEASIBLE, INTERNAL_ERROR) and the reason.
    Ended { code: u8, message: String },
}

impl Stop {
    /// The goal is malformed; `message` starts with the field at fault.
    pub fn bad(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::BAD_GOAL,
            message: message.into(),
        }
    }

    pub fn infeasible(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::INFEASIBLE,
            message: message.into(),
        }
    }

    pub fn internal(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::INTERNAL_ERROR,
            message: message.into(),
        }
    }

    /// A planner error: what the node holds (robot models, capability maps, its placement options)
    /// is an internal error; what the goal asked for (its procedure and robots) is a bad goal.
    pub fn of_plan(e: PlacementError) -> Stop {
        match e {
            PlacementError::Robot(_)
            | PlacementError::Capmap(_)
            | PlacementError::MapMismatch { .. }
            | PlacementError::Options { .. } => Stop::internal(e.to_string()),
            _ => Stop::bad(e.to_string()),
        }
    }
}

/// A result without placements.
pub fn result(code: u8, message: impl Into<String>) -> R {
    R {
        code,
        success: code == R::SUCCESS,
        message: message.into(),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn code(s: Stop) -> u8 {
        match s {
            Stop::Ended { code, .. } => code,
            _ => panic!("not an ended run"),
        }
    }

    #[test]
    fn planner_errors_are_internal_or_bad_goals_by_whose_they_are() {
        let options = PlacementError::Options {
            field: "exact.min_step".into(),
            message: "NaN".into(),
        };
        assert_eq!(code(Stop::of_plan(options)), R::INTERNAL_ERROR);
        let mismatch = PlacementError::MapMismatch {
            robot: "g1".into(),
            reason: "arm".into(),
        };
        assert_eq!(code(Stop::of_plan(mismatch)), R::INTERNAL_ERROR);
        let ports = PlacementError::TooManyPorts {
            procedure: "p".into(),
            ports: 5,
            robots: 2,
            arms: 4,
        };
        assert_eq!(code(Stop::of_plan(ports)), R::BAD_GOAL);
    }
}
