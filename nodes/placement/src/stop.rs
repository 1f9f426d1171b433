//! Why a goal ended without a plan, with the result `code` it reports.

use trocar_msgs::action::PlanPlacementResult as R;

/// A goal's early end: each carries the result code of `PlanPlacement.action`.
pub(crate) enum Stop {
    /// The client canceled; the partial best when there is one.
    Canceled(Option<Box<crate::outputs::Outputs>>),
    /// Refused or failed: `code` (BAD_GOAL, INFEASIBLE, INTERNAL_ERROR) and the reason.
    Ended { code: u8, message: String },
}

impl Stop {
    /// The goal is malformed; `message` starts with the field at fault.
    pub(crate) fn bad(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::BAD_GOAL,
            message: message.into(),
        }
    }

    pub(crate) fn infeasible(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::INFEASIBLE,
            message: message.into(),
        }
    }

    pub(crate) fn internal(message: impl Into<String>) -> Stop {
        Stop::Ended {
            code: R::INTERNAL_ERROR,
            message: message.into(),
        }
    }
}

/// A result without placements.
pub(crate) fn result(code: u8, message: impl Into<String>) -> R {
    R {
        code,
        success: code == R::SUCCESS,
        message: message.into(),
        ..Default::default()
    }
}
