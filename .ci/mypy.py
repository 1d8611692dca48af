"""mypy over the package as it is installed, so imports between the folders are checked.

pyproject's ``package-dir`` installs ``runtime/`` as ``strawpick.runtime``, ``sim_eval/`` as
``strawpick.sim_eval`` and so on. mypy cannot follow that mapping from the source folders: run
on them (``python -m mypy``, the files of ``[tool.mypy]``), every import of another folder
(``from strawpick.runtime.x import y``) is missing and, under ``ignore_missing_imports``, Any.
This script lays out the package as installed, ``build/mypy/strawpick/`` with links to the
folders, and runs mypy on it with ``[tool.mypy]``'s settings::

    .venv/bin/python .ci/mypy.py [mypy options]
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP = "strawpick"


def link_tree(out: Path, root: Path = ROOT) -> Path:
    """``out/strawpick``: the core package's files and one link per ``package-dir`` entry
    (``strawpick.runtime`` -> ``root/runtime``), as installed; remade on every call."""
    config = tomllib.loads((root / "pyproject.toml").read_text())
    folders: dict[str, str] = config["tool"]["setuptools"]["package-dir"]
    top = out / TOP
    if top.exists():
        for link in sorted(top.iterdir()):
            link.unlink()
        top.rmdir()
    top.mkdir(parents=True)
    for entry in sorted((root / folders[TOP]).iterdir()):
        if entry.name != "__pycache__":
            (top / entry.name).symlink_to(entry)
    for package, folder in folders.items():
        if package != TOP:
            (out / package.replace(".", "/")).symlink_to(root / folder)
    return top


def main(argv: list[str]) -> int:
    out = ROOT / "build" / "mypy"
    top = link_tree(out)
    command = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")]
    return subprocess.run([*command, *argv, TOP], cwd=top.parent).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
