"""Whether a hand can take the paper's grasp at all: checked when a hand is imported."""

from __future__ import annotations

import numpy as np

from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import HandModel
from service.core.hand.roles import THUMB, finger_name
from service.core.search.optimal import optimal_configurations

# A flat object (5 mm high) across the widths a dexterous hand spans: if the thumb cannot
# oppose the middle finger at any of these, no table of the hand would hold a single size.
PROBE_HEIGHT = 0.005
PROBE_WIDTHS = np.arange(0.01, 0.161, 0.01)


def check_graspable(model: HandModel) -> float:
    """The widest probe width the hand grasps; ``ValueError`` naming the hand if none."""
    arrays = arrays_for_model(model)  # raises ValueError where the kinematics do not fit
    widths = PROBE_WIDTHS
    found = optimal_configurations(arrays, np.full(widths.size, PROBE_HEIGHT), widths)
    valid = found.configurations.valid
    if not valid.any():
        raise ValueError(
            f"hand {model.name!r}: the {finger_name(THUMB)} cannot oppose the "
            f"{finger_name(arrays.opposed)} at any width from "
            f"{widths[0]:.3f} m to {widths[-1]:.3f} m (object {PROBE_HEIGHT} m high): no "
            "configuration with every joint within its range reaches both faces"
        )
    return float(widths[valid].max())
