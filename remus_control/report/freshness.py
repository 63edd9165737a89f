"""What a design report depends on, as one SHA-256; a report whose inputs are unchanged is reused, not rebuilt.

A report is a pure function of its inputs: the design file, the vehicle's parameters,
the companion design that holds the other axis, this package's source (code, templates,
shipped parameter sets and designs), the Python and library versions and the C compiler
of the compiled loops. ``build.json`` in a report folder records their digest, the
SHA-256 of every file the build wrote and the design-step curves of the comparison page.
A later build whose inputs have the same digest, and whose files are all still the bytes
it wrote, reuses the folder: the same bytes a rebuild would write (the reproducibility
tests hold that), in milliseconds instead of seconds. Anything else rebuilds it.
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from ..codegen import compiler_available
from ..designs import Design
from ..fileio import is_entry_name, sha256_file

__all__ = ["RECORD", "comparison_curves", "inputs", "inputs_digest", "package_digest", "record", "reusable"]

#: The record a report build leaves in its folder.
RECORD = "build.json"
#: Version of the record's format; a record of another format is not trusted.
FORMAT = 1
#: The libraries whose version can change a report's numbers or figures.
LIBRARIES = ("numpy", "scipy", "control", "slycot", "casadi", "matplotlib", "jinja2", "pillow")
PACKAGE = Path(__file__).resolve().parents[1]


@lru_cache(maxsize=1)
def package_digest() -> str:
    """SHA-256 over this package's files (path and bytes; compiled bytecode left out)."""
    h = hashlib.sha256()
    for p in sorted(PACKAGE.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
            h.update(p.relative_to(PACKAGE).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


@lru_cache(maxsize=1)
def _toolchain() -> dict:
    libs = {}
    for name in LIBRARIES:
        try:
            libs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libs[name] = "absent"
    cc = compiler_available()
    compiler = "none"
    if cc is not None:
        try:
            out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=10).stdout
            compiler = f"{cc}: {out.splitlines()[0] if out else 'unknown version'}"
        except (OSError, subprocess.SubprocessError):
            compiler = f"{cc}: unknown version"
    return {"python": platform.python_version(), "machine": platform.machine(), "libraries": libs, "compiler": compiler}


def inputs(design: Design) -> dict:
    """Everything the report of ``design`` depends on, as JSON-ready data (digests and versions)."""
    vehicle = design.vehicle()
    comp = design.companion_design()
    return {
        "design_sha256": design.digest,
        "vehicle": {"name": vehicle.name, "values_sha256": vehicle.digest(), "sources": dict(vehicle.sources)},
        "companion_sha256": comp.digest if comp is not None else "",
        "package_sha256": package_digest(),
        **_toolchain(),
    }


def inputs_digest(design: Design, given: dict | None = None) -> str:
    """SHA-256 of :func:`inputs` (``given``: that dict, already made)."""
    return hashlib.sha256(json.dumps(inputs(design) if given is None else given, sort_keys=True).encode()).hexdigest()


def figure_digest(*parts) -> str:
    """SHA-256 of what a figure is drawn from: ``parts`` (JSON-ready data or arrays), the package files, the libraries."""
    data = [parts, package_digest(), _toolchain()["libraries"]]
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=lambda a: np.asarray(a).tolist()).encode()).hexdigest()


def comparison_curves(curves: dict) -> dict:
    """Per loop, the design step the comparison page overlays: ``t``, ``nl`` (float arrays) and ``ref``."""
    return {
        loop: {"t": np.asarray(c["t"], dtype=float), "nl": np.asarray(c["nl"], dtype=float), "ref": float(c["ref"])}
        for loop, c in curves.items()
    }


def record(design: Design, folder: Path, curves: dict) -> None:
    """Write ``build.json`` into a finished report folder: its inputs, every file's SHA-256, the comparison curves."""
    files = {p.name: sha256_file(p) for p in sorted(folder.iterdir()) if p.is_file()}
    given = inputs(design)
    data = {
        "format": FORMAT,
        "inputs_sha256": inputs_digest(design, given),
        "inputs": given,
        "files": files,
        "curves": {
            loop: {"t": c["t"].tolist(), "nl": c["nl"].tolist(), "ref": c["ref"]} for loop, c in comparison_curves(curves).items()
        },
    }
    (folder / RECORD).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def reusable(design: Design, folder: Path) -> tuple[dict, dict] | None:
    """``(metrics, curves)`` of the report in ``folder`` if it is current for ``design``, else None.

    Current: its record is of this format with the inputs digest of ``design`` now, and
    every file it lists is present with the bytes it had. The caller has checked that
    remus-control made ``folder``. The record is data in a folder anyone may edit: a file
    name in it that is not a plain regular file of ``folder`` (a path, ``..``, a link, a
    device) is not opened, and the report is rebuilt.
    """
    try:
        data = json.loads((folder / RECORD).read_text(encoding="utf-8"))
        if data.get("format") != FORMAT or data.get("inputs_sha256") != inputs_digest(design):
            return None
        for name, digest in data["files"].items():
            if not _own_file(folder, name) or sha256_file(folder / name) != digest:
                return None
        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        curves = comparison_curves(data["curves"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # missing, unreadable or not what we wrote: rebuild
    if "metrics.json" not in data["files"]:
        return None
    return metrics, curves


def _own_file(folder: Path, name) -> bool:
    """``name`` is a plain entry of ``folder`` (the output folders' rule) and a regular file there (not a link)."""
    if not is_entry_name(name):
        return False
    target = folder / name
    return not target.is_symlink() and target.is_file()
