"""Atomic file output: write to a temporary name beside the target, then rename.

A crash or Ctrl-C never leaves half a clip, checkpoint or video behind.

Every writer of the project goes through `atomic_path` (or the helpers built
on it), which also:

- gives the file the mode a plain ``open(path, "w")`` would: ``0666 & ~umask``
  for a new file, the old file's mode when it replaces one (``tempfile.mkstemp``
  alone makes every output 0600);
- names its temporary ``.<target>.<pid>.<host>.<random><suffix>`` and registers
  it, so a SIGTERM (or a normal exit that skipped the ``finally``) removes it;
- removes stale temporaries of the same target before writing: those whose
  owning process on this host is gone (kill -9, power loss), and any older than
  `STALE_AGE_S` (temporaries of another host, or the pid-less names of older
  emosim versions). The age limit is a day because a live writer may hold its
  temporary untouched for as long as its longest write (a gif is written only
  when it closes), and a day is far above any write this project makes.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import re
import signal
import socket
import stat
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Iterator

from emosim.errors import ConfigError

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_json", "atomic_save_npz", "atomic_write_bytes",
           "check_writable", "new_file_mode", "remove_stale_temps", "STALE_AGE_S"]

STALE_AGE_S = 24 * 3600.0
_HOST = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:4]
_LIVE: set[Path] = set()  # temporaries being written now, removed on SIGTERM / exit
_LOCK = threading.RLock()  # re-entrant: the SIGTERM handler may run while the main thread holds it
_ATEXIT_REGISTERED = False


def new_file_mode() -> int:
    """The mode a new file gets from open(): 0666 without the process's umask bits."""
    try:  # Linux states the umask without changing it (os.umask would, for a moment, for every thread)
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def _target_mode(path: Path) -> int:
    """The old file's permission bits when `path` is a file, else the new-file mode."""
    try:
        st = os.stat(path)
    except OSError:
        return new_file_mode()
    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else new_file_mode()


def _remove_live_temps() -> None:
    with _LOCK:
        paths = list(_LIVE)
        _LIVE.clear()
    for p in paths:
        with contextlib.suppress(OSError):
            p.unlink()


def _on_sigterm(signum, frame) -> None:
    """Remove our temporaries, then die of SIGTERM as the default action would."""
    _remove_live_temps()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def _install_cleanup() -> None:
    """From the main thread: the exit hook once, and our SIGTERM handler where SIGTERM would kill outright.

    Only over the default action: a Python handler someone installed (training's
    StopOnSignals) does not kill the process at once, and an exception or
    sys.exit from it unwinds through atomic_path's clean-up anyway. Checked on
    every write, since such a handler puts the default back when it is done.
    """
    global _ATEXIT_REGISTERED
    if threading.current_thread() is not threading.main_thread():
        return
    if not _ATEXIT_REGISTERED:
        atexit.register(_remove_live_temps)
        _ATEXIT_REGISTERED = True
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)


def _temp_pattern(name: str, suffix: str) -> re.Pattern:
    """Temporaries of target `name`: ours (pid and host) and older emosim's (mkstemp's 8 random characters)."""
    return re.compile(rf"\.{re.escape(name)}\.(?:(\d+)\.([0-9a-f]{{4}})\.)?[a-z0-9_]{{8}}{re.escape(suffix)}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def remove_stale_temps(path: str | os.PathLike, suffix: str | None = None) -> list[Path]:
    """Delete the temporaries of `path` left by dead writers (see the module doc); returns those removed."""
    path = Path(path)
    suffix = suffix or path.suffix
    pattern = _temp_pattern(path.name, suffix)
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None or Path(entry.path) in _LIVE:
            continue
        pid, host = m.group(1), m.group(2)
        try:
            age = now - entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        dead = pid is not None and host == _HOST and int(pid) != os.getpid() and not _pid_alive(int(pid))
        if dead or age > STALE_AGE_S:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def check_writable(path: str | os.PathLike, what: str = "output") -> Path:
    """Fail now, with one line, if `path` could not be written later: a folder, or a place we cannot create files in.

    Creates and removes a probe file in the target's folder, or in the nearest
    folder above it that exists (the write creates the rest); leaves nothing behind.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path}: is a folder; expected a file name")
    above = path.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ConfigError(f"{what} {path}: {above} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=above, prefix=f".{path.name}.probe.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot create files in {above} ({exc.strerror or exc})") from None
    return path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto `path` on success.

    The file gets the mode open() would give it (0666 & ~umask), or the mode
    of the file it replaces. Stale temporaries of the same target are removed
    first; this one is removed on failure, SIGTERM or exit.

    Args:
        path: final file path. Its parent folders are created.
        suffix: suffix of the temporary file (defaults to the target's), for
            writers that pick a format from the file name (ffmpeg, numpy).
    """
    path = Path(path)
    suffix = suffix or path.suffix
    path.parent.mkdir(parents=True, exist_ok=True)
    _install_cleanup()
    remove_stale_temps(path, suffix)
    mode = _target_mode(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.{_HOST}.", suffix=suffix)
    tmp_path = Path(tmp)
    with _LOCK:
        _LIVE.add(tmp_path)
    try:
        try:
            os.fchmod(fd, mode)
        finally:
            os.close(fd)
        yield tmp_path
        os.chmod(tmp_path, mode)  # a writer that recreated the file got mkstemp's 0600 or its own
        os.replace(tmp_path, path)
    finally:
        with _LOCK:
            _LIVE.discard(tmp_path)
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write a binary file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write an object as indented JSON, atomically."""
    from emosim.jsonout import to_json

    atomic_write_text(path, to_json(obj) + "\n")  # strict JSON: NaN/inf become null, noted under "non_finite"


def atomic_save_npz(path: str | os.PathLike, **arrays: Any) -> None:
    """Save arrays to a compressed .npz atomically (no pickled objects)."""
    import numpy as np

    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
