"""Quiet, readable output for the command line: library noise dropped at its source, progress
bars sparse when nobody watches them.

MediaPipe's C++ graph (absl logging), TensorFlow Lite and the Jupyter kernel print lines such as
"W0000 ... inference_feedback_manager.cc:114] Feedback manager requires a model with a single
signature inference" and "Kernel is running over TCP without encryption" straight onto the
process's standard error (file descriptor 2), where no Python logging setting reaches them, and
no environment variable of theirs turns them off. `library_noise_filtered` puts a filter on that
descriptor: their info and warning lines are dropped; everything else (their error and fatal
lines, the project's own warnings, progress bars, tracebacks) passes through unchanged. Child
processes started inside it (the course's notebook kernels, parallel workers) inherit the
filtered descriptor.

The filter runs in a small process of its own (`python -m handfold.quiet`), so what was written
just before a crash of the command (a native abort, a "Check failed" line) still reaches the
terminal: the filter reads the pipe to its end, which comes when the last writer is gone.

`sparse_progress_when_piped` makes tqdm update at most every `interval` seconds when standard
error is not a terminal (a log file, CI), through tqdm's own environment defaults; it must run
before tqdm is first imported.
"""

from __future__ import annotations

import os
import re
import select
import subprocess
import sys
from contextlib import contextmanager
from typing import Iterator

#: What is dropped from standard error: the info and warning lines MediaPipe 0.10.21 (absl and
#: glog-style C++ logs), TensorFlow Lite and ipykernel print on every run, with nothing for a user
#: to do about them. Error (E) and fatal (F) log lines are kept. TensorFlow Lite writes "INFO: ",
#: its message and the newline as three writes, so a progress bar's update drawn at the same moment
#: can split them: the prefix alone (a whole carriage-return part) and the message alone are noise.
NOISE = re.compile(
    rb"(?:"
    rb"[IW]\d{4} [\d:.]+\s+\d+ [\w./-]+:\d+\] "  # absl / glog C++ log line: W0000 00:00:17.. 123 x.cc:114]
    rb"|WARNING: All log messages before absl::InitializeLog\(\) is called are written to STDERR"
    rb"|(?:INFO: )?Created TensorFlow Lite XNNPACK delegate for CPU"
    rb"|^INFO: \Z"
    rb"|\[IPKernelApp\] WARNING \| Kernel is running over TCP without encryption"
    rb").*"
)
#: Written by `library_noise_filtered` when it ends: everything before it has been forwarded once
#: the filter answers on its acknowledgement pipe.
_DRAIN = b"\x00handfold: stderr filter drained\x00"


def _clean(line: bytes) -> tuple[bytes, bool]:
    """`line` (no newline) without its noise, and whether it ended in noise. A progress bar's
    carriage-return updates, written without a newline, may share a line with a log line."""
    parts = line.split(b"\r")
    kept = [NOISE.sub(b"", p) for p in parts]  # a noise line runs to the end of its line
    return b"\r".join(k for k, p in zip(kept, parts) if k or k == p), kept[-1] != parts[-1]


def filter_stream(read_fd: int, write_fd: int, ack_fd: int | None = None) -> None:
    """Copy `read_fd` to `write_fd` until its end, without the `NOISE` lines; each `_DRAIN` mark is
    removed and answered with a byte on `ack_fd`. Lines are forwarded whole; a partial line that
    holds a carriage return (a progress bar's update) at once."""
    def forward(data: bytes) -> None:
        while data:
            try:
                data = data[os.write(write_fd, data):]
            except OSError:  # the terminal went away: keep reading so that writers never block
                return

    pending = b""
    while True:
        chunk = os.read(read_fd, 65536)
        if not chunk:
            break
        pending += chunk
        while _DRAIN in pending:
            before, pending = pending.split(_DRAIN, 1)
            forward(_filtered(before, keep_partial=True)[0])
            if ack_fd is not None:
                os.write(ack_fd, b".")
        # a progress bar's "\r..." update has no newline: pass it on now (a log line comes whole)
        out, pending = _filtered(pending, keep_partial=b"\r" in pending)
        forward(out)
    forward(_filtered(pending, keep_partial=True)[0])


def _filtered(data: bytes, keep_partial: bool) -> tuple[bytes, bytes]:
    """`data` without its noise lines, and what is left over: the last, unfinished line, unless
    `keep_partial` filters and passes it on too."""
    *lines, last = data.split(b"\n")
    out = [kept if noise_at_end else kept + b"\n" for kept, noise_at_end in map(_clean, lines)]
    if keep_partial and last:
        out.append(_clean(last)[0])
        last = b""
    return b"".join(out), last


@contextmanager
def library_noise_filtered(enabled: bool = True, timeout: float = 5.0) -> Iterator[None]:
    """Drop the known library noise lines (`NOISE`) from standard error while inside.

    Does nothing when `enabled` is false, or when standard error has no descriptor (some notebook
    front ends) or the filter process cannot start: nothing is then lost, the noise just shows.
    Leaving waits (at most `timeout` s) until what was written inside has been forwarded, not for
    children that still hold the descriptor (multiprocessing's resource tracker lives until the
    parent exits); the filter goes on forwarding what they write.
    """
    try:
        target = sys.stderr.fileno() if enabled else None
    except (AttributeError, ValueError, OSError):
        target = None
    if target is None:
        yield
        return
    saved = os.dup(target)
    read_fd, write_fd = os.pipe()
    ack_read, ack_write = os.pipe()
    try:
        process = subprocess.Popen([sys.executable, "-m", "handfold.quiet", str(ack_write)], stdin=read_fd,
                                   stdout=saved, stderr=saved, pass_fds=(ack_write,), close_fds=True)
    except (OSError, ValueError):  # no such process here (pass_fds is POSIX only): leave fd 2 as it is
        for fd in (read_fd, write_fd, ack_read, ack_write, saved):
            os.close(fd)
        yield
        return
    for fd in (read_fd, ack_write):
        os.close(fd)
    os.dup2(write_fd, target)
    os.close(write_fd)
    try:
        yield
    finally:
        for stream in (sys.stderr, sys.__stderr__):
            try:
                stream.flush()
            except (AttributeError, ValueError, OSError):
                pass
        try:
            os.write(target, _DRAIN)
            select.select([ack_read], [], [], timeout)
        except OSError:
            pass
        os.dup2(saved, target)  # the filter sees the pipe's end once children holding it are gone
        for fd in (saved, ack_read):
            os.close(fd)
        try:
            process.wait(timeout=0.2)  # at once, unless a child still holds the pipe: then it ends with them
        except subprocess.TimeoutExpired:
            pass


def sparse_progress_when_piped(interval: float = 30.0) -> dict[str, str | None]:
    """When standard error is not a terminal, make tqdm bars update at most every `interval` s.

    Sets tqdm's environment default `TQDM_MININTERVAL` (unless the user set it), which tqdm reads
    when it is imported and which child processes (notebook kernels) inherit. Returns the variables
    it changed with their old values ({} if none), for `os.environ.update`-style restoring.
    """
    try:
        piped = not sys.stderr.isatty()
    except (AttributeError, ValueError):
        piped = True
    if not piped or "TQDM_MININTERVAL" in os.environ:
        return {}
    os.environ["TQDM_MININTERVAL"] = str(interval)
    return {"TQDM_MININTERVAL": None}


def restore_environment(changed: dict[str, str | None]) -> None:
    """Undo `sparse_progress_when_piped`: put back (or remove) the variables it changed."""
    for name, value in changed.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


if __name__ == "__main__":  # the filter process: stdin is the pipe, stdout the real standard error
    filter_stream(sys.stdin.fileno(), sys.stdout.fileno(), int(sys.argv[1]) if len(sys.argv) > 1 else None)
