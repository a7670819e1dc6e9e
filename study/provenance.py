"""Which code ran: a fingerprint of the toolkit's source, recorded in every session.

The version number changes only at a release; a simulated study depends on every line of
the simulation (the person model, the learners, the arm) and on the data files shipped
with it (the fitted populations). ``source_sha256`` hashes them all, so a study run before
a change of the code can be told from one run after it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from pathlib import Path

PACKAGES = ("study", "analysis")
SOURCE_SUFFIXES = (".py", ".toml")
"""What counts as source: the modules and the data files the packages ship (populations)."""


@functools.cache
def source_sha256() -> str:
    """SHA-256 over the relative path and bytes of every source file of the ``study`` and
    ``analysis`` packages, in sorted order (hex). Computed once per process."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        # found, not imported: recording a session must not load the analysis
        root = Path(importlib.util.find_spec(package).origin).resolve().parent
        files = sorted(p for p in root.rglob("*")
                       if p.suffix in SOURCE_SUFFIXES and p.is_file()
                       and "__pycache__" not in p.parts)
        for path in files:
            relative = f"{package}/{path.relative_to(root).as_posix()}"
            data = path.read_bytes()
            # length-prefixed, so no two different file sets hash alike
            digest.update(f"{relative}\0{len(data)}\0".encode())
            digest.update(data)
    return digest.hexdigest()
