import SCons.Script  # SCons 4.11.1 from PyPI, installed in the venv that runs PlatformIO
SCons.Script.main()
