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
(SteeringValue's ``ahead``), whose states carry the gait running there.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def sweep(values, cells, headings, period_s, cost_s, offsets, weights, counts, policy, improve):
    """One Gauss-Seidel sweep over ``cells`` (flat (y, x) indices, in order); returns the
    largest change of a value (s)."""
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
                    acc = period_s[g]
                    for i in range(counts[g, k]):
                        acc += weights[g, k, i] * values[s + offsets[g, k, i]]
                    if acc < best:
                        best = acc
                        arg = g
                policy[s] = arg
            else:
                g = policy[s]
                best = period_s[g]
                for i in range(counts[g, k]):
                    best += weights[g, k, i] * values[s + offsets[g, k, i]]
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
