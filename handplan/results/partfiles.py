"""The temporary ``.part`` files of atomic writes, and the removal of those a killed run left.

A result is written to ``.<stem>~<host>~<pid>~<random>.npz.part`` in the target's folder, then renamed
over the target (:func:`handplan.results.write_result`). A run killed in between (SIGKILL, a power cut)
leaves its ``.part`` file behind; the next write to the same target removes every ``.part`` file of that
target whose writer is gone: written on this host by a process that no longer exists, or named in the
older ``.<stem>-<random>.npz.part`` form (handplan 0.1, no writer recorded). A ``.part`` file of a writer
still running, or of another host (a shared folder), is left alone.
"""

from __future__ import annotations

import os
import re
import socket
from pathlib import Path

SUFFIX = ".npz.part"
_SEP = "~"


def _host() -> str:
    """This host's name, without the separator (safe in a file name)."""
    name = socket.gethostname() or "localhost"
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def part_prefix(target: Path) -> str:
    """The ``mkstemp`` prefix of this process's ``.part`` files for ``target``."""
    return f".{target.stem}{_SEP}{_host()}{_SEP}{os.getpid()}{_SEP}"


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    except OSError:
        return True
    return True


def stale_parts(target: Path) -> list[Path]:
    """The ``.part`` files of ``target`` whose writer is gone (see the module docstring)."""
    target = Path(target)
    folder = target.parent
    stem = target.stem
    old = re.compile(r"^\." + re.escape(stem) + r"-[A-Za-z0-9_]{8}" + re.escape(SUFFIX) + r"$")
    new_prefix = f".{stem}{_SEP}"
    host = _host()
    out = []
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    for name in names:
        if not name.endswith(SUFFIX):
            continue
        if old.match(name):
            out.append(folder / name)
            continue
        if not name.startswith(new_prefix):
            continue
        parts = name[len(new_prefix):-len(SUFFIX)].rsplit(_SEP, 2)
        if len(parts) != 3 or parts[0] != host or not parts[1].isdigit():
            continue
        if not _alive(int(parts[1])):
            out.append(folder / name)
    return out


def remove_stale_parts(target: Path) -> list[Path]:
    """Remove the stale ``.part`` files of ``target``; returns those removed (a file another process
    removed first, or one that cannot be removed, is skipped)."""
    removed = []
    for p in stale_parts(target):
        try:
            p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


__all__ = ["SUFFIX", "part_prefix", "remove_stale_parts", "stale_parts"]
