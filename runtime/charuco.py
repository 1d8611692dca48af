"""The ChArUco calibration board: its definition, a printable image, detection and pose.

One :class:`BoardConfig` defines the board that is printed (``strawpick calibrate board``),
rendered on the simulated gripper (``strawpick.sim_eval.calib_board``) and detected in camera
images, so the three cannot disagree. The default is 5 x 4 squares of 20 mm (a 100 x 80 mm
board, small enough to mount beside the ring gripper) with 15 mm ArUco markers of the 4x4
dictionary (50 ids), whose bits are then 2.5 mm: about 3 px each at 0.4 m on the D435.

The board frame is OpenCV's: origin at the board's top-left outer corner as printed (the
corner of the top-left chessboard square), x to the right, y down, z into the board (away
from a viewer who faces the printed side); metres. ChArUco corners are the inner chessboard
corners, ``(squares_x - 1) * (squares_y - 1)`` of them, ids row by row.

Pixel conventions: :class:`strawpick.geometry.Intrinsics` puts pixel centres at integer + 0.5,
OpenCV at integers; :func:`opencv_matrix` converts, and every image point here is in OpenCV's
convention.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from strawpick.config import check_range, spec
from strawpick.errors import StrawpickError
from strawpick.geometry import Intrinsics, make_transform

#: the ArUco dictionaries a board may use (name in configs -> OpenCV constant)
DICTIONARIES = {
    "4x4_50": cv2.aruco.DICT_4X4_50,
    "4x4_100": cv2.aruco.DICT_4X4_100,
    "5x5_50": cv2.aruco.DICT_5X5_50,
    "5x5_100": cv2.aruco.DICT_5X5_100,
    "6x6_50": cv2.aruco.DICT_6X6_50,
}
MIN_CORNERS = 6  # fewer ChArUco corners than this give no reliable board pose


class BoardError(StrawpickError, ValueError):
    """A board that cannot be built, or an image in which it cannot be measured."""


@dataclass(frozen=True)
class BoardConfig:
    """A ChArUco board: ``squares_x`` x ``squares_y`` squares of ``square_length`` metres, an
    ArUco marker of ``marker_length`` in each white square."""

    squares_x: int = spec(5, lo=3, hi=20)
    squares_y: int = spec(4, lo=3, hi=20)
    square_length: float = spec(0.020, unit="m", lo=0.004, hi=0.2, help="square side")
    marker_length: float = spec(0.015, unit="m", lo=0.003, hi=0.2, help="ArUco marker side")
    dictionary: str = spec("4x4_50", help="ArUco dictionary")

    def __post_init__(self) -> None:
        check_range(self)
        if self.dictionary not in DICTIONARIES:
            raise BoardError(
                f"BoardConfig.dictionary {self.dictionary!r} is not one of "
                f"{', '.join(DICTIONARIES)}"
            )
        if not self.marker_length < self.square_length:
            raise BoardError(
                f"BoardConfig.marker_length {self.marker_length} m must be below square_length "
                f"{self.square_length} m"
            )
        markers = self.squares_x * self.squares_y // 2
        size = _dictionary_size(self.dictionary)
        if markers > size:
            raise BoardError(
                f"BoardConfig: {markers} markers do not fit the {self.dictionary} dictionary "
                f"({size} ids)"
            )

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the printed pattern, metres."""
        return self.squares_x * self.square_length, self.squares_y * self.square_length

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)


def _dictionary_size(name: str) -> int:
    return int(name.split("_")[1])


def charuco_board(cfg: BoardConfig) -> cv2.aruco.CharucoBoard:
    dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[cfg.dictionary])
    return cv2.aruco.CharucoBoard(
        (cfg.squares_x, cfg.squares_y), cfg.square_length, cfg.marker_length, dictionary
    )


def corner_points(cfg: BoardConfig) -> np.ndarray:
    """(n_corners, 3) ChArUco corner positions in the board frame, metres, by id."""
    return np.asarray(charuco_board(cfg).getChessboardCorners(), dtype=np.float64)


def board_cells(cfg: BoardConfig, cells_per_square: int) -> np.ndarray:
    """(squares_y * k, squares_x * k) uint8 image of the pattern, one pixel per cell of
    side square_length / k (0 black, 255 white), no margin. ``k`` must put the marker's
    edges on the cell grid (checked), so the image is exact, not resampled."""
    k = cells_per_square
    offset = (cfg.square_length - cfg.marker_length) / 2 / cfg.square_length * k
    if abs(offset - round(offset)) > 1e-6:
        raise BoardError(
            f"board_cells: {k} cells per square do not put the {cfg.marker_length} m markers "
            f"of {cfg.square_length} m squares on the cell grid"
        )
    shape = (cfg.squares_x * k, cfg.squares_y * k)
    return charuco_board(cfg).generateImage(shape, marginSize=0, borderBits=1)


def board_image(cfg: BoardConfig, dpi: float = 300.0, margin: float = 0.01) -> np.ndarray:
    """(H, W) uint8 printable image of the board at ``dpi`` with a white ``margin`` (m)."""
    px_per_m = dpi / 0.0254
    width, height = cfg.size
    shape = (int(round(width * px_per_m)), int(round(height * px_per_m)))
    image = charuco_board(cfg).generateImage(shape, marginSize=0, borderBits=1)
    pad = int(round(margin * px_per_m))
    return cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def write_png_with_dpi(image: np.ndarray, path: str | Path, dpi: float) -> Path:
    """Write a PNG whose pHYs chunk says ``dpi``, so that printing at 100% gives true size."""
    path = Path(path)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise BoardError(f"{path}: PNG encoding failed")
    data = encoded.tobytes()
    ppm = int(round(dpi / 0.0254))
    body = b"pHYs" + struct.pack(">IIB", ppm, ppm, 1)
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
    ihdr_end = 8 + 4 + 4 + 13 + 4  # signature, IHDR length, type, data, CRC
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data[:ihdr_end] + chunk + data[ihdr_end:])
    return path


def opencv_matrix(intr: Intrinsics) -> np.ndarray:
    """(3, 3) camera matrix in OpenCV's pixel convention (pixel centres on integers)."""
    k = intr.matrix.copy()
    k[0, 2] -= 0.5
    k[1, 2] -= 0.5
    return k


@dataclass(frozen=True)
class BoardView:
    """The board seen in one image. ids: (M,) int ChArUco corner ids; image_points: (M, 2)
    OpenCV pixels; object_points: (M, 3) board frame, metres; board_to_camera: (4, 4) the
    board's pose from PnP (board frame -> camera optical frame); rms_px: PnP reprojection."""

    ids: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray
    board_to_camera: np.ndarray
    rms_px: float


def detect_board(color_rgb: np.ndarray, cfg: BoardConfig, intr: Intrinsics) -> BoardView | None:
    """Find the board in an (H, W, 3) uint8 RGB image and estimate its pose; None when fewer
    than :data:`MIN_CORNERS` corners are found (not seen, too small, blurred or occluded)."""
    board = charuco_board(cfg)
    gray = cv2.cvtColor(np.ascontiguousarray(color_rgb), cv2.COLOR_RGB2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # ChArUco refines its corners
    detector = cv2.aruco.CharucoDetector(board, cv2.aruco.CharucoParameters(), params)
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    # ChArUco corners are one (M, 1, 2) array; OpenCV's stub only types the markers' list
    obj, img = board.matchImagePoints(corners, ids)  # type: ignore[call-overload]
    obj = obj.reshape(-1, 3).astype(np.float64)
    img = img.reshape(-1, 2).astype(np.float64)
    if _collinear(obj):
        return None
    k, dist = opencv_matrix(intr), np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, axis=1))))
    pose = make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel())
    return BoardView(ids.ravel().astype(np.int64), img, obj, pose, rms)


def _collinear(points: np.ndarray) -> bool:
    """True when the (M, 3) planar points lie on one line (no pose from them)."""
    centred = points[:, :2] - points[:, :2].mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return bool(s[-1] < 1e-6)
