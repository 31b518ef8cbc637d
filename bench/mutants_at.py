"""The kill table of bench/mutants.py's list on an older commit's code and tests ("before").

    .venv/bin/python bench/mutants_at.py COMMIT [bench/mutants.py options]
    .venv/bin/python bench/mutants_at.py 9392766 --only sim_collision_blind se2_compose_sign

Exports COMMIT (git archive, nothing in this repository changes) into a temporary folder,
generates its protobuf module and builds its native program with this work tree's venv and
PlatformIO overlay, then runs the list there. The mutants whose text does not occur in that
commit's file are left out (the code was not written yet, or read differently). Each mutant's
tests are cut to the files that existed at COMMIT; sim_collision_blind, whose test file came
later, gets the closed-loop tests of the time (tests/host/test_loop_sim.py). A mutant left with
no tests is left out too. The baseline runs as in bench/mutants.py.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import replace
from io import BytesIO
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mutants as m  # noqa: E402  (bench/ is no package)

HERE = m.REPO
# A mutant whose own test file is newer than the commit: the tests that stood for it then.
STAND_INS = {"sim_collision_blind": ("tests/host/test_loop_sim.py",)}


def export(commit: str, dest: Path) -> None:
    tar = subprocess.run(["git", "archive", commit], cwd=HERE, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(tar)) as t:
        t.extractall(dest, filter="data")
    pb = dest / "host" / "terresoro" / "link" / "_pb"
    pb.mkdir(parents=True, exist_ok=True)
    subprocess.run([str(m.PY), "-m", "grpc_tools.protoc", "-Iproto", f"--python_out={pb}",
                    "proto/terresoro.proto"], cwd=dest, check=True)
    (pb / "__init__.py").touch()
    if (HERE / ".pio-offline").exists():
        shutil.copytree(HERE / ".pio-offline", dest / ".pio-offline", dirs_exist_ok=True)
    for shared in (".pio-core", ".deps", ".venv"):
        if (HERE / shared).exists():
            os.symlink(HERE / shared, dest / shared)


def copy_export(src: Path):
    def scratch_copy(dest: Path) -> None:
        for p in src.iterdir():
            if p.name in (".pio", ".pio-core", ".deps", ".venv"):
                continue
            if p.is_dir():
                shutil.copytree(p, dest / p.name, dirs_exist_ok=True)
            else:
                shutil.copy2(p, dest / p.name)
        for shared in (".pio-core", ".deps", ".venv"):
            if (src / shared).is_symlink():
                os.symlink(os.readlink(src / shared), dest / shared)
    return scratch_copy


def applicable(old: Path):
    have = {str(p.relative_to(old)) for p in (old / "tests").rglob("*.py")}
    out = []
    for mu in m.MUTANTS:
        f = old / mu.path
        if not f.exists() or f.read_text().count(mu.old) != 1:
            continue
        tests = STAND_INS.get(mu.name) or tuple(
            t for t in mu.tests if t == m.FIRMWARE_UNIT or t.split("::")[0] in have)
        if tests:
            out.append(replace(mu, tests=tests))
    return out


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1].startswith("-"):
        print("mutants_at.py: give a commit first (e.g. 9392766), then bench/mutants.py's options",
              file=sys.stderr)
        return 2
    commit = sys.argv.pop(1)
    if subprocess.run(["git", "rev-parse", "--verify", "-q", f"{commit}^{{commit}}"], cwd=HERE,
                      capture_output=True).returncode != 0:
        print(f"mutants_at.py: {commit}: not a commit of this repository", file=sys.stderr)
        return 2
    old = Path(tempfile.mkdtemp(prefix=f"terresoro-at-{commit[:12]}-"))
    try:
        export(commit, old)
        if m.build_native(old) is None:
            print(f"mutants_at.py: the native program of {commit} does not build", file=sys.stderr)
            return 2
        m.MUTANTS[:] = applicable(old)
        print(f"{commit}: {len(m.MUTANTS)} mutants of the list apply", flush=True)
        m.REPO = old
        m.scratch_copy = copy_export(old)
        return m.main()
    finally:
        shutil.rmtree(old, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
