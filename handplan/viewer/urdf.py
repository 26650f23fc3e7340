"""Which URDF draws a plan's hand, and where its meshes may be read from.

A plan is data from anywhere: its URDF's ``package://`` meshes are read only from the URDF's folder and
declared package folders (:mod:`handplan.model.urdf_safety`), and the package folders a plan names in its own
``meta`` count only when they lie beside the result file or the URDF (:func:`trusted_package_dirs`).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

from handplan.exceptions import HandplanError
from handplan.viewer.base import ViewerError


def package_dirs_for(urdf_path: str | os.PathLike, extra: Sequence[str] = ()) -> list[str]:
    """The declared package folders of a URDF's ``package://`` mesh paths: ``extra``, the
    example-robot-data share folder (when installed) and ``ROS_PACKAGE_PATH``. A folder above the URDF
    named like the package is its package folder too (``package://PKG/...`` with the URDF in
    ``.../PKG/urdf/``). Meshes are read only from inside these, or the URDF's folder
    (:func:`handplan.model.urdf_safety.resolve_mesh`)."""
    dirs = [str(Path(e)) for e in extra]
    try:
        from handplan.model.catalogue import example_robot_data_dir
        dirs.append(str(example_robot_data_dir().parent))
    except Exception:  # noqa: BLE001 - the defaults are a convenience (the hands extra may be missing)
        pass
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    return list(dict.fromkeys(dirs))


def meta_package_dirs(meta: dict) -> list[str]:
    """Package folders a plan names: ``meta.urdf.package_dirs`` or ``meta.scenario.hand.package_dirs``."""
    out = []
    urdf = meta.get("urdf")
    if isinstance(urdf, dict):
        out += list(urdf.get("package_dirs") or [])
    hand = (meta.get("scenario") or {}).get("hand")
    if isinstance(hand, dict):
        out += list(hand.get("package_dirs") or [])
    return [str(d) for d in out if isinstance(d, (str, os.PathLike))]


def resolve_urdf(meta: dict, result_path: str | os.PathLike | None = None) -> Path:
    """The URDF of a plan: ``meta["urdf"]["path"]`` (absolute, or relative to the result file), else a
    URDF of the same name shipped with handplan. Warns when its sha256 differs from the plan's.

    Raises:
        ViewerError: If no such file exists.
    """
    info = meta.get("urdf") or {}
    raw = info.get("path") if isinstance(info, dict) else info
    if not raw:
        raise ViewerError("the plan's meta has no urdf.path: cannot draw the hand")
    if str(raw).startswith("package://"):
        from handplan.model import catalogue as hands
        try:
            raw = str(hands.resolve_package_uri(str(raw), meta_package_dirs(meta)))
        except (AttributeError, HandplanError) as err:
            raise ViewerError(f"cannot find the plan's URDF {raw}: {err}") from None
    candidates = [Path(raw)]
    if not Path(raw).is_absolute() and result_path is not None:
        candidates.insert(0, Path(result_path).resolve().parent / raw)
    try:
        from handplan.model.catalogue import urdf_dir
        candidates.append(urdf_dir() / Path(raw).name)
    except HandplanError:
        pass
    for c in candidates:
        if c.is_file():
            want = info.get("sha256") if isinstance(info, dict) else None
            if want and hashlib.sha256(c.read_bytes()).hexdigest() != want:
                warnings.warn(f"URDF {c} differs from the one the plan was made with (sha256 mismatch): the hand "
                              "may be drawn wrongly", stacklevel=2)
            return c.resolve()
    raise ViewerError(f"the plan's URDF {raw} was not found (looked in: {', '.join(str(c) for c in candidates)})")


def trusted_package_dirs(meta: dict, result_path: str | os.PathLike | None, urdf: str | os.PathLike) -> list[str]:
    """The package folders a plan's ``meta`` names (:func:`meta_package_dirs`) that lie inside the result
    file's folder or the URDF's: a plan is data from anywhere, and may not open the rest of the disk to
    its URDF's meshes (the others are ignored)."""
    bases = [Path(urdf).resolve().parent] + ([Path(result_path).resolve().parent] if result_path else [])
    out = []
    for d in meta_package_dirs(meta):
        real = Path(os.path.realpath(d))
        if any(real == b or b in real.parents for b in bases):
            out.append(str(real))
    return out


__all__ = ["meta_package_dirs", "package_dirs_for", "resolve_urdf", "trusted_package_dirs"]
