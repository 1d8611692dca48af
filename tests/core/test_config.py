from dataclasses import dataclass, field
from typing import Literal

import pytest

from strawpick.config import ConfigError, check_range, from_mapping, load_yaml, save_yaml, spec


@dataclass(frozen=True)
class Gripper:
    r_gri: float = spec(0.0175, unit="m", lo=0.005, hi=0.1)

    def __post_init__(self):
        check_range(self)


@dataclass(frozen=True)
class Run:
    method: Literal["direct", "hybrid"] = "hybrid"
    episodes: int = 10
    gripper: Gripper = field(default_factory=Gripper)
    seeds: tuple[int, ...] = (0, 1)


def test_defaults_and_nested_values():
    run = from_mapping(Run, {"gripper": {"r_gri": 0.02}, "seeds": [3]})
    assert run.gripper.r_gri == 0.02 and run.seeds == (3,) and run.method == "hybrid"


def test_unknown_key_names_the_file_and_key():
    with pytest.raises(ConfigError, match=r"run.yaml: gripper: unknown key 'r_gripper'"):
        from_mapping(Run, {"gripper": {"r_gripper": 0.02}}, "run.yaml")


def test_millimetres_where_metres_expected_is_refused():
    with pytest.raises(ConfigError, match=r"r_gri = 17.5 is outside \[0.005, 0.1\] m"):
        from_mapping(Run, {"gripper": {"r_gri": 17.5}})


def test_wrong_type_and_literal():
    with pytest.raises(ConfigError, match="episodes: expected an integer"):
        from_mapping(Run, {"episodes": "ten"})
    with pytest.raises(ConfigError, match="method: 'zigzag' is not one of"):
        from_mapping(Run, {"method": "zigzag"})


def test_yaml_round_trip(tmp_path):
    run = Run(method="direct", episodes=3, gripper=Gripper(0.03), seeds=(5, 6))
    path = save_yaml(run, tmp_path / "run.yaml")
    assert load_yaml(Run, path) == run


def test_load_mapping_keeps_only_the_files_keys(tmp_path):
    from strawpick.config import load_mapping

    path = tmp_path / "partial.yaml"
    path.write_text("episodes: 4\n")
    # a partial file merges with flags, and the whole is validated afterwards
    merged = {**load_mapping(path), "method": "direct"}
    assert merged == {"episodes": 4, "method": "direct"}
    assert from_mapping(Run, merged).episodes == 4
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="partial.yaml: expected a mapping"):
        load_mapping(path)
    with pytest.raises(ConfigError, match="no such config file"):
        load_mapping(tmp_path / "missing.yaml")
