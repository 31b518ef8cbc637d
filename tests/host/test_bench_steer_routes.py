"""bench/steer_routes.py refuses bad input with one line naming the option, before any solve."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("args, names", [
    (["--gaits", "no-such-library.json"], "no-such-library.json"),
    (["--blind-to-switches"], "--blind-to-switches"),
    (["--routes", "0"], "--routes"),
    (["--touch-cost-s", "0"], "--touch-cost-s"),
    (["--touch-cost-s", "nan"], "--touch-cost-s"),
    (["--as-the-loop", "--choose-late", "0"], "--choose-late"),
    (["--as-the-loop", "--choose-late", "1.5"], "--choose-late"),
    (["--as-the-loop", "--choose-late", "nan"], "--choose-late"),
    (["--choose-late", "0.5"], "--choose-late"),
    (["--as-the-loop", "--choose-late", "0.5", "--robot", "primitives"], "--robot primitives"),
    (["--robot", "exact"], "--robot"),
])
def test_bad_input_is_one_line_naming_it_and_a_non_zero_exit(args, names):
    r = subprocess.run([sys.executable, str(REPO / "bench" / "steer_routes.py"), *args],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    last = r.stderr.strip().splitlines()[-1]
    assert names in last and "Traceback" not in r.stderr
