"""Writing outputs safely: atomic files, folders that stay inside their parent, nothing replaced that is not ours.

Three promises, kept here for every writer of the package:

* **Atomic.** A file is written to a temporary sibling and renamed into place; a
  folder (a report) is built in a temporary sibling and swapped in. A reader never
  sees half a file; an interrupted write leaves what was there before.
* **Inside the folder given.** A name from a user file (a design's ``name``) is an
  identifier (:func:`check_name`) and :meth:`OutputFolder.child` refuses any path
  that resolves outside its folder.
* **Never replace what we did not write.** Every output folder keeps a manifest,
  ``.remus-control.json``, of the files and sub-folders this package wrote there,
  with a SHA-256 of each file. An existing file is replaced only if it is listed
  and unchanged since; an existing sub-folder only if it is listed or carries the
  ``metrics.json`` of a report. Anything else is an :class:`OutputError`.

Concurrent writers of one folder take an exclusive ``flock`` on the folder itself
(no lock file is left behind), so two processes writing the same report both end
well: the later one wins.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from .arguments import file_path
from .errors import OutputError
from .inputs import read_regular

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks; writers are still atomic
    fcntl = None

__all__ = [
    "Exact",
    "sha256_file",
    "NAME_RULE",
    "check_name",
    "atomic_write",
    "OutputFolder",
    "output_file",
    "json_ready",
    "is_entry_name",
    "MANIFEST",
]

#: What a design or scenario name may be: it becomes a folder and file name.
NAME_RULE = "1 to 64 letters, digits, '_' or '-', starting with a letter or digit"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
#: What an entry written into an output folder may be called (a name plus a suffix such as ``.html``).
_ENTRY = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")
#: The manifest of an output folder: what this package wrote there.
MANIFEST = ".remus-control.json"


def check_name(name) -> str | None:
    """Why ``name`` cannot be used as an output name, or None when it can (:data:`NAME_RULE`)."""
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not _NAME.fullmatch(name):
        shown = name if len(name) <= 40 else name[:37] + "..."
        return f"{shown!r} is not a valid name ({NAME_RULE})"
    return None


def _os_error(exc: OSError, what: str, path) -> OutputError:
    why = exc.strerror or str(exc)
    return OutputError(f"cannot {what}: {why}", where=str(path))


def is_entry_name(name) -> bool:
    """Whether ``name`` is a plain entry of a folder this package writes (no path, no ``..``; see ``_ENTRY``)."""
    return isinstance(name, str) and bool(_ENTRY.fullmatch(name)) and ".." not in name


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write(path: Path, writer: Callable, mode: str = "w") -> Path:
    """Write ``path`` through ``writer(fh)`` into a temporary sibling, then rename it into place.

    The caller decides whether ``path`` may be replaced (an explicit output file the
    user named, e.g. ``--json PATH``, may; see :class:`OutputFolder` for folders). A
    symbolic link is kept: the file it points to is replaced. A device, FIFO or socket
    (``--json /dev/stdout``) is written through, as the shell's ``>`` does: renaming onto it
    would replace the device node itself.
    """
    path = Path(path)
    newline = "" if "b" not in mode else None
    try:
        if _special(path):
            with open(path, mode, newline=newline) as fh:
                writer(fh)
            return path
        target = _landing(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.is_dir():
            raise OutputError("is a folder; give a file name", where=str(path))
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    except OutputError:
        raise
    except OSError as exc:
        raise _os_error(exc, "write the file", path) from None
    try:
        with os.fdopen(fd, mode, newline=newline) as fh:
            writer(fh)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise _os_error(exc, "write the file", path) from None
        raise
    return path


def output_file(path, flag: str) -> Path:
    """Check an explicit output file (``--json PATH``) before any work: its folder exists or is made, it is not a folder."""
    p = Path(path)
    if "\0" in str(path):
        raise OutputError("a file name cannot contain a NUL character", where=f"{flag} {path!r}")
    try:
        if p.is_dir():
            raise OutputError("is a folder; give a file name", where=f"{flag} {p}")
        if _special(p):  # written through (atomic_write): nothing is made beside it
            if not os.access(p, os.W_OK):
                raise OutputError("cannot be written (permission denied)", where=f"{flag} {p}")
            return p
        parent = _landing(p).parent
        parent.mkdir(parents=True, exist_ok=True)
        if not parent.is_dir():
            raise OutputError("its parent is not a folder", where=f"{flag} {p}")
        _probe(parent)
    except OutputError:
        raise
    except OSError as exc:
        raise _os_error(exc, "write there", f"{flag} {p}") from None
    return p


def _landing(path: Path) -> Path:
    """Where writing ``path`` lands: the file a symbolic link points to (the link is kept), else ``path``."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _special(path: Path) -> bool:
    """Whether ``path`` (a link followed) exists and is a device, FIFO or socket: something to write through, never replace."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def _probe(folder: Path) -> None:
    """Raise OSError unless a file can be created in ``folder`` (root passes every permission check; this does not lie)."""
    fd, tmp = tempfile.mkstemp(prefix=".remus-probe.", dir=folder)
    os.close(fd)
    os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class OutputFolder:
    """A folder the user named (``--out``), made if missing, checked before any work is done.

    Parameters
    ----------
    path : path
        The folder.
    flag : str
        How the user named it (for messages), e.g. ``"--out"``.

    Raises
    ------
    OutputError
        It is a file, cannot be created, or is not writable.
    """

    def __init__(self, path, flag: str = "--out"):
        self.path, self.flag = file_path(path, flag, "a folder's path"), flag
        if "\0" in str(path):
            raise OutputError("a folder name cannot contain a NUL character", where=f"{flag} {path!r}")
        try:
            if self.path.exists() and not self.path.is_dir():
                raise OutputError("exists and is not a folder", where=f"{flag} {self.path}")
            self.path.mkdir(parents=True, exist_ok=True)
            _probe(self.path)
        except OutputError:
            raise
        except OSError as exc:
            raise _os_error(exc, "use the output folder", f"{flag} {self.path}") from None

    # -- locations ---------------------------------------------------------------
    def child(self, name: str) -> Path:
        """``path / name``, refusing any name that is not a plain entry of this folder."""
        if not is_entry_name(name):
            raise OutputError(f"{name!r} is not a plain file name inside the folder", where=f"{self.flag} {self.path}")
        target = self.path / name
        if target.resolve().parent != self.path.resolve() and not target.is_symlink():
            raise OutputError(f"{name!r} would be written outside the folder", where=f"{self.flag} {self.path}")
        return target

    # -- the manifest, under the folder lock -------------------------------------
    @contextlib.contextmanager
    def locked(self) -> Iterator[dict]:
        """Exclusive lock on the folder; yields its manifest, written back on success."""
        fd = os.open(self.path, os.O_RDONLY)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            manifest = self._read_manifest()
            before = json.dumps(manifest, sort_keys=True)
            yield manifest
            if json.dumps(manifest, sort_keys=True) != before:
                text = json.dumps(manifest, indent=1, sort_keys=True) + "\n"
                atomic_write(self.path / MANIFEST, lambda fh: fh.write(text))
        finally:
            os.close(fd)  # releases the lock

    def _read_manifest(self) -> dict:
        p = self.path / MANIFEST
        try:
            data = json.loads(read_regular(p).decode("utf-8"))
        except (OSError, ValueError):
            data = {}
        if not isinstance(data, dict):
            data = {}
        files = data.get("files") if isinstance(data.get("files"), dict) else {}
        dirs = data.get("dirs") if isinstance(data.get("dirs"), dict) else {}
        return {"written_by": "remus-control", "files": files, "dirs": dirs}

    def _owned_file(self, manifest: dict, target: Path) -> bool:
        if not target.is_file() or target.is_symlink():
            return False
        digest = manifest["files"].get(target.name)
        if digest is None:
            return _legacy_page(target)
        return sha256_file(target) == digest

    def check(self, *names: str) -> None:
        """Refuse now, before any work, if a file this command will write exists and is not ours."""
        with self.locked() as manifest:
            for name in names:
                target = self.child(name)
                if (target.exists() or target.is_symlink()) and not (
                    self._owned_file(manifest, target) or self._owned_dir(manifest, name, target)
                ):
                    raise OutputError(
                        "exists and was not written by remus-control (or was changed since); "
                        "move it away or choose another output folder",
                        where=str(target),
                    )

    # -- writers -----------------------------------------------------------------
    def write(self, name: str, data: bytes | str) -> Path:
        """Write one file atomically; an existing file is replaced only if this package wrote it and it is unchanged."""
        target = self.child(name)
        blob = data.encode("utf-8") if isinstance(data, str) else bytes(data)
        with self.locked() as manifest:
            if (target.exists() or target.is_symlink()) and not self._owned_file(manifest, target):
                raise OutputError(
                    "exists and was not written by remus-control (or was changed since); "
                    "move it away or choose another output folder",
                    where=str(target),
                )
            atomic_write(target, lambda fh: fh.write(blob), mode="wb")
            manifest["files"][name] = hashlib.sha256(blob).hexdigest()
        return target

    def read_own(self, name: str) -> bytes | None:
        """The bytes of file ``name`` if the manifest records this package writing them (unchanged since), else None."""
        target = self.child(name)
        with self.locked() as manifest:
            digest = manifest["files"].get(name)
            if digest is None or target.is_symlink() or not target.is_file():
                return None
            data = target.read_bytes()
        return data if hashlib.sha256(data).hexdigest() == digest else None

    def subfolder(self, name: str, kind: str = "output") -> OutputFolder:
        """A sub-folder this package owns (made if missing; an existing one must be ours)."""
        target = self.child(name)
        with self.locked() as manifest:
            if target.exists() or target.is_symlink():
                if not self._owned_dir(manifest, name, target):
                    raise OutputError(
                        "exists and was not made by remus-control; move it away or choose another output folder",
                        where=str(target),
                    )
            else:
                self._mkdir(target)
            manifest["dirs"][name] = kind
        return OutputFolder(target, self.flag)

    def made(self, name: str, kind: str) -> bool:
        """Whether ``name`` is a sub-folder this package made as ``kind`` (by the manifest alone, not by its looks)."""
        target = self.child(name)
        with self.locked() as manifest:
            return not target.is_symlink() and target.is_dir() and manifest["dirs"].get(name) == kind

    def _mkdir(self, target: Path) -> None:
        try:
            target.mkdir()
        except OSError as exc:
            raise _os_error(exc, "make the folder", target) from None

    def _owned_dir(self, manifest: dict, name: str, target: Path) -> bool:
        if target.is_symlink() or not target.is_dir():
            return False
        if name in manifest["dirs"]:
            return True
        return _legacy_report(target)

    @contextlib.contextmanager
    def replace_dir(self, name: str, kind: str = "report") -> Iterator[Path]:
        """Build a sub-folder in a temporary sibling; swap it in when the block succeeds.

        An existing sub-folder is replaced only if this package made it. On an
        exception the temporary folder is removed and the existing one is left as it was.
        """
        target = self.child(name)
        with self.locked() as manifest:  # refuse early, before the work, if the target is not ours
            if (target.exists() or target.is_symlink()) and not self._owned_dir(manifest, name, target):
                raise OutputError(
                    "exists and was not made by remus-control; move it away or choose another output folder",
                    where=str(target),
                )
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=self.path))
        except OSError as exc:
            raise _os_error(exc, "make a temporary folder", self.path) from None
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; a report folder is not
            with self.locked() as manifest:
                if (target.exists() or target.is_symlink()) and not self._owned_dir(manifest, name, target):
                    raise OutputError("appeared meanwhile and was not made by remus-control", where=str(target))
                old = None
                if target.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{name}.old.", dir=self.path))
                    os.replace(target, old / name)
                os.replace(tmp, target)
                manifest["dirs"][name] = kind
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except BaseException as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(exc, OSError) and not isinstance(exc, OutputError):
                raise _os_error(exc, "write the folder", target) from None
            raise


def _legacy_report(folder: Path) -> bool:
    """A report folder of an earlier version (before manifests): its metrics.json says remus-control wrote it."""
    try:
        m = json.loads(read_regular(folder / "metrics.json").decode("utf-8"))
        return isinstance(m, dict) and "remus_control" in m.get("versions", {}) and m["design"]["name"] == folder.name
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _legacy_page(path: Path) -> bool:
    """An HTML page of an earlier version (before manifests): it says in its first lines that remus-control made it."""
    if path.suffix != ".html":
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.startswith("<!DOCTYPE html>") and ("<title>remus-control:" in head or "by remus-control " in head)


class Exact(float):
    """A float that :func:`json_ready` keeps to the last bit (what a run drew: replaying it must give the same run)."""

    __slots__ = ()


def json_ready(obj):
    """JSON-safe: floats rounded to 12 significant digits (stable across runs), inf/nan as strings.

    An :class:`Exact` float is written in full (Python's shortest repr, which reads back identical).
    """
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, Exact):
        return float(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(f"{v:.12g}")
    return obj
