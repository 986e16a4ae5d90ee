"""Built-in problem files and solver presets.

They live in the top-level ``problems/`` and ``solvers/`` folders of the source tree and
are installed inside the package (``ocp_chained/problems``, ``ocp_chained/solvers``) by
the wheel; both places are looked up, so wheel and editable installs behave alike.
"""
from __future__ import annotations

from pathlib import Path

from .arguments import as_choice

_PACKAGE = Path(__file__).resolve().parent
KINDS = ("problems", "solvers")


def builtin_dir(kind: str) -> Path | None:
    """The folder holding the built-in ``kind`` ("problems" or "solvers") files (TypeError
    or ValueError ``"kind: ..."`` for another ``kind``)."""
    as_choice(kind, "kind", KINDS)
    for folder in (_PACKAGE / kind, _PACKAGE.parent / kind):
        if folder.is_dir() and any(folder.glob("*.toml")):
            return folder
    return None


def builtin_names(kind: str) -> list[str]:
    """Names (file stems) of the built-in ``kind`` files, sorted.

    Parameters
    ----------
    kind : {"problems", "solvers"}

    Returns
    -------
    list of str

    Raises
    ------
    TypeError, ValueError
        ``"kind: expected 'problems' or 'solvers', got ..."``.
    """
    folder = builtin_dir(kind)
    return sorted(p.stem for p in folder.glob("*.toml")) if folder else []


def builtin_path(kind: str, name: str) -> Path | None:
    """Path of the built-in file ``name``, or ``None`` when there is none."""
    folder = builtin_dir(kind)
    if folder is None or name not in builtin_names(kind):
        return None
    return folder / f"{name}.toml"
