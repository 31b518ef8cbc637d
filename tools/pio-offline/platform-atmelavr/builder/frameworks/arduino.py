"""framework = arduino on the offline AVR platform: builds Debian's Arduino AVR core
(package arduino-core-avr, /usr/share/arduino/hardware/arduino/avr) as a static library."""
import os

from SCons.Script import DefaultEnvironment  # pylint: disable=import-error

env = DefaultEnvironment()
board = env.BoardConfig()

core_root = os.environ.get("TERRESORO_ARDUINO_AVR", "/usr/share/arduino/hardware/arduino/avr")
core_dir = os.path.join(core_root, "cores", board.get("build.core", "arduino"))
variant_dir = os.path.join(core_root, "variants", board.get("build.variant"))
if not os.path.isdir(core_dir):
    env.Exit("Arduino AVR core not found at %s (apt-get install arduino-core-avr)" % core_dir)

env.Append(
    CPPDEFINES=[
        ("ARDUINO", 10807),
        "ARDUINO_ARCH_AVR",
        # Debian's avr-gcc 5.4 with Debian's core: WString.cpp needs DECIMAL_DIG
        ("DECIMAL_DIG", "__DECIMAL_DIG__"),
    ],
    CCFLAGS=board.get("build.extra_flags", "").split(),
    CPPPATH=[core_dir, variant_dir],
)

env.Prepend(LIBS=[env.BuildLibrary(os.path.join("$BUILD_DIR", "FrameworkArduino"), core_dir)])
