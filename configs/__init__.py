"""The project's YAML configs (training, runtime, gripper, simulation suites), as package data."""

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent


def config_path(name: str) -> Path:
    """The path of a bundled config, e.g. ``config_path("suites/smoke.yaml")``."""
    path = CONFIG_DIR / name
    if not path.is_file():
        known = sorted(str(p.relative_to(CONFIG_DIR)) for p in CONFIG_DIR.rglob("*.yaml"))
        raise FileNotFoundError(
            f"no bundled config {name!r} (bundled: {', '.join(known) or 'none'})"
        )
    return path
