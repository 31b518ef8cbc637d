#!/usr/bin/env python3
"""Print a deb822 source list that enables source packages ("deb-src") for the Debian release
this machine runs, derived from the machine's own apt sources: the same URIs, suites,
components and Signed-By as its existing "deb" entries for that release. No mirror of our own
is ever named, so a machine behind its own mirror or proxy keeps using it.

    scripts/apt_deb_src.py [--root /]    deb822 text on stdout; exit 1 if no entry matches

Read: /etc/apt/sources.list, /etc/apt/sources.list.d/*.list (one-line format) and
/etc/apt/sources.list.d/*.sources (deb822). The release is VERSION_CODENAME of /etc/os-release;
an entry matches when one of its suites is that codename or starts with it (bookworm-updates).
"""
from __future__ import annotations

import argparse
import glob
import os
import re
import sys

OWN_FILE = "terresoro-deb-src.sources"   # what scripts/setup.sh writes; never read back


def codename(root: str) -> str:
    try:
        with open(os.path.join(root, "etc/os-release")) as f:
            for line in f:
                k, _, v = line.strip().partition("=")
                if k == "VERSION_CODENAME":
                    return v.strip('"')
    except OSError:
        pass
    return ""


def one_line_entries(path: str):
    """`deb [opts] uri suite comp...` lines -> dicts like deb822 stanzas."""
    try:
        text = open(path).read()
    except OSError:
        return
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        m = re.match(r"^(deb|deb-src)\s+(?:\[([^\]]*)\]\s+)?(\S+)\s+(\S+)\s*(.*)$", line)
        if not m:
            continue
        opts = dict(o.split("=", 1) for o in (m.group(2) or "").split() if "=" in o)
        stanza = {"Types": m.group(1), "URIs": m.group(3), "Suites": m.group(4),
                  "Components": m.group(5).strip()}
        if "signed-by" in opts:
            stanza["Signed-By"] = opts["signed-by"]
        yield stanza


def deb822_entries(path: str):
    try:
        text = open(path).read()
    except OSError:
        return
    for block in re.split(r"\n\s*\n", text):
        stanza, key = {}, None
        for line in block.splitlines():
            if line.startswith("#") or not line.strip():
                continue
            if line[0] in " \t" and key:            # continuation (e.g. an inline key block)
                stanza[key] += "\n" + line
                continue
            key, _, value = line.partition(":")
            key = key.strip()
            stanza[key] = value.strip()
        if stanza.get("Enabled", "yes").lower() != "no" and "Types" in stanza:
            yield stanza


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="/", help="file system root (tests)")
    args = ap.parse_args()
    release = codename(args.root)
    etc = os.path.join(args.root, "etc/apt")
    entries = list(one_line_entries(os.path.join(etc, "sources.list")))
    for p in sorted(glob.glob(os.path.join(etc, "sources.list.d", "*.list"))):
        entries += list(one_line_entries(p))
    for p in sorted(glob.glob(os.path.join(etc, "sources.list.d", "*.sources"))):
        if os.path.basename(p) != OWN_FILE:
            entries += list(deb822_entries(p))
    out = []
    for e in entries:
        if "deb" not in e["Types"].split():
            continue
        suites = [s for s in e.get("Suites", "").split()
                  if release and (s == release or s.startswith(release + "-"))]
        if not suites or not e.get("Components"):
            continue
        lines = ["Types: deb-src", "URIs: " + e["URIs"], "Suites: " + " ".join(suites),
                 "Components: " + e["Components"]]
        if e.get("Signed-By"):
            lines.append("Signed-By: " + e["Signed-By"])
        out.append("\n".join(lines))
    if not out:
        sys.stderr.write("apt_deb_src: no apt source for release %r in %s\n" % (release or "?", etc))
        return 1
    print("\n\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
