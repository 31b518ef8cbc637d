"""PlatformIO pre-build script: generate the firmware's gait table and protobuf code.

Both come from the files the host uses too, so they cannot drift apart:
  - the gait table from the gait library JSON (option `custom_gait_library`), by
    firmware/tools/gen_gait_table.py;
  - terresoro.pb.c/.pb.h from the wire schema (option `custom_proto`, nanopb options beside it),
    by nanopb's generator: `nanopb_generator.py` on PATH (Debian's package nanopb), or the one in
    the Nanopb library that PlatformIO installed (lib_deps).
Output goes to $BUILD_DIR/generated (never into the source tree) and is regenerated whenever an
input changes. The nanopb runtime comes from lib_deps online, or from the folder named by
`custom_nanopb_runtime` (the offline overlay, tools/pio-offline/).
"""
import glob
import hashlib
import os
import shutil
import subprocess
import sys

Import("env")  # noqa: F821  pylint: disable=undefined-variable

project = env.subst("$PROJECT_DIR")
gen_dir = os.path.join(env.subst("$BUILD_DIR"), "generated")
library = os.path.join(project, env.GetProjectOption("custom_gait_library"))
proto = os.path.join(project, env.GetProjectOption("custom_proto"))
options = os.path.splitext(proto)[0] + ".options"
gen_tool = os.path.join(project, "firmware", "tools", "gen_gait_table.py")
python = env.subst("$PYTHONEXE") or sys.executable


def fail(message):
    sys.stderr.write("pio_codegen: %s\n" % message)
    env.Exit(1)


def inputs_digest(paths):
    h = hashlib.sha1()
    for p in paths:
        with open(p, "rb") as f:
            h.update(p.encode() + b"\0" + f.read())
    return h.hexdigest()


def find_nanopb_generator():
    """Debian's (or PATH's) generator first; the registry library's as the online fallback."""
    exe = shutil.which("nanopb_generator.py") or shutil.which("nanopb_generator")
    if exe:
        return [exe]
    libdeps = os.path.join(env.subst("$PROJECT_LIBDEPS_DIR"), env.subst("$PIOENV"))
    for cand in glob.glob(os.path.join(libdeps, "Nanopb*", "generator", "nanopb_generator.py")):
        return [python, cand]
    fail("nanopb's generator not found: install Debian's package 'nanopb' or add "
         "nanopb/Nanopb to lib_deps")
    return None


def generate():
    inputs = [library, proto, options, gen_tool]
    for p in inputs:
        if not os.path.isfile(p):
            fail("missing input %s" % p)
    stamp = os.path.join(gen_dir, ".inputs")
    digest = inputs_digest(inputs)
    if os.path.isfile(stamp) and open(stamp).read() == digest:
        return
    os.makedirs(gen_dir, exist_ok=True)
    cmd = find_nanopb_generator() + ["-q", "-I", os.path.dirname(proto), "-f", options,
                                     "-D", gen_dir, proto]
    if subprocess.call(cmd) != 0:
        fail("nanopb generator failed: %s" % " ".join(cmd))
    if subprocess.call([python, gen_tool, library, gen_dir]) != 0:
        fail("gait table generator failed on %s" % library)
    with open(stamp, "w") as f:
        f.write(digest)


generate()

env.Append(CPPPATH=[gen_dir])
env.BuildSources(os.path.join("$BUILD_DIR", "generated_obj"), gen_dir)

runtime = env.GetProjectOption("custom_nanopb_runtime", "")
if runtime:
    runtime = env.subst(runtime)
    if not os.path.isfile(os.path.join(runtime, "pb_decode.c")):
        fail("nanopb runtime not found in %s (run scripts/setup.sh)" % runtime)
    env.Append(CPPPATH=[runtime])
    env.BuildSources(os.path.join("$BUILD_DIR", "nanopb"), runtime, "+<pb_*.c>")
