"""A watch over the perception loop's first frames: a model that sees nothing says so.

A detector that is untrained, collapsed, or given the wrong input size reports "0 berries" on
every frame without an error; :class:`EmptyWatch` turns the first ``frames`` empty snapshots
into one warning naming the likely causes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

EMPTY_FRAMES = 30  # one second of the D435 at 30 FPS


@dataclass
class EmptyWatch:
    """Counts frames and berries; :meth:`update` returns the warning once, at frame ``frames``
    when none of the frames so far held a berry."""

    frames: int = EMPTY_FRAMES
    seen: int = 0
    with_berries: int = 0
    warned: bool = field(default=False, repr=False)

    def update(self, n_berries: int) -> str | None:
        self.seen += 1
        self.with_berries += n_berries > 0
        if self.warned or self.seen < self.frames or self.with_berries:
            return None
        self.warned = True
        return (
            f"no berry detected in the first {self.seen} frames: check the detector (run "
            "`strawpick eval detector` on the team's images), its confidence threshold "
            "(perception.yaml detector.conf_threshold, obstacle_threshold), the camera's view "
            "and the lighting"
        )

    def summary(self) -> str:
        return f"{self.seen} frames, {self.with_berries} with berries"
