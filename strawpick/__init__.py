"""strawpick: the vision and picking stack of a strawberry-harvesting robot.

The core package holds what every layer shares: value types, geometry, config loading and the
CLI entry point. It imports only the standard library and numpy, and does nothing at import.
"""

__version__ = "0.1.0"

#: Detector class names, in class-index order (the project's 2-class cfgs).
CLASS_NAMES: tuple[str, ...] = ("ripe", "unripe")
