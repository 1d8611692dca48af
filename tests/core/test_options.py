"""Options generated from config dataclasses: defaults and help come from the fields."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from strawpick.cli import COMMANDS, _load, build_parser
from strawpick.config import spec
from strawpick.options import add_options, values_of


@dataclass(frozen=True)
class Example:
    rate: float = spec(0.25, unit="m", lo=0.0, help="how far")
    count: int = spec(3, help="how many (100% of them)")
    mode: Literal["fast", "exact"] = "exact"
    out: Path | None = None
    sizes: tuple[int, ...] = (1, 2)
    verbose: bool = False
    check: bool = spec(True, help="check the result")
    required: str = dataclasses.field(default="x")


NAMES = tuple(f.name for f in dataclasses.fields(Example))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="example")
    add_options(parser, Example, NAMES)
    return parser


def test_parsed_defaults_are_the_dataclass_defaults():
    assert Example(**values_of(_parser().parse_args([]), NAMES)) == Example()


def test_every_kind_of_field_parses_into_the_config():
    argv = "--rate 0.5 --count 7 --mode fast --out o.txt --sizes 4 5 6 --verbose --no-check"
    parsed = Example(**values_of(_parser().parse_args(argv.split()), NAMES))
    assert parsed == Example(0.5, 7, "fast", Path("o.txt"), (4, 5, 6), True, False)


def test_help_shows_each_fields_help_unit_and_default():
    text = " ".join(_parser().format_help().split())
    assert "--rate RATE how far [m] (default: 0.25)" in text
    assert "--count COUNT how many (100% of them) (default: 3)" in text
    assert "--mode {fast,exact} (default: exact)" in text
    assert "--sizes SIZES [SIZES ...] (default: 1 2)" in text
    assert "--no-check check the result (default: on; this flag turns it off)" in text
    assert "--verbose (default: off)" in text


def test_a_wrong_value_or_field_is_refused():
    with pytest.raises(SystemExit):
        _parser().parse_args(["--mode", "slow"])
    with pytest.raises(KeyError, match="Example has no field 'speed'"):
        add_options(argparse.ArgumentParser(), Example, ("speed",))


def _command_parser(path: tuple[str, ...]) -> argparse.ArgumentParser:
    entry = next(e for e in COMMANDS if e.path == path)
    return build_parser(entry, _load(entry))


def test_data_synth_options_come_from_synth_config():
    from strawpick.sim_eval.synth import SynthConfig
    from strawpick.sim_eval.synth_cli import OPTIONS

    parser = _command_parser(("data", "synth"))
    args = parser.parse_args(["--out", "d"])
    assert SynthConfig(**values_of(args, OPTIONS)) == SynthConfig()
    text = " ".join(parser.format_help().split())
    default = SynthConfig()
    assert f"--images IMAGES detection images (default: {default.images})" in text
    assert f"(default: {default.visibility_threshold})" in text
    assert "--no-reid" in text and "--masks" in text
    changed = parser.parse_args(["--out", "d", "--images", "7", "--no-reid"])
    assert SynthConfig(**values_of(changed, OPTIONS)) == SynthConfig(images=7, reid=False)


def test_plan_method_comes_from_picking_config():
    from strawpick.runtime.picking_config import METHODS, PickingConfig

    parser = _command_parser(("plan",))
    assert parser.parse_args(["scene.json"]).method == PickingConfig().method
    text = " ".join(parser.format_help().split())
    assert f"picking policy (default: {PickingConfig().method})" in text
    assert "{" + ",".join(METHODS) + "}" in text


def _option_defaults_follow(parser: argparse.ArgumentParser, cls: type, names) -> None:
    """Each option's help shows its field's default, and its parsed default is the field's
    (or None: not given, the field's default applies)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    actions = {a.dest: a for a in parser._actions}
    for name in names:
        default, action = fields[name].default, actions[name]
        assert action.default in (None, default), name
        if default is not None and not isinstance(default, bool):
            shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
            assert action.help is not None and f"(default: {shown})" in action.help, name
        if fields[name].metadata.get("help"):
            assert fields[name].metadata["help"].replace("%", "%%") in (action.help or ""), name


def test_demo_options_come_from_demo_config(tmp_path: Path):
    from strawpick.pipelines.demo import FLAGS, DemoConfig, demo_config

    parser = _command_parser(("demo",))
    _option_defaults_follow(parser, DemoConfig, ("out", *FLAGS))
    assert demo_config(parser.parse_args([])) == DemoConfig()
    argv = ["--conf", "0.5", "--from-scratch", "--quiet", "--no-shipped", "--seed", "4"]
    want = DemoConfig(conf_threshold=0.5, from_shipped=False, progress=False, shipped=False, seed=4)
    assert demo_config(parser.parse_args(argv)) == want
    # a flag not given keeps the --config file's value; one given wins over it
    (tmp_path / "demo.yaml").write_text("seed: 9\nworkers: 3\nfigures: false\n")
    argv = ["--config", str(tmp_path / "demo.yaml"), "--workers", "2"]
    assert demo_config(parser.parse_args(argv)) == DemoConfig(seed=9, workers=2, figures=False)


def test_train_and_eval_detector_options_come_from_their_configs():
    from strawpick.config import overlay
    from strawpick.train.cli import EVAL_OPTIONS, TRAIN_FLAGS, TRAIN_GIVEN
    from strawpick.train.detector.config import EvalConfig, TrainConfig

    required = ["--cfg", "c.cfg", "--data", "d"]
    parser = _command_parser(("train", "detector"))
    _option_defaults_follow(parser, TrainConfig, (*TRAIN_FLAGS, *TRAIN_GIVEN))
    values = values_of(parser.parse_args(required), (*TRAIN_FLAGS, *TRAIN_GIVEN))
    built = TrainConfig(cfg=Path("c.cfg"), data=Path("d"), **overlay({}, values))
    assert built == TrainConfig(cfg=Path("c.cfg"), data=Path("d"))
    assert parser.parse_args([*required, "--resume"]).resume is True
    with pytest.raises(SystemExit):  # still one or the other
        parser.parse_args([*required, "--epochs", "2", "--max-batches", "3"])

    parser = _command_parser(("eval", "detector"))
    _option_defaults_follow(parser, EvalConfig, EVAL_OPTIONS)
    args = parser.parse_args([*required, "--weights", "w.pt"])
    built_eval = EvalConfig(Path("c.cfg"), Path("w.pt"), Path("d"), **values_of(args, EVAL_OPTIONS))
    assert built_eval == EvalConfig(Path("c.cfg"), Path("w.pt"), Path("d"))


def test_eval_tracker_options_come_from_tracking_eval_config():
    from strawpick.config import from_mapping, overlay
    from strawpick.sim_eval.tracking_cli import OPTIONS
    from strawpick.sim_eval.tracking_eval import TrackingEvalConfig

    parser = _command_parser(("eval", "tracker"))
    _option_defaults_follow(parser, TrackingEvalConfig, OPTIONS)
    values = {"sequences": "s", **values_of(parser.parse_args(["--sequences", "s"]), OPTIONS)}
    built = from_mapping(TrackingEvalConfig, overlay({}, values), "test")
    assert built == TrackingEvalConfig(sequences=Path("s"))
    args = parser.parse_args(["--sequences", "s", "--classes", "1", "2", "--no-plots"])
    assert values_of(args, OPTIONS)["classes"] == (1, 2) and args.plots is False
    with pytest.raises(SystemExit):
        parser.parse_args(["--sequences", "s", "--detections", "gt"])


def test_calibration_board_options_come_from_board_config():
    from strawpick.runtime.calibrate_cli import BOARD_OPTIONS, _board
    from strawpick.runtime.charuco import BoardConfig

    for path in (("calibrate", "board"), ("calibrate", "record")):
        parser = _command_parser(path)
        _option_defaults_follow(parser, BoardConfig, BOARD_OPTIONS)
        argv = [] if path[1] == "board" else ["dir", "--robot", "m:f"]
        assert _board(parser.parse_args(argv)) == BoardConfig()
        changed = parser.parse_args([*argv, "--square", "0.03", "--marker", "0.02"])
        assert _board(changed) == BoardConfig(square_length=0.03, marker_length=0.02)


def test_a_renamed_or_optional_option():
    parser = argparse.ArgumentParser()
    add_options(parser, Example, ("rate", "check"), flags={"rate": "--r"}, given_only=True)
    assert vars(parser.parse_args([])) == {"rate": None, "check": None}
    assert vars(parser.parse_args(["--r", "2", "--no-check"])) == {"rate": 2.0, "check": False}
    assert "--r R how far [m] (default: 0.25)" in " ".join(parser.format_help().split())
    with pytest.raises(KeyError, match="Example has no field 'speed'"):
        add_options(argparse.ArgumentParser(), Example, ("rate",), flags={"speed": "--s"})


def test_train_reid_options_come_from_reid_train_config(tmp_path: Path):
    import subprocess
    import sys

    from strawpick.config import from_mapping, overlay
    from strawpick.train.reid.config import ReidTrainConfig
    from strawpick.train.reid_cli import OPTIONS

    parser = _command_parser(("train", "reid"))
    _option_defaults_follow(parser, ReidTrainConfig, OPTIONS)
    values = {"data": "d", **values_of(parser.parse_args(["--data", "d"]), OPTIONS)}
    assert from_mapping(ReidTrainConfig, overlay({}, values), "t") == ReidTrainConfig(Path("d"))
    args = parser.parse_args(["--data", "d", "--p", "6", "--k", "3", "--no-progress"])
    assert (args.identities_per_batch, args.crops_per_identity, args.progress) == (6, 3, False)
    # the options are read without torch: the config lives apart from the trainer
    code = "import sys, strawpick.train.reid_cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_train_embedding_head_options_come_from_its_configs():
    import subprocess
    import sys

    from strawpick.config import from_mapping, overlay
    from strawpick.models.embedding_head_config import EmbeddingHeadConfig
    from strawpick.pipelines.embedding_head_cli import HEAD_OPTIONS, OPTIONS
    from strawpick.train.embedding.config import EmbeddingTrainConfig

    parser = _command_parser(("train", "embedding-head"))
    _option_defaults_follow(parser, EmbeddingTrainConfig, OPTIONS)
    _option_defaults_follow(parser, EmbeddingHeadConfig, HEAD_OPTIONS)
    paths = {"detector": "d.onnx", "weights": "w", "sequences": "s", "val_sequences": "v"}
    required = [x for k, v in paths.items() for x in ("--" + k.replace("_", "-"), v)]
    args = parser.parse_args(required)
    assert set(values_of(args, (*OPTIONS, *HEAD_OPTIONS)).values()) == {None}  # all from files
    built = from_mapping(EmbeddingTrainConfig, overlay(paths, values_of(args, OPTIONS)), "t")
    assert built == EmbeddingTrainConfig(**{k: Path(v) for k, v in paths.items()})
    args = parser.parse_args([*required, "--pool", "2", "--model-version", "3", "--no-progress"])
    assert (args.pool, args.model_version, args.progress) == (2, "3", False)
    code = "import sys, strawpick.pipelines.embedding_head_cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_export_onnx_options_come_from_detector_export_config():
    import subprocess
    import sys

    from strawpick.export.cli import EXPORT_OPTIONS
    from strawpick.export.config import DetectorExportConfig

    parser = _command_parser(("export", "onnx"))
    _option_defaults_follow(parser, DetectorExportConfig, EXPORT_OPTIONS)
    args = parser.parse_args(["detector", "--out", "d.onnx"])
    assert DetectorExportConfig(**values_of(args, EXPORT_OPTIONS)) == DetectorExportConfig()
    args = parser.parse_args(["detector", "--out", "d.onnx", "--batch", "4", "--resize", "resize"])
    assert (args.batch_size, args.resize) == (4, "resize")
    code = "import sys, strawpick.export.cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
