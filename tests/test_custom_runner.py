"""PlatformIO's GoogleTest runner without PlatformIO's registry (the offline overlay only).

`test_framework = custom` (set by tools/pio-offline/offline.ini) loads this file. It is PlatformIO's
own GoogletestTestRunner, so output, summary and exit codes are PlatformIO's; the one difference is
where GoogleTest comes from: Debian's libgtest-dev (headers and libgtest installed system-wide)
instead of the registry package google/googletest.
"""
from platformio.test.runners.googletest import GoogletestTestRunner


class CustomTestRunner(GoogletestTestRunner):
    EXTRA_LIB_DEPS = None  # nothing to fetch from PlatformIO's registry

    def configure_build_env(self, env):
        # Only the host build links GoogleTest; AVR environments have no on-target suites.
        if env.get("PIOPLATFORM") == "native":
            env.Append(LIBS=["gtest", "pthread"])
        return super().configure_build_env(env)
