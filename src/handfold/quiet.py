"""Quiet, readable output for the command line: library noise dropped at its source, progress
bars sparse when nobody watches them.

MediaPipe's C++ graph (absl logging), TensorFlow Lite and the Jupyter kernel print lines such as
"W0000 ... inference_feedback_manager.cc:114] Feedback manager requires a model with a single
signature inference" and "Kernel is running over TCP without encryption" straight onto the
process's standard error (file descriptor 2), where no Python logging setting reaches them, and
no environment variable of theirs turns them off. `library_noise_filtered` puts a filter on that
descriptor: known noise lines are dropped, everything else (the project's own warnings, errors,
progress bars, tracebacks) passes through unchanged. Child processes started inside it (the
course's notebook kernels, parallel workers) inherit the filtered descriptor.

`sparse_progress_when_piped` makes tqdm update at most every `interval` seconds when standard
error is not a terminal (a log file, CI), through tqdm's own environment defaults; it must run
before tqdm is first imported.
"""

from __future__ import annotations

import os
import re
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

#: Lines dropped from standard error: what MediaPipe 0.10.21 (absl and glog-style C++ logs),
#: TensorFlow Lite and ipykernel print on every run, with nothing for a user to do about them.
NOISE = re.compile(
    rb"(?:"
    rb"[IWEF]\d{4} [\d:.]+\s+\d+ [\w./-]+:\d+\] "  # absl / glog C++ log line: W0000 00:00:17.. 123 x.cc:114]
    rb"|WARNING: All log messages before absl::InitializeLog\(\) is called are written to STDERR"
    rb"|INFO: Created TensorFlow Lite XNNPACK delegate for CPU"
    rb"|\[IPKernelApp\] WARNING \| Kernel is running over TCP without encryption"
    rb").*"
)


class _Filter:
    """Reads what is written to a descriptor through a pipe and forwards all but the noise."""

    def __init__(self, target_fd: int) -> None:
        self.target_fd = target_fd
        self.saved_fd = os.dup(target_fd)
        read_fd, write_fd = os.pipe()
        self.read_fd = read_fd
        os.dup2(write_fd, target_fd)
        os.close(write_fd)
        self.dropped = 0
        self.drained = threading.Event()
        self.thread = threading.Thread(target=self._pump, name="stderr filter", daemon=True)
        self.thread.start()

    def _forward(self, data: bytes) -> None:
        while data:
            written = os.write(self.saved_fd, data)
            data = data[written:]

    def _pump(self) -> None:
        pending = b""
        while True:
            chunk = os.read(self.read_fd, 65536)
            if not chunk:
                break
            pending += chunk
            *lines, pending = pending.split(b"\n")
            out = []
            for line in lines:
                if line == _DRAIN:
                    self.drained.set()
                    continue
                kept, noise_at_end = self._clean(line)
                out.append(kept if noise_at_end else kept + b"\n")  # a noise line takes its newline along
            # a progress bar's "\r..." update has no newline: pass it on now (a log line comes whole)
            if b"\r" in pending:
                out.append(self._clean(pending)[0])
                pending = b""
            if out:
                self._forward(b"".join(out))
        if pending:
            self._forward(self._clean(pending)[0])

    def _clean(self, line: bytes) -> tuple[bytes, bool]:
        """`line` (no newline) without its noise, and whether it ended in noise. A progress bar's
        carriage-return updates, written without a newline, may share a line with a log line."""
        parts = line.split(b"\r")
        kept = [NOISE.sub(b"", p) for p in parts]  # a noise line runs to the end of its line
        self.dropped += sum(k != p for k, p in zip(kept, parts))
        return b"\r".join(k for k, p in zip(kept, parts) if k or k == p), kept[-1] != parts[-1]

    def close(self) -> None:
        """Forward what this process wrote, then give the descriptor back. Child processes may still
        hold the pipe (multiprocessing's resource tracker lives until the parent exits), so the end
        of what was written is marked in the stream and waited for, not the pipe's end; the pump
        goes on forwarding what the children write later."""
        for stream in (sys.stderr, sys.__stderr__):
            try:
                stream.flush()
            except (AttributeError, ValueError, OSError):
                pass
        os.write(self.target_fd, _DRAIN + b"\n")
        self.drained.wait(timeout=5)
        os.dup2(self.saved_fd, self.target_fd)


#: The line `_Filter.close` writes to learn that everything before it has been forwarded.
_DRAIN = b"\x00handfold: stderr filter drained\x00"


@contextmanager
def library_noise_filtered(enabled: bool = True) -> Iterator[None]:
    """Drop the known library noise lines (`NOISE`) from standard error while inside.

    Does nothing when `enabled` is false, or when standard error has no descriptor (some notebook
    front ends): nothing is then lost, the noise just shows.
    """
    try:
        fd = sys.stderr.fileno() if enabled else None
    except (AttributeError, ValueError, OSError):
        fd = None
    if fd is None:
        yield
        return
    flt = _Filter(fd)
    try:
        yield
    finally:
        flt.close()


def sparse_progress_when_piped(interval: float = 30.0) -> bool:
    """When standard error is not a terminal, make tqdm bars update at most every `interval` s.

    Sets tqdm's environment defaults (TQDM_MININTERVAL, unless the user set it), which tqdm reads
    when it is imported, and which child processes (notebook kernels) inherit. True if it did.
    """
    try:
        piped = not sys.stderr.isatty()
    except (AttributeError, ValueError):
        piped = True
    if piped:
        os.environ.setdefault("TQDM_MININTERVAL", str(interval))
    return piped
