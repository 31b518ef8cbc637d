"""PlatformIO post-build script (env native): keep the native firmware program under its own name.

`pio test -e native` links each test suite into the same `$BUILD_DIR/program` that `pio run -e native`
links the firmware into, so the host tests and the simulator could find a unit-test runner where
they expect the firmware. Every firmware build therefore also installs the program as
`$BUILD_DIR/terresoro-firmware`, which no test build writes.
"""
from SCons.Script import COMMAND_LINE_TARGETS, Default  # pylint: disable=import-error

Import("env")  # noqa: F821  pylint: disable=undefined-variable

if "PIOTEST_RUNNING_NAME" not in env and "__test" not in COMMAND_LINE_TARGETS:
    Default(env.InstallAs("$BUILD_DIR/terresoro-firmware", "$PROGPATH"))
