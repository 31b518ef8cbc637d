"""Planted bugs as the measure of the tests: apply each mutant of the list to a scratch copy of
the repository, run the tests that should catch it, and print the kill table.

    .venv/bin/python bench/mutants.py                  # every mutant (about 45 min on a loaded 2-core machine)
    .venv/bin/python bench/mutants.py --list           # the list, with what each one breaks
    .venv/bin/python bench/mutants.py --only crc_init_zero exec_transition_plus_one
    .venv/bin/python bench/mutants.py --area planner --keep /tmp/mutants

A mutant is a realistic slip (a sign, an off-by-one, a forgotten case) written as one exact
text replacement in one file; the list below is the document. A mutant is *killed* when its
tests fail (or hang past the timeout), *survives* when they pass. Before the mutants, each
distinct set of tests runs once on the unmutated copy: a set that fails there makes its mutants'
results meaningless and is reported as such. A mutant whose text no longer occurs in the file
(the code moved on) is reported as "stale": mend the list. The figure is the kill ratio against
the baseline "every mutant killed"; every survivor is either a test to add or a line in
docs/robustness.md ("Planted bugs") saying why it cannot be caught. bench/mutants_at.py runs the
list on an older commit's code and tests (the "before" table).

Scratch copies: the tracked files of the work tree as it is (uncommitted edits included) plus
the generated protobuf module; Python mutants run this venv's pytest with the copy's host
package first on PYTHONPATH and the already built native program; firmware mutants rebuild the
native program in the copy (scripts/pio, the project's offline overlay) and run the firmware
unit tests there, and the host tests named against the mutated program.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PY = REPO / ".venv" / "bin" / "python"
TIMEOUT_S = 900          # [s] per mutant's tests: a mutant that hangs a test is killed
FIRMWARE_UNIT = "pio:native"    # the firmware's GoogleTest suites (pio test -e native)


@dataclass(frozen=True)
class Mutant:
    name: str
    area: str            # firmware, link, planner, localizer, loop, sim, synthesis
    path: str            # file, relative to the repository
    old: str             # exact text, must occur once
    new: str
    tests: tuple         # pytest paths or node ids (tests/host/...), or FIRMWARE_UNIT
    why: str             # what the slip is

    @property
    def firmware(self) -> bool:
        return self.path.startswith("firmware/")


MUTANTS = [
    # ---- firmware core: framing, CRC, executor timing, watchdog -------------------------------
    Mutant("crc_init_zero", "firmware", "firmware/core/crc16.c",
           "uint16_t crc = 0xFFFF;", "uint16_t crc = 0x0000;",
           (FIRMWARE_UNIT,), "CRC-16/CCITT-FALSE with the XMODEM init value"),
    Mutant("crc_poly_reversed", "firmware", "firmware/core/crc16.c",
           "^ 0x1021", "^ 0x8408",
           (FIRMWARE_UNIT,), "the reflected polynomial in an unreflected CRC"),
    Mutant("cobs_full_block_off_by_one", "firmware", "firmware/core/cobs.c",
           "        if (code != 0xFF && in < len) buf[out++] = 0;",
           "        if (code != 0xFE && in < len) buf[out++] = 0;",
           (FIRMWARE_UNIT,), "COBS decode: a 253-byte block taken for a full one (no implied zero)"),
    Mutant("cobs_encode_run_limit", "firmware", "firmware/core/cobs.c",
           "data[pos + run] != 0 && run < 254) run++;", "data[pos + run] != 0 && run < 255) run++;",
           (FIRMWARE_UNIT,), "COBS encode: a 255-byte run, whose code byte wraps to 0"),
    Mutant("exec_transition_plus_one", "firmware", "firmware/core/executor.c",
           "uint32_t deadline = e->t_state + e->transition_ms;",
           "uint32_t deadline = e->t_state + e->transition_ms + 1;",
           (FIRMWARE_UNIT, "tests/host/test_sim_lockstep.py::test_state_timing_is_exact_to_the_millisecond_against_the_schedule"),
           "the 450 ms transition one tick long"),
    Mutant("watchdog_never_fires", "firmware", "firmware/core/firmware.c",
           "if ((int32_t)(now - fire) >= 0) {",
           "if ((int32_t)(now - fire) >= 0 && 0) {",
           (FIRMWARE_UNIT,), "the host watchdog's condition never true"),
    Mutant("release_without_unspool", "firmware", "firmware/core/limbs.c",
           "        } else if (l->unspool_ms == 0) {", "        } else if (1) {",
           (FIRMWARE_UNIT,), "a released limb coasts at once: no 50 ms reverse pulse to unspool"),
    Mutant("unspool_never_ends", "firmware", "firmware/core/limbs.c",
           "        if ((l->unspooling & bit) && due(now, l->unspool_end[i])) {",
           "        if ((l->unspooling & bit) && due(now, l->unspool_end[i] + 100000)) {",
           (FIRMWARE_UNIT,), "the unspool pulse is never switched off: a motor left driven"),
    # ---- host link ----------------------------------------------------------------------------
    Mutant("resend_with_new_seq", "link", "host/terresoro/link/robot.py",
           "                self._write(frame)\n                self._last_tx",
           "                seq = self._take_seq() if attempt else seq\n"
           "                frame = encode_frame(encode_command(seq, body, msg))\n"
           "                with self._cond:\n                    self._pending = seq\n"
           "                self._write(frame)\n                self._last_tx",
           ("tests/host/test_link_firmware.py::test_a_lost_ack_is_resent_with_the_same_seq_and_runs_once",
            "tests/host/test_faults_link.py"), "a resend under a new seq: the firmware runs a plan twice"),
    Mutant("library_hash_ignores_states", "link", "host/terresoro/gaitlib.py",
           'buf += name.encode("ascii") + b"\\x00" + bytes([len(states)]) + bytes(states)',
           'buf += name.encode("ascii") + b"\\x00"',
           ("tests/host/test_gaitlib.py",
            "tests/host/test_link_firmware.py::test_handshake_refuses_another_library"),
           "the library hash misses a changed state: a mismatched firmware is accepted"),
    Mutant("host_crc_init_zero", "link", "host/terresoro/link/frame.py",
           "binascii.crc_hqx(data, 0xFFFF)", "binascii.crc_hqx(data, 0x0000)",
           ("tests/host/test_link_frame.py",), "the host's CRC with the wrong init value"),
    Mutant("host_crc_big_endian", "link", "host/terresoro/link/frame.py",
           'crc16(message).to_bytes(CRC_LEN, "little")', 'crc16(message).to_bytes(CRC_LEN, "big")',
           ("tests/host/test_link_frame.py", "tests/host/test_link_vectors.py"),
           "the CRC appended in the wrong byte order"),
    # ---- localizer: correspondence, Arun, reflection ------------------------------------------
    Mutant("arun_mirrored_angle", "localizer", "host/terresoro/localize/arun.py",
           "    th = math.atan2(cross, dot)", "    th = math.atan2(-cross, dot)",
           ("tests/host/test_localize_geometry.py",),
           "the fit's rotation from the mirrored correlation: the reflection case not handled"),
    Mutant("arun_translation_unrotated", "localizer", "host/terresoro/localize/arun.py",
           "    tx, ty = qcx - (c * pcx - s * pcy), qcy - (s * pcx + c * pcy)", "    tx, ty = qcx - pcx, qcy - pcy",
           ("tests/host/test_localize_geometry.py",), "the translation from unrotated centroids"),
    Mutant("match_reuses_blobs", "localizer", "host/terresoro/localize/localizer.py",
           "        if i in assigned or b in used:", "        if i in assigned:",
           ("tests/host/test_localize_frames.py", "tests/host/test_localize_match.py"),
           "one blob assigned to two markers"),
    Mutant("match_gate_ignored", "localizer", "host/terresoro/localize/localizer.py",
           "        if dl[flat] > gate:\n            break", "        if dl[flat] > 1e9:\n            break",
           ("tests/host/test_localize_frames.py", "tests/host/test_localize_match.py"),
           "spurious far blobs matched to markers"),
    # ---- simulator ------------------------------------------------------------------------------
    Mutant("sim_collision_blind", "sim", "host/terresoro/sim/collision.py",
           "        return bool(self.world.is_obstacle(xy[:, 0], xy[:, 1]).any())", "        return False",
           ("tests/host/test_loop_close_calls.py::test_a_body_on_an_obstacle_is_a_collision_and_the_run_fails",
            "tests/host/test_loop_close_calls.py"), "the simulator never judges a contact"),
    Mutant("sim_curl_bit_order", "sim", "host/terresoro/localize/robot.py",
           "curled = (state >> (3 - limb)) & 1", "curled = (state >> limb) & 1",
           ("tests/host/test_sim_robot.py", "tests/host/test_localize_camera.py",
            "tests/host/test_loop_close_calls.py"), "limb0 read as the least significant bit"),
    Mutant("sim_reverse_counts_as_curled", "sim", "host/terresoro/sim/robot.py",
           "if d == CURLED)", 'if d in (CURLED, "R"))',
           ("tests/host/test_sim_robot.py",), "an unspooling limb taken for a curled one"),
    Mutant("sim_motion_in_world_frame", "sim", "host/terresoro/sim/robot.py",
           "        tr = Transition(t, self.state, new, self.pose.copy(), delta, t + self.transition_ms)",
           "        delta = se2.compose(se2.inverse(self.pose), np.array([self.pose[0] + delta[0], self.pose[1] + delta[1], self.pose[2] + delta[2]]))\n"
           "        tr = Transition(t, self.state, new, self.pose.copy(), delta, t + self.transition_ms)",
           ("tests/host/test_sim_robot.py",), "a transition's motion applied in the world frame, not the body's"),
    Mutant("sim_noise_ignores_covariance", "sim", "host/terresoro/primitives.py",
           "        root = v * np.sqrt(np.clip(w, 0.0, None))[..., None, :]",
           "        root = np.broadcast_to(np.eye(3), v.shape) * np.sqrt(np.clip(w, 0.0, None)).mean(axis=-1)[..., None, None]",
           ("tests/host/test_primitives.py", "tests/host/test_plan_gait_covariance.py"),
           "motion noise drawn without the edges' correlations"),
    # ---- planner: collision check, goal test, cost-to-go -----------------------------------------
    Mutant("planner_checks_cycle_ends_only", "planner", "host/terresoro/plan/lattice.py",
           "    n_rot = lattice.rot_samples.shape[0] * lattice.rot_samples.shape[1]\n"
           "    rot_hit = hit[:n_rot].reshape(lattice.rot_samples.shape[:2]).any(axis=1)\n"
           "    t_hit = hit[n_rot:].reshape(lattice.trans_samples.shape[:4]).any(axis=-1)",
           "    n_rot = lattice.rot_samples.shape[0] * lattice.rot_samples.shape[1]\n"
           "    rot_hit = hit[:n_rot].reshape(lattice.rot_samples.shape[:2])[:, -1]\n"
           "    t_hit = hit[n_rot:].reshape(lattice.trans_samples.shape[:4])[..., -1]",
           ("tests/host/test_plan_search.py", "tests/host/test_props_planner.py"),
           "the collision check skipped for the poses inside a cycle (only each cycle's end;"
           " the margin and the chance checks share this code)"),
    Mutant("chance_bound_without_growth", "planner", "host/terresoro/plan/lattice.py",
           "        bound = (math.sqrt(lam_node) + tab.norm[b] * math.sqrt(max(cov[2, 2], 0.0))) ** 2 + tab.lam[b]",
           "        bound = lam_node",
           ("tests/host/test_plan_spread.py", "tests/host/test_plan_search.py"),
           "the chance check's cheap variance bound without the spread a successor adds (clears samples the exact test fails)"),
    Mutant("planner_goal_radius_tripled", "planner", "host/terresoro/plan/planner.py",
           "            if math.hypot(q[0] - goal[0], q[1] - goal[1]) <= radius:",
           "            if math.hypot(q[0] - goal[0], q[1] - goal[1]) <= 3 * radius:",
           ("tests/host/test_plan_search.py",), "the complete search's goal test with the wrong radius"),
    Mutant("plan_ignores_gait_switches", "planner", "host/terresoro/plan/planner.py",
           "                m, cov = g.cycle_from(prev if c == 0 else g.states[-1])",
           "                m, cov = g.cycle_from(g.states[-1])",
           ("tests/host/test_plan_gait_switch.py",),
           "a plan's first cycle after a switch predicted as the gait's own cycle"),
    Mutant("ctg_ignores_cost_weight", "planner", "host/terresoro/plan/costmap.py",
           "        speed = 1.0 / (1.0 + costmap.cost_weight * costmap.cost)",
           "        speed = np.ones_like(costmap.cost)",
           ("tests/host/test_plan_cost_weight.py", "tests/host/test_plan_search.py"),
           "the cost-to-go without the obstacle cost: paths hug obstacles"),
    # ---- loop: goal check, replan decisions, lost robot -----------------------------------------
    Mutant("goal_by_planned_pose", "loop", "host/terresoro/loop/closed_loop.py",
           "        dist = math.hypot(est.pose[0] - gx, est.pose[1] - gy)\n        if dist > self.world.goal_radius_cm:",
           "        end = self.s.plan.end if self.s.plan is not None else est.pose\n"
           "        dist = math.hypot(end[0] - gx, end[1] - gy)\n        if dist > self.world.goal_radius_cm:",
           ("tests/host/test_loop_close_calls.py", "tests/host/test_loop_sim.py"),
           "the goal radius test on the planned instead of the measured pose"),
    Mutant("threshold_replan_never", "loop", "host/terresoro/loop/closed_loop.py",
           "            if not last and self.s.last_err_cm > self.cfg.replan_threshold_cm:",
           "            if False and self.s.last_err_cm > self.cfg.replan_threshold_cm:",
           ("tests/host/test_loop_sim.py",), "the error threshold never replans at a gait switch"),
    Mutant("lost_robot_never_stopped", "loop", "host/terresoro/loop/closed_loop.py",
           "        if lost_for >= cfg.lost_stop_s and not s.stopped_for_lost:",
           "        if False and lost_for >= cfg.lost_stop_s and not s.stopped_for_lost:",
           ("tests/host/test_loop_sim.py",), "a robot the camera lost keeps walking"),
    Mutant("mahalanobis_replan_never", "loop", "host/terresoro/loop/uncertain.py",
           "            if d2 > self.mahalanobis_d2:", "            if d2 > self.mahalanobis_d2 * 1e9:",
           ("tests/host/test_loop_uncertain.py",), "the uncertainty loop never replans on evidence"),
    # ---- gait synthesis: objective, constraints ----------------------------------------------------
    Mutant("translation_reward_sign_flipped", "synthesis", "host/terresoro/gaits/speed.py",
           "        rewards = [model.mean[:, :2] @ _unit(h) / TRANSITION_S for h in headings]",
           "        rewards = [-(model.mean[:, :2] @ _unit(h)) / TRANSITION_S for h in headings]",
           ("tests/host/test_gaits_speed.py::test_default_gaits_are_at_least_1_5x_the_reference_with_no_more_spread",),
           "the translation reward's sign flipped: gaits that walk backwards"),
    Mutant("spread_bound_dropped", "synthesis", "host/terresoro/gaits/speed.py",
           "    if obj.max_spread is not None and spread > obj.max_spread * (1 + 1e-9):",
           "    if False and obj.max_spread is not None and spread > obj.max_spread * (1 + 1e-9):",
           ("tests/host/test_gaits_speed.py::test_default_gaits_are_at_least_1_5x_the_reference_with_no_more_spread",
            "tests/host/test_gaits_speed.py::test_synthesizer_finds_the_best_cycle_of_up_to_6_states"),
           "the variance (spread) term dropped from the verified constraints"),
    Mutant("cycle_period_one_transition_short", "synthesis", "host/terresoro/gaits/speed.py",
           "    period = n * TRANSITION_S\n", "    period = (n - 1) * TRANSITION_S\n",
           ("tests/host/test_gaits_speed.py",), "a cycle's period one transition short: short cycles look fast"),
    # ---- SE(2) -------------------------------------------------------------------------------------
    Mutant("se2_compose_sign", "planner", "host/terresoro/se2.py",
           "    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]", "    x = a[..., 0] + c * b[..., 0] + s * b[..., 1]",
           ("tests/host/test_se2.py",), "a rotation's sine with the wrong sign"),
]


def mutants():
    return list(MUTANTS)


# ---- scratch copies --------------------------------------------------------------------------
def scratch_copy(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                           cwd=REPO, check=True, capture_output=True).stdout.split(b"\0")
    for f in filter(None, files):
        src = REPO / f.decode()
        if src.is_file():
            (dest / f.decode()).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f.decode())
    for generated in ("host/terresoro/link/_pb", ".pio-offline"):
        if (REPO / generated).exists():
            shutil.copytree(REPO / generated, dest / generated, dirs_exist_ok=True)
    for shared in (".pio-core", ".deps", ".venv"):
        if (REPO / shared).exists():
            os.symlink(REPO / shared, dest / shared)


def apply(m: Mutant, root: Path) -> bool:
    p = root / m.path
    text = p.read_text()
    if text.count(m.old) != 1:
        return False
    p.write_text(text.replace(m.old, m.new))
    return True


def run_tests(tests, root: Path, firmware_binary: Path, timeout: float) -> tuple[str, str]:
    """('pass' | 'fail' | 'timeout' | 'error', what failed)."""
    env = dict(os.environ, PYTHONPATH=str(root / "host"), TERRESORO_FIRMWARE=str(firmware_binary),
               PYTHONDONTWRITEBYTECODE="1")
    deadline = time.monotonic() + timeout
    for t in tests:
        left = deadline - time.monotonic()
        if t == FIRMWARE_UNIT:
            cmd = [str(root / "scripts" / "pio"), "test", "-e", "native"]
        else:
            # what make test runs: the tests paced by the wall clock are make test-realtime's
            cmd = [str(PY), "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-m", "not realtime", t]
        try:
            r = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=left)
        except subprocess.TimeoutExpired:
            return "timeout", t
        if t != FIRMWARE_UNIT and r.returncode in (4, 5):   # usage error, no tests collected
            return "error", f"{t}: pytest exit {r.returncode}: {r.stdout[-300:]}"
        if r.returncode != 0:
            return "fail", t
    return "pass", ""


def build_native(root: Path) -> Path | None:
    r = subprocess.run([str(root / "scripts" / "pio"), "run", "-s", "-e", "native"], cwd=root,
                       capture_output=True, text=True)
    binary = root / ".pio" / "build" / "native" / "terresoro-firmware"
    return binary if r.returncode == 0 and binary.exists() else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--check", action="store_true",
                    help="say which mutants no longer apply to the code (stale) and exit")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these mutants only")
    ap.add_argument("--area", help="the mutants of one area only")
    ap.add_argument("--keep", help="keep each scratch copy under this folder")
    ap.add_argument("--timeout-s", type=float, default=TIMEOUT_S, help="per mutant's tests")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the unmutated runs (when the suite is known to pass, e.g. just after make test)")
    args = ap.parse_args()
    todo = mutants()
    names = {m.name for m in todo}
    if args.only:
        bad = [n for n in args.only if n not in names]
        if bad:
            print(f"mutants.py: --only: no mutant named {', '.join(bad)} (see --list)", file=sys.stderr)
            return 2
        todo = [m for m in todo if m.name in args.only]
    if args.area:
        todo = [m for m in todo if m.area == args.area]
    if args.check:
        stale = [m for m in todo if (REPO / m.path).read_text().count(m.old) != 1]
        for m in stale:
            print(f"stale: {m.name} ({m.path}: its text is not there exactly once)")
        print(f"{len(todo) - len(stale)} of {len(todo)} mutants apply")
        return 1 if stale else 0
    if args.list:
        for m in todo:
            print(f"{m.name:34} {m.area:10} {m.path}: {m.why}\n{'':45}tests: {', '.join(m.tests)}")
        return 0
    native = REPO / ".pio" / "build" / "native" / "terresoro-firmware"
    if not native.exists():
        print("mutants.py: build the native program first: make firmware", file=sys.stderr)
        return 2
    base_dir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="terresoro-mutants-"))
    base_dir.mkdir(parents=True, exist_ok=True)

    # 1. The baseline: each distinct test set passes on the unmutated copy.
    clean = base_dir / "_clean"
    if not clean.exists():
        scratch_copy(clean)
    baseline = {m.tests: "pass" for m in todo} if args.no_baseline else {}
    for tests in ([] if args.no_baseline else dict.fromkeys(m.tests for m in todo)):
        t0 = time.monotonic()
        verdict, what = run_tests(tests, clean, native, args.timeout_s)
        baseline[tests] = verdict
        print(f"baseline {' '.join(tests)}: {verdict} {what} ({time.monotonic() - t0:.0f} s)", flush=True)

    # 2. Each mutant on its own copy.
    print(f"\n{'mutant':34} {'area':10} {'verdict':9} {'s':>5}  caught by")
    rows = []
    for m in todo:
        t0 = time.monotonic()
        root = base_dir / m.name
        if root.exists():
            shutil.rmtree(root)
        root.mkdir()
        scratch_copy(root)
        if not apply(m, root):
            verdict, what = "stale", f"text not found once in {m.path}"
        elif baseline[m.tests] != "pass":
            verdict, what = "baseline", f"its tests fail unmutated ({baseline[m.tests]})"
        else:
            binary = native
            if m.firmware:
                binary = build_native(root)
            if binary is None:
                verdict, what = "killed", "the firmware no longer builds"
            else:
                result, what = run_tests(m.tests, root, binary, args.timeout_s)
                verdict = {"fail": "killed", "timeout": "killed", "pass": "SURVIVED"}.get(result, result)
                if result == "timeout":
                    what += " (timeout)"
        rows.append((m, verdict))
        print(f"{m.name:34} {m.area:10} {verdict:9} {time.monotonic() - t0:5.0f}  {what}", flush=True)
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    if not args.keep:
        shutil.rmtree(base_dir, ignore_errors=True)

    killed = sum(1 for _, v in rows if v == "killed")
    print(f"\nkilled {killed} of {len(rows)} mutants ({killed / max(1, len(rows)):.0%}; baseline: all killed)")
    for m, v in rows:
        if v != "killed":
            print(f"  {v}: {m.name} ({m.path}: {m.why})")
    return 0 if killed == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
