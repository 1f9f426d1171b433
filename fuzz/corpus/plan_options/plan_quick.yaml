# Coarse placement search (the values of `trocar place --quick`), for the placement node's
# plan.options_file parameter in tests and demos. Fields: trocar::placement::method::PlanOptions.
optimization_samples: 120
grid: { step: 0.08, yaw_step_deg: 15.0, height_step: 0.08 }
exact: { shortlist: 10, fine_starts: 3, refine_starts: 2, table_heights: 2, min_step: 0.01, min_yaw_step_deg: 1.0 }
