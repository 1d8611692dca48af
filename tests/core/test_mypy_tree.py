"""The package layout .ci/mypy.py type-checks: the folders where the install puts them."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("ci_mypy", ROOT / ".ci" / "mypy.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_installed_package_is_in_the_tree_at_its_import_path(tmp_path: Path) -> None:
    top = _script().link_tree(tmp_path)
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    for package in config["tool"]["setuptools"]["packages"]:
        folder = tmp_path / package.replace(".", "/")
        assert (folder / "__init__.py").is_file(), package
    assert (top / "runtime" / "records.py").resolve() == ROOT / "runtime" / "records.py"
    assert (top / "options.py").resolve() == ROOT / "strawpick" / "options.py"
    assert (top / "sim_eval" / "world.py").resolve() == ROOT / "sim_eval" / "world.py"


def test_the_tree_is_remade_without_stale_links(tmp_path: Path) -> None:
    script = _script()
    top = script.link_tree(tmp_path)
    links = sorted(p.name for p in top.iterdir())
    (top / "gone.py").symlink_to(tmp_path / "nowhere.py")
    assert sorted(p.name for p in script.link_tree(tmp_path).iterdir()) == links
    assert "gone.py" not in links and {"runtime", "sim_eval", "cli.py"} <= set(links)
