"""``strawpick sim eval --suite all`` runs every bundled suite but smoke, each into its folder."""

import json

from strawpick.cli import main
from strawpick.sim_eval.suites import available_suites


def test_all_suites_one_command(tmp_path):
    status = main(
        [
            "sim",
            "eval",
            "--suite",
            "all",
            "--methods",
            "direct",
            "--episodes",
            "1",
            "--no-figures",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    assert status == 0
    expected = sorted(name for name in available_suites() if name != "smoke")
    assert sorted(p.name for p in tmp_path.iterdir()) == expected
    for name in expected:
        report = json.loads((tmp_path / name / "report.json").read_text())
        assert report  # a validated report per suite
        lines = (tmp_path / name / "episodes.jsonl").read_text().splitlines()
        assert len(lines) == 1
