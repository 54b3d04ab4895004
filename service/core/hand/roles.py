"""The paper's finger roles (§2.2: T, I, M, R) and the part each plays in its grasp (§2.1).

This is the one place that names fingers. Everything else reads a finger's role from here:
its position in the per-finger arrays and rows (:data:`FINGER_ROLES` order), the finger the
thumb opposes (steps ii–iii) and those set on that finger's face after it (step vii).
"""

from __future__ import annotations

FINGER_ROLES = ("thumb", "index", "middle", "ring")  # the paper's T, I, M, R, in this order
REST_ROLE = "rest"  # an extra finger held at its rest posture (still an obstacle)
N_FINGERS = len(FINGER_ROLES)

THUMB = FINGER_ROLES.index("thumb")
# The paper's grasp: "the thumb pushing against the middle-finger and the index- and
# ring-fingers giving additional robustness with coplanar contact points".
OPPOSED = FINGER_ROLES.index("middle")  # steps (ii)–(iii): the chain through the palm
ON_FACE = (FINGER_ROLES.index("index"), FINGER_ROLES.index("ring"))  # step (vii)
PRESSING = tuple(f for f in range(N_FINGERS) if f != THUMB)  # the thumb balances their push


def finger_name(f: int) -> str:
    """Finger ``f`` in words: "the {finger_name(f)} ..." reads "the thumb", "the ring finger"."""
    role = FINGER_ROLES[f]
    return role if f == THUMB else f"{role} finger"


__all__ = [
    "FINGER_ROLES",
    "N_FINGERS",
    "ON_FACE",
    "OPPOSED",
    "PRESSING",
    "REST_ROLE",
    "THUMB",
    "finger_name",
]
