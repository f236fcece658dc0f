"""The manifest: one procedure a line (a path or a glob, or several files of one procedure
separated by ``;``), relative to the manifest's folder; blank lines and ``#`` comments skipped."""

from __future__ import annotations

import glob
import hashlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path


class ManifestError(Exception):
    """The manifest cannot be read."""


@dataclass(frozen=True)
class Procedure:
    """One line of the manifest."""

    line_no: int
    #: The line as written.
    line: str
    #: Its files, absolute, in the order given (a glob's matches sorted).
    files: tuple[str, ...]
    #: Why the line names no usable file (a glob that matches nothing), else None.
    error: str | None = None

    @property
    def id(self) -> str:
        """The folder of its results: the first file's stem and a short hash of the absolute
        paths (two procedures with a file of the same name do not collide)."""
        names = self.files or (self.line,)
        digest = hashlib.sha256("\n".join(names).encode()).hexdigest()[:8]
        stem = Path(names[0]).stem or "procedure"
        return f"{stem}-{digest}"


def _is_glob(part: str) -> bool:
    return any(c in part for c in "*?[")


def parse_line(line_no: int, line: str, folder: Path) -> Procedure:
    """The procedure of one manifest line (already stripped, not blank, not a comment)."""
    files: list[str] = []
    for part in (p.strip() for p in line.split(";")):
        if not part:
            continue
        path = Path(os.path.expanduser(part))
        if not path.is_absolute():
            path = folder / path
        if _is_glob(part):
            matches = sorted(glob.glob(str(path), recursive=True))
            if not matches:
                return Procedure(line_no, line, tuple(files), f"no file matches {part!r}")
            files.extend(os.path.abspath(m) for m in matches)
        else:
            files.append(os.path.abspath(path))
    if not files:
        return Procedure(line_no, line, (), "the line names no file")
    return Procedure(line_no, line, tuple(files))


def read_manifest(path: str | os.PathLike) -> list[Procedure]:
    """Every procedure of the manifest, in order; a line naming the same files as an earlier
    one is left out (its results would count twice)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ManifestError(f"{path}: {e}") from e
    folder = path.resolve().parent
    procedures: list[Procedure] = []
    seen: dict[str, int] = {}
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        p = parse_line(line_no, line, folder)
        if p.id in seen:
            print(
                f"note: {path}:{line_no} names the same files as line {seen[p.id]}; left out",
                file=sys.stderr,
            )
            continue
        seen[p.id] = line_no
        procedures.append(p)
    return procedures
