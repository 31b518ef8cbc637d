"""SCons build script of the offline 'native' platform: the host's GCC builds `program`."""
from SCons.Script import AlwaysBuild, Default, DefaultEnvironment  # pylint: disable=import-error

env = DefaultEnvironment()

# Keep the project's C/C++ flags: env.Tool() resets them.
cflags, cxxflags = env.get("CFLAGS", []), env.get("CXXFLAGS", [])
env.Tool("gcc")
env.Tool("g++")
env.Tool("gnulink")
env.Replace(SIZETOOL="size", SIZEPRINTCMD="$SIZETOOL $SOURCES")
env.Append(CFLAGS=cflags, CXXFLAGS=cxxflags)

program = env.BuildProgram()

AlwaysBuild(env.Alias("size", program, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE")))

Default([program])
