"""MOTChallenge reader and writer: round trips, missing columns, errors naming file and line."""

import numpy as np
import pytest

from strawpick.datasets.mot import (
    MotFormatError,
    MotWriter,
    list_sequences,
    read_frame,
    read_mot_txt,
    read_seqinfo,
)
from strawpick.types import Detections


def test_writer_round_trip(tmp_path):
    image = np.zeros((48, 64, 3), np.uint8)
    image[..., 0] = 200
    boxes = np.array([[10.0, 5.0, 30.0, 25.0], [40.0, 10.0, 60.0, 40.0]])
    with MotWriter(tmp_path, "seq-a", frame_rate=22, width=64, height=48) as w:
        for f in range(3):
            w.add_frame(
                image,
                gt_ids=np.array([3, 9]),
                gt_boxes_xyxy=boxes + f,
                gt_classes=np.array([0, 1]),
                gt_visibility=np.array([1.0, 0.25]),
                detections=Detections(
                    (boxes[:1] + f).astype(np.float32),
                    np.array([0.8], np.float32),
                    np.zeros(1, np.int64),
                ),
            )
    seq = tmp_path / "seq-a"
    info = read_seqinfo(seq)
    assert (info.name, info.length, info.width, info.height, info.frame_rate) == (
        "seq-a",
        3,
        64,
        48,
        22.0,
    )
    gt = read_mot_txt(seq / "gt" / "gt.txt")
    assert len(gt) == 6
    np.testing.assert_allclose(gt.at_frame(2).boxes_xyxy, boxes + 1)
    assert gt.classes.tolist() == [1, 2] * 3 and gt.visibility.tolist() == [1.0, 0.25] * 3
    det = read_mot_txt(seq / "det" / "det.txt")
    assert det.ids.tolist() == [-1] * 3 and det.conf.tolist() == pytest.approx([0.8] * 3)
    assert read_frame(seq, info, 1)[0, 0].tolist() == pytest.approx([200, 0, 0], abs=3)
    assert list_sequences(tmp_path) == [seq]


def test_short_rows_get_defaults(tmp_path):
    p = tmp_path / "res.txt"
    p.write_text("1, 4, 10, 20, 30, 40\n2,4,11,20,30,40,0.5\n")
    rows = read_mot_txt(p)
    assert rows.conf.tolist() == [1.0, 0.5] and rows.classes.tolist() == [-1, -1]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,2,3\n", "res.txt:1: expected at least 6"),
        ("1,1,0,0,1,1\n1,x,0,0,1,1\n", "res.txt:2: not a number"),
        ("1,1,0,0,-1,1\n", "res.txt:1: negative size"),
    ],
)
def test_errors_name_file_and_line(tmp_path, text, message):
    (tmp_path / "res.txt").write_text(text)
    with pytest.raises(MotFormatError, match=message):
        read_mot_txt(tmp_path / "res.txt")


def test_missing_seqinfo_and_keys(tmp_path):
    with pytest.raises(MotFormatError, match="no seqinfo.ini"):
        read_seqinfo(tmp_path)
    (tmp_path / "seqinfo.ini").write_text("[Sequence]\nname=x\nframeRate=30\n")
    with pytest.raises(MotFormatError, match="missing key seqLength"):
        read_seqinfo(tmp_path)
    with pytest.raises(MotFormatError, match="no MOTChallenge sequence"):
        list_sequences(tmp_path / "nothing")
