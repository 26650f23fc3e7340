"""Output folders: made when missing, with an error that names the folder when they cannot be.

The one place where a command or an application creates the folder it writes into (figures, a reproduction,
a sweep's cases, a replay's figures), so that every one of them reports a file in the way, a folder it cannot
create or one it cannot write to in the same words, as its own error class (the caller's layer).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from handplan.exceptions import HandplanError


def output_folder(folder: str | os.PathLike, error: type[HandplanError], what: str = "output",
                  subfolders: Sequence[str] = (), label: str | None = None) -> Path:
    """``folder``, created (with ``subfolders`` in it) when missing.

    Args:
        folder: The folder.
        error: The error class raised, the caller's (``PlotError``, ``OutputError``...).
        what: What the folder is for, in the message (``"figures"``: "a folder for the figures").
        subfolders: Folders to create in it.
        label: How the message names the folder (default: its path), e.g. ``"-o out"``.

    Raises:
        error: When ``folder`` is a file, or it (or a subfolder) cannot be created or written to.
    """
    root = Path(folder)
    name = label or str(root)
    if root.exists() and not root.is_dir():
        raise error(f"{name}: exists and is not a folder; give a folder for the {what}")
    try:
        root.mkdir(parents=True, exist_ok=True)
        for sub in subfolders:
            (root / sub).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise error(f"{name}: cannot create the folder for the {what} ({err.strerror or err})") from None
    if not os.access(root, os.W_OK | os.X_OK):
        raise error(f"{name}: the folder for the {what} is not writable")
    return root


__all__ = ["output_folder"]
