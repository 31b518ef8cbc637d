"""TerreSoRo navigation stack: the host side.

Layers (imports point one way only):
  cli -> loop, gaits, sim -> plan, link, localize
The three ground floors (plan, link, localize) import nothing above them and not each other.
"""

__version__ = "0.1.0"
