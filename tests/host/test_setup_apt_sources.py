"""scripts/apt_deb_src.py: the deb-src entry setup.sh adds is derived from the machine's own apt
sources (URIs, suites, components, Signed-By copied), never from a mirror of our own."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "apt_deb_src.py"


def run(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--root", str(root)],
                          capture_output=True, text=True)


def make_root(tmp_path: Path, sources_list: str = "", files: dict | None = None) -> Path:
    (tmp_path / "etc/apt/sources.list.d").mkdir(parents=True)
    (tmp_path / "etc/os-release").write_text('NAME="Debian"\nVERSION_CODENAME=bookworm\n')
    (tmp_path / "etc/apt/sources.list").write_text(sources_list)
    for name, text in (files or {}).items():
        (tmp_path / "etc/apt/sources.list.d" / name).write_text(text)
    return tmp_path


def stanzas(text: str) -> list[dict]:
    out = []
    for block in text.strip().split("\n\n"):
        out.append(dict(line.split(": ", 1) for line in block.splitlines()))
    return out


def test_deb822_entries_of_the_release_are_copied(tmp_path):
    root = make_root(tmp_path, files={
        "mirror.sources": "Types: deb\nURIs: http://mirror.example.invalid/deb\n"
                          "Suites: bookworm bookworm-updates\nComponents: main contrib\n"
                          "Signed-By: /etc/keys/local.gpg\n\n"
                          "Types: deb\nURIs: https://vendor.example.invalid/apt\nSuites: nodistro\n"
                          "Components: main\n",
        "terresoro-deb-src.sources": "Types: deb-src\nURIs: http://stale.example.invalid/\n"
                                     "Suites: bookworm\nComponents: main\n"})
    r = run(root)
    assert r.returncode == 0, r.stderr
    assert stanzas(r.stdout) == [{"Types": "deb-src", "URIs": "http://mirror.example.invalid/deb",
                                  "Suites": "bookworm bookworm-updates",
                                  "Components": "main contrib",
                                  "Signed-By": "/etc/keys/local.gpg"}]


def test_one_line_entries_with_options_are_copied(tmp_path):
    root = make_root(tmp_path, sources_list=(
        "# comment\n"
        "deb [arch=amd64 signed-by=/k.gpg] http://proxy.example.invalid:3142/debian bookworm main\n"
        "deb http://old.example.invalid/debian bullseye main\n"))
    r = run(root)
    assert r.returncode == 0, r.stderr
    assert stanzas(r.stdout) == [{"Types": "deb-src",
                                  "URIs": "http://proxy.example.invalid:3142/debian",
                                  "Suites": "bookworm", "Components": "main",
                                  "Signed-By": "/k.gpg"}]


def test_no_matching_source_is_one_clear_line_and_exit_1(tmp_path):
    root = make_root(tmp_path, sources_list="deb http://old.example.invalid/debian bullseye main\n")
    r = run(root)
    assert r.returncode == 1
    assert r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and "bookworm" in r.stderr
