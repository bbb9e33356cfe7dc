"""Credit assignment: G, P, D, D(PO), D++ from any environment's system objective."""

from spacemarl.credit.structures import (
    REWARD_STRUCTURES,
    SHORT_NAMES,
    check_structure,
    counterfactuals,
    credit_from_values,
    dpp_select,
    episodic_credit,
    per_step_from_running,
)

__all__ = [
    "REWARD_STRUCTURES",
    "SHORT_NAMES",
    "check_structure",
    "counterfactuals",
    "credit_from_values",
    "dpp_select",
    "episodic_credit",
    "per_step_from_running",
]
