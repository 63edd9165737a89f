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

__all__ = ["RECORD", "inputs", "inputs_digest", "package_digest", "record", "reusable"]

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


def inputs_digest(design: Design) -> str:
    """SHA-256 of :func:`inputs`."""
    return hashlib.sha256(json.dumps(inputs(design), sort_keys=True).encode()).hexdigest()


def record(design: Design, folder: Path, curves: dict) -> None:
    """Write ``build.json`` into a finished report folder: its inputs, every file's SHA-256, the comparison curves."""
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}
    data = {
        "format": FORMAT,
        "inputs_sha256": inputs_digest(design),
        "inputs": inputs(design),
        "files": files,
        "curves": {
            loop: {"t": np.asarray(c["t"]).tolist(), "nl": np.asarray(c["nl"]).tolist(), "ref": float(c["ref"])}
            for loop, c in curves.items()
        },
    }
    (folder / RECORD).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def reusable(design: Design, folder: Path) -> tuple[dict, dict] | None:
    """``(metrics, curves)`` of the report in ``folder`` if it is current for ``design``, else None.

    Current: its record is of this format with the inputs digest of ``design`` now, and
    every file it lists is present with the bytes it had. The caller has checked that
    remus-control made ``folder``.
    """
    try:
        data = json.loads((folder / RECORD).read_text(encoding="utf-8"))
        if data.get("format") != FORMAT or data.get("inputs_sha256") != inputs_digest(design):
            return None
        for name, digest in data["files"].items():
            if hashlib.sha256((folder / name).read_bytes()).hexdigest() != digest:
                return None
        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        curves = {
            loop: {"t": np.asarray(c["t"], dtype=float), "nl": np.asarray(c["nl"], dtype=float), "ref": float(c["ref"])}
            for loop, c in data["curves"].items()
        }
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # missing, unreadable or not what we wrote: rebuild
    if "metrics.json" not in data["files"]:
        return None
    return metrics, curves
