"""The package version, from the installed package's metadata (one source: pyproject.toml)."""

from importlib import metadata

try:
    __version__ = metadata.version("remus-control")
except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
