"""Experiment sweeps: a grid of closed-loop simulator runs (worlds x settings x seeds) on Ray.

On top of terresoro.loop (one run = one session.run); Ray is imported only in pool.py.
See docs/sweep.md.
"""
