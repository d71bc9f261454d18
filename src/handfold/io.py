"""Atomic file writes: a file appears complete or not at all (temp file + rename), readable by all."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Callable


def write_atomic(path: str | Path, write: Callable[[IO], None], binary: bool = False) -> Path:
    """Call `write(f)` on a temporary file beside `path`, then rename it into place.

    An interruption leaves the old file (or none) and no partial one. The result is mode 0644
    (`mkstemp` makes 0600 files; data and checkpoints are meant to be shared).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: dict, indent: int | None = 1) -> Path:
    """Write JSON to `path` atomically."""
    return write_atomic(path, lambda f: json.dump(data, f, indent=indent))


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write text to `path` atomically."""
    return write_atomic(path, lambda f: f.write(text))


def shipped_data() -> Path:
    """The folder of the data the course ships (recordings, episodes, checkpoints, evaluations).

    `HANDFOLD_DATA` if set; else the `data/` folder of the project this package runs from (a source
    checkout or an editable install: src/handfold/ sits two levels below it); else `data/` in the
    working directory. Found from the package, not from where a command is started, so that
    `handfold evaluate` gives the same answer from any folder. The modules that default to it
    (`evaluation.CHECKPOINT_DIR`, the ablations' folders) read it when they are imported: set
    `HANDFOLD_DATA` before importing handfold.
    """
    env = os.environ.get("HANDFOLD_DATA")
    if env:
        return Path(env)
    project = Path(__file__).resolve().parents[2] / "data"
    return project if project.is_dir() else Path("data")


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file's bytes, read in 1 MiB blocks (a checkpoint's, an episode file's identity)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
