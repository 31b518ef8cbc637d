"""SCons build script of the offline 'atmelavr' platform (Debian's AVR toolchain).

Builds `firmware.elf` and `firmware.hex` for the board's MCU, reports flash and RAM use the way
PlatformIO does ("RAM: [==] x% (used N bytes from M bytes)"), and uploads with avrdude.
"""
from os.path import join

from SCons.Script import (  # pylint: disable=import-error
    AlwaysBuild, Builder, COMMAND_LINE_TARGETS, Default, DefaultEnvironment)

env = DefaultEnvironment()
board = env.BoardConfig()
mcu = board.get("build.mcu")

if env.get("PROGNAME", "program") == "program":
    env.Replace(PROGNAME="firmware")  # as PlatformIO's atmelavr names it

env.Replace(
    AR="avr-gcc-ar",
    AS="avr-gcc",
    CC="avr-gcc",
    CXX="avr-g++",
    GDB="avr-gdb",
    OBJCOPY="avr-objcopy",
    RANLIB="avr-gcc-ranlib",
    SIZETOOL="avr-size",
    ARFLAGS=["rc"],
    PROGSUFFIX=".elf",
    # PlatformIO's size check parses `avr-size -A`: flash = .text + .data, RAM = .data + .bss + .noinit
    SIZEPROGREGEXP=r"^(?:\.text|\.data|\.bootloader)\s+(\d+).*",
    SIZEDATAREGEXP=r"^(?:\.data|\.bss|\.noinit)\s+(\d+).*",
    SIZEEEPROMREGEXP=r"^(?:\.eeprom)\s+(\d+).*",
    SIZECHECKCMD="$SIZETOOL -A -d $SOURCES",
    SIZEPRINTCMD="$SIZETOOL -A -d $SOURCES",
)

env.Append(
    ASFLAGS=["-x", "assembler-with-cpp", "-flto", "-mmcu=%s" % mcu],
    CCFLAGS=["-Os", "-Wall", "-ffunction-sections", "-fdata-sections", "-flto", "-mmcu=%s" % mcu],
    CFLAGS=["-std=gnu11", "-fno-fat-lto-objects"],
    CXXFLAGS=["-std=gnu++11", "-fno-exceptions", "-fno-threadsafe-statics", "-fpermissive"],
    CPPDEFINES=[("F_CPU", "$BOARD_F_CPU")],
    LINKFLAGS=["-Os", "-mmcu=%s" % mcu, "-Wl,--gc-sections", "-flto", "-fuse-linker-plugin"],
    LIBS=["m"],
    BUILDERS=dict(
        ElfToHex=Builder(
            action=env.VerboseAction(
                "$OBJCOPY -O ihex -R .eeprom $SOURCES $TARGET", "Building $TARGET"),
            suffix=".hex"),
    ),
)

if not env.get("PIOFRAMEWORK"):
    env.Append(CPPDEFINES=["__AVR_%s__" % mcu.upper()])

elf = env.BuildProgram()
if "nobuild" in COMMAND_LINE_TARGETS:
    hexfile = join("$BUILD_DIR", "${PROGNAME}.hex")
else:
    hexfile = env.ElfToHex(join("$BUILD_DIR", "${PROGNAME}"), elf)
env.Depends(hexfile, "checkprogsize")

AlwaysBuild(env.Alias("size", elf, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE")))

# Upload with avrdude over the board's bootloader (Uno/Nano: arduino, Mega: wiring)
env.Replace(
    UPLOADER="avrdude",
    UPLOADERFLAGS=["-p", mcu, "-c", "$UPLOAD_PROTOCOL", "-P", '"$UPLOAD_PORT"',
                   "-b", "$UPLOAD_SPEED", "-D"],
    UPLOADCMD="$UPLOADER $UPLOADERFLAGS -U flash:w:$SOURCES:i",
    UPLOAD_PROTOCOL=board.get("upload.protocol", "arduino"),
    UPLOAD_SPEED=board.get("upload.speed", 115200),
)
upload = env.Alias("upload", hexfile, [
    env.VerboseAction(env.AutodetectUploadPort, "Looking for upload port..."),
    env.VerboseAction("$UPLOADCMD", "Uploading $SOURCE"),
])
AlwaysBuild(upload)

Default([hexfile])
