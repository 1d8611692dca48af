"""Which of a detector's classes is the pick target and which are obstacles, read from its names.

The runtime never assumes a class index: the target is the class named
``PickingConfig.target_class`` ("ripe" by default) among the model's class names (its ONNX
metadata), every class named in ``PickingConfig.obstacle_classes`` ("unripe") is an obstacle,
and a model with a class that is neither, no target class, or a name twice is refused. A
detector exported with the names ``unripe, ripe`` therefore picks class 1. Names compare
without case and surrounding blanks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from strawpick.constants import OBSTACLE_CLASSES, TARGET_CLASS
from strawpick.errors import StrawpickError

__all__ = ["OBSTACLE_CLASSES", "TARGET_CLASS", "ClassRoles", "ClassRolesError", "class_roles"]


class ClassRolesError(StrawpickError, ValueError):
    """A model whose class names cannot be mapped to the target and the obstacles."""


@dataclass(frozen=True)
class ClassRoles:
    """names: the model's class names, in index order. target: the index picked (tracked, the
    runtime's "ripe"). obstacles: every other index (the runtime's "unripe")."""

    names: tuple[str, ...]
    target: int
    obstacles: tuple[int, ...]

    @property
    def target_name(self) -> str:
        return self.names[self.target]

    def describe(self) -> str:
        """One line: ``picks class 1 'ripe'; obstacles: class 0 'unripe'``."""
        others = ", ".join(f"class {i} {self.names[i]!r}" for i in self.obstacles) or "none"
        return f"picks class {self.target} {self.target_name!r}; obstacles: {others}"


def _norm(name: str) -> str:
    return str(name).strip().lower()


def class_roles(
    names: Sequence[str],
    target: str = TARGET_CLASS,
    obstacles: Sequence[str] = OBSTACLE_CLASSES,
    source: str = "the model",
) -> ClassRoles:
    """The roles of the classes ``names`` (a model's, in index order); ``source`` names the
    model in the messages. Raises :class:`ClassRolesError` unless exactly one class is
    ``target`` and every other class is one of ``obstacles``."""
    names = tuple(str(n) for n in names)
    keys = [_norm(n) for n in names]
    want, avoid = _norm(target), {_norm(o) for o in obstacles}
    hint = "(set PickingConfig.target_class / obstacle_classes to the model's names)"
    if not names:
        raise ClassRolesError(f"{source}: has no class names; cannot tell which class to pick")
    if want in avoid:
        raise ClassRolesError(f"class {target!r} is both the target and an obstacle {hint}")
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ClassRolesError(f"{source}: class names {twice} appear more than once in {names}")
    if want not in keys:
        raise ClassRolesError(
            f"{source}: no class is named {target!r} (the target) among {list(names)} {hint}"
        )
    unknown = [
        f"{i} {n!r}"
        for i, (n, k) in enumerate(zip(names, keys, strict=True))
        if k != want and k not in avoid
    ]
    if unknown:
        raise ClassRolesError(
            f"{source}: class {', '.join(unknown)} is neither the target {target!r} nor an "
            f"obstacle {tuple(obstacles)} {hint}"
        )
    index = keys.index(want)
    return ClassRoles(names, index, tuple(i for i in range(len(names)) if i != index))
