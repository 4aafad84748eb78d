"""Keys and columns that issues promise users (a contract: add freely, rename none).

Written out literally here, not imported from the code, so a rename in the code fails the tests.
"""

PLAN_JSON_KEYS = (
    "alpha", "risk_measure", "formulation", "status", "objective_usd_per_day", "mip_gap",
    "solve_seconds", "in_sample_failure", "out_of_sample_failure", "out_of_sample_ci_high",
    "meets_target", "blocks", "terminals", "provenance",
    # issue 11: winters
    "winter_cv", "winter_cv_failure_max", "winter_cv_meets_target", "robust",
    "per_winter_in_sample",
)  # fmt: skip
PLAN_BLOCK_KEYS = ("block_id", "opportunity_charging", "heater", "buffer")
FRONTIER_COLUMNS = (
    "alpha", "cost_usd_per_day", "in_sample_failure", "out_of_sample_failure",
    "out_of_sample_ci_high", "meets_target", "status",
    # issue 11: winters (empty without the leave-one-winter-out check)
    "winter_cv_failure_max", "winter_cv_meets_target",
)  # fmt: skip
WINTER_CV_ENTRY_KEYS = ("winter", "days", "failure", "ci_high", "meets_target")
"""Keys of each entry of plan.json ``winter_cv`` (one per held-out winter)."""
