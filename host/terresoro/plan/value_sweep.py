"""The inner loop of steering's value iteration (plan/steer_value.py), compiled by numba.

A sweep visits the cells it is given of the padded (y, x, heading) grid, flattened, in that
order, and sets each state's value to the Bellman backup c + T_g + sum_i w_i V[s + off_i] over
its transition kernel (c: the cost of being in a state of those cells; the escape value's
touching states cost a touch, V's none): the least over the gaits (``improve``, recording the gait in ``policy``), or that of
the gait in ``policy`` (an evaluation sweep of modified policy iteration). Updates are
in place (Gauss-Seidel), so a sweep carries values along its order. Plain numpy would need a
shifted copy of the grid per kernel entry: 0.43 s a sweep against 0.03-0.1 s here, and
Gauss-Seidel is not expressible in it at all (docs/closed-loop.md, "Steering by value").
``sweep_ahead`` is the same for W, the value of choosing each gait a cycle ahead
(SteeringValue's ``ahead``), whose states carry the gait running there. ``within_cycle_touch``
gives the chance of a touch inside each state's cycle of each gait, which ``sweep`` prices.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _backup(values, s, k, g, period_s, offsets, weights, counts, within, touch_cost_s):
    """period + p touch + (1 - p) sum_i w_i V[s + off_i] of gait g from state s (heading bin
    k), p the chance of a touch within the cycle (``within``; none when it is empty)."""
    if within.shape[0] <= 1:
        # summed from the period on, as before ``within`` was: the same values to the bit
        acc = period_s[g]
        for i in range(counts[g, k]):
            acc += weights[g, k, i] * values[s + offsets[g, k, i]]
        return acc
    p = within[s * period_s.shape[0] + g]
    acc = 0.0
    for i in range(counts[g, k]):
        acc += weights[g, k, i] * values[s + offsets[g, k, i]]
    return period_s[g] + p * touch_cost_s + (1.0 - p) * acc


@numba.njit(cache=True, nogil=True)
def sweep(values, cells, headings, period_s, cost_s, offsets, weights, counts, policy, improve,
          within, touch_cost_s):
    """One Gauss-Seidel sweep over ``cells`` (flat (y, x) indices, in order); returns the
    largest change of a value (s). ``within``: per (state, gait) the chance that the body
    touches inside the cycle, before its end, priced at ``touch_cost_s`` (an array of one
    element: none)."""
    delta = 0.0
    gaits = period_s.shape[0]
    for j in range(cells.shape[0]):
        base = cells[j] * headings
        for jk in range(headings):
            # headings downwards: the gaits turn the robot both ways, but counter-clockwise
            # more (every exp2 gait), so the state a backup reads has mostly been updated
            k = headings - 1 - jk
            s = base + k
            if improve:
                best = 1e300
                arg = 0
                for g in range(gaits):
                    acc = _backup(values, s, k, g, period_s, offsets, weights, counts, within,
                                  touch_cost_s)
                    if acc < best:
                        best = acc
                        arg = g
                policy[s] = arg
            else:
                best = _backup(values, s, k, policy[s], period_s, offsets, weights, counts,
                               within, touch_cost_s)
            best += cost_s
            d = abs(best - values[s])
            if d > delta:
                delta = d
            values[s] = best
    return delta


@numba.njit(cache=True, nogil=True)
def sweep_ahead(values, cells, headings, period_s, offsets, weights, counts, policy, improve):
    """One Gauss-Seidel sweep of the chosen-ahead value W over ``cells``: ``values`` is the
    flat padded (y, x, heading, gait a) grid, W(s, a) the time to go from s with gait a's
    cycle begun there and the next gait b chosen from s, before that cycle ends:
    W(s, a) = T_a + min_b sum_i w_i W(s + off_i, b) over a's kernel (``improve``, recording b
    in ``policy``), or with the b in ``policy``. Returns the largest change (s)."""
    delta = 0.0
    gaits = period_s.shape[0]
    acc = np.zeros(gaits)
    for j in range(cells.shape[0]):
        base = cells[j] * headings
        for jk in range(headings):
            k = headings - 1 - jk          # as in sweep: counter-clockwise turns read updated states
            s = base + k
            for a in range(gaits):
                if improve:
                    acc[:] = 0.0
                    for i in range(counts[a, k]):
                        t = (s + offsets[a, k, i]) * gaits
                        w = weights[a, k, i]
                        for b in range(gaits):
                            acc[b] += w * values[t + b]
                    arg = 0
                    for b in range(1, gaits):
                        if acc[b] < acc[arg]:
                            arg = b
                    policy[s * gaits + a] = arg
                    best = acc[arg]
                else:
                    b = policy[s * gaits + a]
                    best = 0.0
                    for i in range(counts[a, k]):
                        best += weights[a, k, i] * values[(s + offsets[a, k, i]) * gaits + b]
                best += period_s[a]
                d = abs(best - values[s * gaits + a])
                if d > delta:
                    delta = d
                values[s * gaits + a] = best
    return delta


@numba.njit(cache=True, nogil=True)
def ahead_from_values(ahead, values, cells, headings, period_s, offsets, weights, counts):
    """W's cold start from V (flat padded grids): W(s, a) = T_a + sum_i w_i V(s + off_i), a's
    cycle then choices as V makes them, without the delay."""
    gaits = period_s.shape[0]
    for j in range(cells.shape[0]):
        base = cells[j] * headings
        for k in range(headings):
            s = base + k
            for a in range(gaits):
                acc = period_s[a]
                for i in range(counts[a, k]):
                    acc += weights[a, k, i] * values[s + offsets[a, k, i]]
                ahead[s * gaits + a] = acc


@numba.njit(cache=True, nogil=True)
def within_cycle_touch(touch, cells, headings, offsets, draws, out):
    """Per state of ``cells`` (flat (y, x) indices of the padded grid) and gait g, the share of
    ``draws`` draws of g's cycle whose hub is on a touching cell (``touch``, the flat padded
    (y, x) mask) at the end of any transition before the last: ``offsets`` (gaits, headings,
    draws * m) flat (y, x) offsets of those ends, m per draw. ``out`` (states * gaits)."""
    gaits = offsets.shape[0]
    m = offsets.shape[2] // draws
    n = touch.shape[0]
    for j in range(cells.shape[0]):
        c = cells[j]
        for k in range(headings):
            s = c * headings + k
            for g in range(gaits):
                hits = 0
                for d in range(draws):
                    for i in range(m):
                        q = c + offsets[g, k, d * m + i]
                        if q < 0 or q >= n or touch[q]:
                            hits += 1
                            break
                out[s * gaits + g] = hits / draws
