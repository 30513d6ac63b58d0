"""Bounded input and checked output: what every user-supplied file and path goes through.

- ``read_text_bounded``: a size limit before anything is parsed.
- ``parse_json_bounded`` (and ``saccl.yamlio.parse_bounded`` for YAML): nesting depth and (for YAML) the
  size of the alias-expanded document are checked on the token / event stream *before* Python objects
  are built, so a "billion laughs" file or ``[[[[...]]]]`` fails in milliseconds with a one-line
  ``ConfigError`` instead of a RecursionError or gigabytes of memory.
- ``short``: a bounded ``repr`` (``reprlib``) for error messages, which never renders a whole value.
- ``safe_name``: names and ids that become file names: ``[A-Za-z0-9._-]``, no leading dot, <= 100 chars.
- ``check_writable_dir``: an output folder is creatable and writable (probed with a real file, which
  also catches read-only filesystems and root's bypass of permission bits).
- ``RunLock``: one writer per run directory (``fcntl.flock`` on ``RUN_DIR/.lock``, released by the kernel
  even on SIGKILL), naming the holder's pid when taken.
- ``atomic_write_text``: write to a temporary sibling, fsync, rename.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import fcntl
import json
import os
import re
import reprlib
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from saccl.errors import ConfigError, UserError

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_NODES",
    "RunLock",
    "RunLockedError",
    "atomic_path",
    "atomic_write_text",
    "check_writable_dir",
    "os_error_line",
    "parse_json_bounded",
    "read_text_bounded",
    "safe_name",
    "short",
]

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest config / scenario file read, bytes (test sets have their own, larger limit)."""
MAX_DEPTH = 32
"""Deepest nesting of mappings and lists in a config, scenario or test-set file."""
MAX_NODES = 250_000
"""Most values (scalars, and JSON's containers) in a config, scenario or test-set file, YAML aliases
expanded: at the limit a file parses in a few seconds (a 100-case test set holds about 10,000)."""

_repr = reprlib.Repr()
_repr.maxlevel, _repr.maxdict, _repr.maxlist, _repr.maxtuple, _repr.maxset = 3, 6, 6, 6, 6
_repr.maxstring, _repr.maxother, _repr.maxlong = 60, 60, 40


def short(value: Any, limit: int = 80) -> str:
    """A repr of ``value`` of at most ``limit`` characters, built without rendering the whole value."""
    try:
        text = _repr.repr(value)
    except Exception:  # noqa: BLE001 - a repr must never be the error
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


# ---------------------------------------------------------------------------------------------- reading
def read_text_bounded(path: Path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of ``path``; ``ConfigError`` naming the file if missing, too big or not text."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            if not os.path.isfile(path):
                raise ConfigError("not a regular file", source=str(path))
            raw = f.read(limit + 1)
    except FileNotFoundError:
        raise ConfigError("no such file", source=str(path)) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, expected a file", source=str(path)) from None
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror or err}", source=str(path)) from None
    if len(raw) > limit:
        raise ConfigError(f"file larger than the {limit // 1024} KiB limit", source=str(path))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"not UTF-8 text (byte {err.start})", source=str(path)) from None


_JSON_MARK = re.compile(r'["\[\]{},]')
_JSON_STRING_REST = re.compile(
    r'(?:[^"\\]++|\\.)*+"', re.S
)  # after an opening quote; possessive: no backtracking


def parse_json_bounded(text: str, source: str = "", **kwargs: Any) -> Any:
    """``json.loads`` after one left-to-right scan that counts nesting depth and values (containers, strings
    and commas) outside strings, and stops at ``MAX_DEPTH`` or ``MAX_NODES``: linear in the text, and
    nothing is built for a file that is refused."""
    depth = nodes = 0
    pos, n = 0, len(text)
    while pos < n:
        m = _JSON_MARK.search(text, pos)
        if m is None:
            break
        mark, pos = m.group(), m.end()
        if mark == '"':
            rest = _JSON_STRING_REST.match(text, pos)
            if rest is None:
                break  # an unterminated string: json.loads names the place
            pos = rest.end()
        elif mark in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", source=source)
        elif mark in "]}":
            depth -= 1
            continue
        nodes += 1
        if nodes > MAX_NODES:
            raise ConfigError(f"more than {MAX_NODES} values", source=source)
    try:
        return json.loads(text, **kwargs)
    except json.JSONDecodeError as err:
        raise ConfigError(
            f"line {err.lineno}, column {err.colno}: invalid JSON: {err.msg}", source=source
        ) from None
    except (ValueError, RecursionError) as err:
        raise ConfigError(f"invalid JSON: {short(str(err), 200)}", source=source) from None


# ---------------------------------------------------------------------------------------------- names
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._-]{0,99}$")


def safe_name(text: Any, what: str = "name") -> str:
    """``text`` if usable as a file name (``[A-Za-z0-9._-]``, 1-100 chars, no leading dot, not ``..``)."""
    if not isinstance(text, str) or not _SAFE_NAME.match(text) or ".." in text:
        raise ConfigError(
            f"{short(text, 60)} is not a safe file name: use 1-100 of A-Z a-z 0-9 . _ - "
            "(no leading dot, no '..', no path separators)",
            what,
        )
    return text


# ---------------------------------------------------------------------------------------------- writing
def check_writable_dir(path: Path, what: str) -> None:
    """``ConfigError`` unless ``path`` is (or can be created as) a writable folder. Creates nothing."""
    path = Path(path)
    probe_dir = path
    while not probe_dir.exists():
        if probe_dir.parent == probe_dir:
            break
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise ConfigError(f"{path}: cannot create a folder here ({probe_dir} is not a directory)", what)
    try:
        fd, name = tempfile.mkstemp(prefix=".saccl-probe-", dir=probe_dir)
        os.close(fd)
        os.unlink(name)
    except OSError as err:
        raise ConfigError(
            f"{path}: not writable (a file in {probe_dir}: {err.strerror or err})", what
        ) from None


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary sibling and a rename (no partial file on failure)."""
    with atomic_path(Path(path)) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary sibling of ``path`` with the same suffix (so writers that go by it pick the format), moved
    to ``path`` when the block ends; removed if it raises (a full disk leaves no partial file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as err:  # name the file the user asked for, not its temporary sibling
        tmp.unlink(missing_ok=True)
        raise OSError(err.errno, err.strerror or str(err), str(path)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class RunLockedError(ConfigError):
    """Another process holds the run directory's lock."""


class RunLock:
    """An exclusive, non-blocking ``flock`` on ``RUN_DIR/.lock`` for as long as the context is open.

    The file keeps the holder's pid. The kernel drops the lock when the process ends in any way, so a
    killed run never leaves a stale lock behind (the file stays, unlocked).
    """

    NAME = ".lock"

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / self.NAME
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise ConfigError(f"{self.path}: cannot create the run lock ({err.strerror or err})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            holder = ""
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                pass
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
                raise RunLockedError(
                    f"{self.path.parent}: run directory is in use by another training process "
                    f"(pid {holder if holder.isdigit() else 'unknown'}, lock {self.path})"
                ) from None
            raise ConfigError(f"{self.path}: cannot lock ({err.strerror or err})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *_exc: Any) -> None:
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None


# ---------------------------------------------------------------------------------------------- CLIs
_GL_DISABLED = ("disable", "disabled", "off", "false", "0")
_GL_VALID = ("enable", "enabled", "on", "true", "1", "glfw", "", "glx", "egl", "osmesa")


_GL_PROBLEM: list[str] = []  # the problem of a MUJOCO_GL value removed earlier in this process


def pop_invalid_gl_backend() -> str | None:
    """If ``MUJOCO_GL`` holds a value MuJoCo rejects at import, remove it (so a run that renders nothing
    works) and return the error to raise should rendering be asked for; None when the value is fine.
    ``import saccl`` calls it first, so later calls return the problem it found."""
    value = os.environ.get("MUJOCO_GL")
    if value is None or value.lower().strip() in _GL_VALID + _GL_DISABLED:
        return _GL_PROBLEM[0] if _GL_PROBLEM and value is None else None
    del os.environ["MUJOCO_GL"]
    _GL_PROBLEM[:] = [
        f"MUJOCO_GL={short(value, 40)[1:-1]}: not a MuJoCo GL backend; use egl (offscreen), osmesa or glfw"
    ]
    return _GL_PROBLEM[0]


class CliParser(argparse.ArgumentParser):
    """``argparse`` whose last line on a usage error is ``error: <what>: <why>`` (exit status 2)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def int_in(lo: int, hi: int | None = None):
    """An argparse ``type``: an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {short(text, 40)}") from None
        if value < lo or (hi is not None and value > hi):
            bound = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        return value

    parse.__name__ = "int"
    return parse


def float_in(lo: float, hi: float):
    """An argparse ``type``: a finite float in ``[lo, hi]``."""

    def parse(text: str) -> float:
        import math

        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {short(text, 40)}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"must be a finite number in [{lo:g}, {hi:g}], got {value}")
        return value

    parse.__name__ = "float"
    return parse


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions a CLI reports as ``error: ...`` with exit status 2 (bad input, not a bug): every
    ``saccl.config.UserError`` (``ConfigError``, ``SamplingError``, ``ReplayError``, ``CheckpointError``)."""
    return (UserError,)


def os_error_line(err: OSError) -> str:
    """``<file>: <why>``, or ``<kind>: <why>`` for an ``OSError`` that names no file (a full disk mid-write,
    a refused connection, ``shutil``'s collected copy errors)."""
    return f"{err.filename or type(err).__name__}: {err.strerror or err}"


def run_cli(main: Any, *args: Any) -> int:
    """``main(*args)``, with user errors (``user_errors``) and the file system's refusals (a folder where a
    file goes, no permission, a full disk, a Ray address that does not answer: ``OSError``) printed as one
    ``error:`` line and exit status 2, naming the file or, where there is none, the error's kind."""
    try:
        return main(*args) or 0
    except user_errors() as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
