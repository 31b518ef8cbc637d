"""terresoro.gaits: gait learning and synthesis, offline (paper Sec. II-B, III-B).

    euler.py         Eulerian circuits of the 16-state graph; pose track -> primitives table
    synthesis.py     eq. (2)-(3) as a binary integer program (HiGHS), lazy subtour cuts, limb shifts
    library.py       synthesized cycles -> gait library; comparison with the reference gaits
    characterize.py  run each gait N cycles through a runner -> measured mean and covariance
    tracked.py       a runner over a camera-tracked rig (robot or simulator)
    progress.py      the text progress bar of every run

The primitives table and the per-edge model live one floor down, in terresoro.primitives.
See docs/gait-synthesis.md.
"""
