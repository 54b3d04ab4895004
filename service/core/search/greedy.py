"""Compiled steps (i) and (viii): the initial P_T-C and the greedy search over its neighbourhood."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.hand.arrays import C_STEP_I, F_TIP_RADIUS, G_OPPOSED, FloatArray, HandArrays
from service.core.hand.roles import THUMB
from service.core.kinematics.tree import pose_scratch
from service.core.solve.ik import is_valid
from service.core.solve.layout import HALLOW, INLIM, Q0, STATUS
from service.core.solve.steps import solve_one

# Probe lattice around step (i)'s point before climbing: offsets of ±2 cells of PROBE_CELL in
# x, y and z. Q is a product of 25 factors with exponential tails, so greedy ascent from one
# point often ends on a poor local maximum; 2 cm cells span the Allegro's reach in 5 cells.
PROBE_CELL = 0.02
PROBE_HALF = 2


@njit(cache=True, nogil=True)
def _score(height: float, q: float, row: FloatArray) -> float:
    """What the search maximises: Q, with every valid configuration ranked above every
    invalid one (Q ≤ 1, so valid ones score 1 + Q). Q's exponential tails past the ranges let
    an out-of-range configuration outscore a valid one nearby; the search must not take it."""
    valid = is_valid(row[STATUS], row[INLIM], row[HALLOW], height)
    return q + 1.0 if valid and q > 0.0 else q


@njit(cache=True, nogil=True)
def _evaluate(
    height: float,
    width: float,
    tc: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    row: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> float:
    """Solve the configuration for ``tc`` into ``row`` and return its search score."""
    q = solve_one(height, width, tc, hand, decay, row, rot, pos)
    return _score(height, q, row)


@njit(cache=True, nogil=True)
def initial_reference(hand: HandArrays, width: float, out: FloatArray) -> None:
    """Step (i): P_T-C where two circles orthogonal to the grasp plane meet.

    Circles in O's x-z plane centred on the fingertip centres P_M-S and P_T-S, with radii
    interpolated between the hand's extreme distances in proportion to D_TS-MS / D_TS-MS max.
    When they do not meet, the point between them on the grasp plane is used.
    """
    cm = 0.5 * width + hand.fingers[hand.grasp[G_OPPOSED], F_TIP_RADIUS]  # P_M-S at x = +cm
    ct = 0.5 * width + hand.fingers[THUMB, F_TIP_RADIUS]  # P_T-S at x = -ct
    d_ms_min, d_ms_max, d_ts_min, d_ts_max, d_tm_max = hand.constants[C_STEP_I : C_STEP_I + 5]
    ratio = (cm + ct) / d_tm_max
    r1 = d_ms_min + (d_ms_max - d_ms_min) * ratio
    r2 = d_ts_min + (d_ts_max - d_ts_min) * ratio
    x = (r2 * r2 - r1 * r1 + cm * cm - ct * ct) / (2.0 * (cm + ct))
    z2 = r1 * r1 - (x - cm) ** 2
    out[0] = x
    out[1] = 0.0
    out[2] = math.sqrt(z2) if z2 > 0.0 else 0.0


@njit(cache=True, nogil=True)
def search_one(
    height: float,
    width: float,
    start: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    first_step: float,
    last_step: float,
    max_evals: int,
    probe: bool,
    out: FloatArray,
    scratch: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> tuple[int, float]:
    """Step (viii): greedy ascent of Q over P_T-C from ``start`` (3,).

    With ``probe`` it first solves a lattice of points around the start and climbs from the
    best of them. Each iteration solves the six neighbours at ±step along x, y and z and
    moves to the best one if it improves Q; otherwise the step is halved, down to
    ``last_step``. It ends where no neighbour at the final step is better. ``out`` (Q0 + joints,)
    receives the best configuration.
    Returns (evaluations, final step).
    """
    best = np.empty(3)
    best[:] = start
    q_best = _evaluate(height, width, best, hand, decay, out, rot, pos)
    evals = 1
    if probe:  # a lattice around the start: the Q landscape has many local maxima
        origin = best.copy()
        trial = np.empty(3)
        for i in range(-PROBE_HALF, PROBE_HALF + 1):
            for j in range(-PROBE_HALF, PROBE_HALF + 1):
                for k in range(-PROBE_HALF, PROBE_HALF + 1):
                    trial[0] = origin[0] + i * PROBE_CELL
                    trial[1] = origin[1] + j * PROBE_CELL
                    trial[2] = origin[2] + k * PROBE_CELL
                    q = _evaluate(height, width, trial, hand, decay, scratch, rot, pos)
                    evals += 1
                    if q > q_best:
                        q_best = q
                        best[:] = trial
                        out[:] = scratch
        if q_best <= 0.0:
            return evals, first_step
    step = first_step
    trial = np.empty(3)
    cand = np.empty(3)
    cand_row = np.empty(Q0 + hand.limits.shape[0])
    while evals < max_evals:
        q_cand = q_best
        for axis in range(3):
            for sign in (-1.0, 1.0):
                trial[:] = best
                trial[axis] += sign * step
                q = _evaluate(height, width, trial, hand, decay, scratch, rot, pos)
                evals += 1
                if q > q_cand:
                    q_cand = q
                    cand[:] = trial
                    cand_row[:] = scratch
        if q_cand > q_best:
            q_best = q_cand
            best[:] = cand
            out[:] = cand_row
        elif step * 0.5 >= last_step:
            step *= 0.5
        else:
            break
    return evals, step


@njit(cache=True, nogil=True)
def search_many(
    heights: FloatArray,
    widths: FloatArray,
    starts: FloatArray,
    use_start: np.ndarray,
    hand: HandArrays,
    decay: FloatArray,
    first_step: float,
    last_step: float,
    max_evals: int,
    out: FloatArray,
    evals: np.ndarray,
    final_step: FloatArray,
) -> None:
    """Batch of :func:`search_one`; objects without ``use_start`` begin from step (i)."""
    rot, pos = pose_scratch(hand.kin)
    scratch = np.empty(Q0 + hand.limits.shape[0])
    start = np.empty(3)
    for s in range(heights.shape[0]):
        if use_start[s]:
            start[:] = starts[s]
        else:
            initial_reference(hand, widths[s], start)
        e, st = search_one(
            heights[s],
            widths[s],
            start,
            hand,
            decay,
            first_step,
            last_step,
            max_evals,
            not use_start[s],
            out[s],
            scratch,
            rot,
            pos,
        )
        evals[s] = e
        final_step[s] = st
