"""The machine and the libraries a benchmark ran with, and the BLAS thread limit it runs under."""

from __future__ import annotations

import ctypes
import datetime
import importlib.metadata
import os
import platform
import subprocess
import sys

#: Distributions whose versions the report states.
PACKAGES = ("handplan", "numpy", "scipy", "pin", "proxsuite", "qpsolvers", "daqp", "quadprog", "osqp", "clarabel",
            "piqp", "highspy", "cvxopt", "ecos", "qpalm", "scs", "casadi", "matplotlib")

_THREAD_SYMBOLS = ("openblas_set_num_threads", "scipy_openblas_set_num_threads64_",
                   "scipy_openblas_set_num_threads", "openblas_set_num_threads64_")


def limit_threads(n: int = 1) -> list[str]:
    """Run BLAS (every OpenBLAS loaded in the process) and OpenMP on ``n`` threads.

    Small dense problems (20-60 variables) lose much of their time to BLAS threads fighting over the
    cores; every method is timed single-threaded. Sets ``OMP_NUM_THREADS`` and friends for libraries
    loaded later, and calls ``openblas_set_num_threads`` in the ones already loaded (NumPy's and SciPy's
    copies). Returns the libraries it limited.
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)
    import numpy  # noqa: F401  (load both OpenBLAS copies)
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401

    done = []
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if "openblas" in line.lower() and ".so" in line}
    except OSError:
        return done
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in _THREAD_SYMBOLS:
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done.append(os.path.basename(path))
                break
    return done


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def cpu() -> dict:
    """CPU facts: ``lscpu`` when available, else ``platform``."""
    info = {"machine": platform.machine(), "processor": platform.processor() or "", "system": platform.platform(),
            "logical_cpus": os.cpu_count()}
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in text.splitlines():
            if ":" in line:
                key, val = line.split(":", 1)
                if key.strip() in ("Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket", "CPU max MHz",
                                   "L2 cache", "L3 cache", "Hypervisor vendor", "BogoMIPS"):
                    info[key.strip()] = val.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    if "Model name" not in info:
        info["Model name"] = platform.processor() or platform.machine()
    return info


def load_average() -> tuple | None:
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


def git_revision(path) -> str:
    try:
        rev = subprocess.run(["git", "-C", str(path), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(path), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "") if rev else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def describe(root) -> dict:
    return {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "cpu": cpu(), "versions": versions(), "load_average": load_average(), "git": git_revision(root),
            "argv": sys.argv}
