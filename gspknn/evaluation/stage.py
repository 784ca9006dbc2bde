"""Which designs each experiment of section V uses, derived from the sampling config."""

from __future__ import annotations

from typing import Any

from gspknn.sampling.designs import METHOD_PREFIX, VALIDATION_PREFIX


def design_roles(sampling: dict[str, Any]) -> dict[str, Any]:
    """Designs per experiment: Fig. 6 over every GS size; Tables II-V on the largest designs.

    ``table4`` holds the largest design of each sampling method (random, LHS, GS: equal size),
    ``holdout`` the largest validation set (Table IV's shared held-out terrains) and
    ``validation`` every validation set (Table V).
    """
    n = max(sampling["sizes"])
    gs = METHOD_PREFIX["gaussian"]
    if "gaussian" not in sampling["methods"]:
        raise ValueError("evaluation needs the gaussian method in sampling.methods")
    order = [m for m in ("random", "lhs", "gaussian") if m in sampling["methods"]]
    return {
        "fig6": [f"{gs}_{k}" for k in sorted(sampling["sizes"])],
        "main": f"{gs}_{n}",
        "table4": [f"{METHOD_PREFIX[m]}_{n}" for m in order],
        "holdout": f"{VALIDATION_PREFIX}_{max(sampling['validation_sizes'])}",
        "validation": [f"{VALIDATION_PREFIX}_{k}" for k in sorted(sampling["validation_sizes"])],
    }
