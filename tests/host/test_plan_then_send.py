"""What `terresoro plan` writes, `terresoro send` runs: the two commands meet only in plan.json,
through the installed console script, against the real native firmware."""
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CLI = str(Path(sys.executable).with_name("terresoro"))


def test_a_plan_written_by_plan_is_run_by_send_step_for_step(firmware_port, tmp_path):
    plan_path = tmp_path / "plan.json"
    r = subprocess.run([CLI, "plan", "--world", "worlds/world1.yaml", "--goal", "24,74",
                        "--out", str(plan_path)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    steps = [(s["gait"], s["cycles"]) for s in json.loads(plan_path.read_text())["steps"]]
    assert len(steps) >= 2
    before = plan_path.read_bytes()
    r = subprocess.run([CLI, "send", "--port", firmware_port, "--plan", str(plan_path)], cwd=REPO,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    done = [line.split("(")[0].strip() for line in r.stdout.splitlines() if line.strip().endswith("done")
            or " done (" in line]
    want = [f"step {i + 1}/{len(steps)} {g} done" for i, (g, _) in enumerate(steps)]
    assert [d for d in done if d.startswith("step")] == want
    cycles = [line for line in r.stdout.splitlines() if ": cycle " in line]
    assert len(cycles) == sum(c for _, c in steps)
    assert plan_path.read_bytes() == before
