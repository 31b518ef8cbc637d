"""bench/loop_uncertainty.py refuses bad input with one line naming the option, before any run,
and writes no CSV."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("content", [None, "not json", '{"name": "no gaits"}'])
def test_a_gaits_library_that_does_not_load_is_one_line_naming_the_option(tmp_path, content):
    lib = tmp_path / "lib.json"
    if content is not None:
        lib.write_text(content)
    rows = tmp_path / "rows.csv"
    r = subprocess.run([sys.executable, str(REPO / "bench" / "loop_uncertainty.py"),
                        "--gaits", str(lib), "--csv", str(rows)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    last = r.stderr.strip().splitlines()[-1]
    assert "--gaits" in last and str(lib) in last and "Traceback" not in r.stderr
    assert not rows.exists()
    assert content is None or lib.read_text() == content
