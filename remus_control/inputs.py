"""Reading the files a user gives (TOML and JSON) into plain data; every way reading can fail is one error naming the file.

A user's file is data, never code: it is parsed by ``tomllib`` or ``json``, nothing is
evaluated. Only a regular file is read, and at most :data:`MAX_INPUT_BYTES` of it: a path to
``/dev/zero``, a FIFO or a terminal (given on the command line, or in a design's ``vehicle``
key) would otherwise block the command or read without end, filling the memory.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["read_toml", "read_json", "read_regular", "NotRegularFileError", "MAX_INPUT_BYTES", "tomllib"]

#: The largest input file read (bytes): a design or vehicle file is a few kB, a 1000-run ``verify --json`` a few MB.
MAX_INPUT_BYTES = 64 * 1024 * 1024


class NotRegularFileError(OSError):
    """The path is a device, FIFO or socket, or a file larger than the input limit: it is not read."""


def read_regular(path, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    It is opened without blocking (opening a FIFO would wait for a writer) and checked
    with ``fstat`` before a byte is read; at most ``limit + 1`` bytes are read, whatever
    size the file claims.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError, OSError
        As ``open`` does.
    NotRegularFileError
        Not a regular file, or longer than ``limit``.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        if not stat.S_ISREG(mode):
            raise NotRegularFileError(errno.EINVAL, "is not a regular file (a device, FIFO or socket)", str(path))
        chunks, size = [], 0
        while size <= limit:
            block = os.read(fd, min(1 << 20, limit + 1 - size))
            if not block:
                break
            chunks.append(block)
            size += len(block)
        if size > limit:
            raise NotRegularFileError(errno.EFBIG, f"is larger than {limit:,} bytes", str(path))
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_toml(path: Path, error: type, kind: str) -> tuple[dict, bytes]:
    """Parse a TOML file; every way reading can fail becomes one ``error`` naming the file.

    Parameters
    ----------
    path : Path
    error : type
        The package error to raise (``DesignError``, ``ParameterError``, ...).
    kind : str
        What the file is, for messages (``"design"``, ``"vehicle"``, ``"scenario"``).

    Returns
    -------
    data : dict
    blob : bytes
        The file's bytes (for a digest).
    """
    return _read(path, error, kind, tomllib.loads, tomllib.TOMLDecodeError, "TOML")


def read_json(path: Path, error: type, kind: str) -> dict:
    """Parse a JSON file (one the workbench wrote, e.g. ``verify --json``); failures as :func:`read_toml`."""
    data, _ = _read(path, error, kind, json.loads, json.JSONDecodeError, "JSON")
    if not isinstance(data, dict):
        raise error(f"not a {kind} file: the JSON is not an object", where=str(path))
    return data


def _read(path, error: type, kind: str, parse, parse_error: type, language: str):
    where = str(path)
    if "\0" in where:
        raise error("a file name cannot contain a NUL character", where=repr(where))
    try:
        blob = read_regular(path)
        return parse(blob.decode("utf-8")), blob
    except FileNotFoundError:
        raise error(f"no such {kind} file", where=where) from None
    except IsADirectoryError:
        raise error(f"is a folder, not a {kind} file", where=where) from None
    except NotRegularFileError as exc:
        raise error(f"{exc.strerror}: not a {kind} file", where=where) from None
    except OSError as exc:
        raise error(f"cannot read the {kind} file: {exc.strerror or exc}", where=where) from None
    except UnicodeDecodeError as exc:
        raise error(f"not a UTF-8 text file (byte {exc.start})", where=where) from None
    except parse_error as exc:
        raise error(f"not valid {language}: {exc}", where=where) from None
    except RecursionError:  # tomllib and json parse nested values recursively
        raise error(f"not a {kind} file: its {language} is nested too deeply to parse", where=where) from None
