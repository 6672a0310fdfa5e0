"""Shipped scenario files (``apple.toml``, ``citrus.toml``), resolved from the installed package."""

from importlib import resources
from pathlib import Path


def shipped_path(name: str) -> Path | None:
    """The path of the shipped scenario ``name``, or None when there is no such scenario."""
    candidate = resources.files(__name__) / f"{name}.toml"
    return Path(str(candidate)) if candidate.is_file() else None


def shipped_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))
