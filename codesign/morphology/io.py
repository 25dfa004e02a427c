"""Read and write morphologies as JSON, ``.npy`` (n x 3) and CSV (x, y, z columns).

JSON: ``{"directions": [[x, y, z], ...], "force_limits": [...]}`` with ``force_limits``
optional (default 375 N per leg); extra keys written by :func:`save` (name, generator,
params, seed) are read back when present. CSV: a header with ``x,y,z`` and optionally
``force_limit``. Writes go to a temporary file that is renamed into place.
"""

from __future__ import annotations

import csv
import io as _io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from codesign.errors import MorphologyError
from codesign.morphology.core import Morphology

__all__ = ["load", "save", "FORMATS"]

FORMATS = (".json", ".npy", ".csv")


def _from_file(path: Path, directions, force_limits=None, **meta) -> Morphology:
    meta.setdefault("name", path.stem)
    meta.setdefault("generator", "file")
    params = dict(meta.pop("params", None) or {})
    params.setdefault("spec", str(path))
    try:
        return Morphology(directions, force_limits, params=params, **meta)
    except MorphologyError as exc:
        raise MorphologyError(f"{path}: {exc}") from None


def load(path: str | Path) -> Morphology:
    """Read a morphology from ``path``; the format follows the suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise MorphologyError(f"{path}: unsupported file type {suffix or '(none)'}; expected one of {', '.join(FORMATS)}")
    if not path.is_file():
        raise MorphologyError(f"{path}: no such file")
    try:
        if suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
            return _from_file(path, arr)
        text = path.read_text()
    except (OSError, ValueError) as exc:
        raise MorphologyError(f"{path}: cannot read: {exc}") from None
    if suffix == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MorphologyError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
        if not isinstance(doc, dict) or "directions" not in doc:
            raise MorphologyError(f"{path}: expected an object with key 'directions'")
        unknown = set(doc) - {"directions", "force_limits", "name", "generator", "params", "seed"}
        if unknown:
            raise MorphologyError(f"{path}: unknown key {sorted(unknown)[0]!r}; expected directions, force_limits")
        meta = {k: doc[k] for k in ("name", "generator", "params", "seed") if doc.get(k) is not None}
        return _from_file(path, doc["directions"], doc.get("force_limits"), **meta)
    # CSV
    reader = csv.DictReader(_io.StringIO(text))
    cols = [c.strip().lower() for c in (reader.fieldnames or [])]
    if not {"x", "y", "z"} <= set(cols):
        raise MorphologyError(f"{path}: expected CSV columns x, y, z (and optionally force_limit), got {cols}")
    rows = [{k.strip().lower(): v for k, v in row.items()} for row in reader]
    try:
        d = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
        f = np.array([float(r["force_limit"]) for r in rows]) if "force_limit" in cols else None
    except (TypeError, ValueError) as exc:
        raise MorphologyError(f"{path}: non-numeric value: {exc}") from None
    return _from_file(path, d.reshape(-1, 3), f)


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save(morphology: Morphology, path: str | Path) -> Path:
    """Write ``morphology`` to ``path`` in the format given by its suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        data = json.dumps(morphology.to_dict(), indent=2).encode()
        _atomic_write(path, lambda fh: fh.write(data))
    elif suffix == ".npy":
        _atomic_write(path, lambda fh: np.save(fh, morphology.directions))
    elif suffix == ".csv":
        buf = _io.StringIO()
        w = csv.writer(buf)
        w.writerow(["x", "y", "z", "force_limit"])
        for d, f in zip(morphology.directions, morphology.force_limits):
            w.writerow([repr(float(d[0])), repr(float(d[1])), repr(float(d[2])), repr(float(f))])
        data = buf.getvalue().encode()
        _atomic_write(path, lambda fh: fh.write(data))
    else:
        raise MorphologyError(f"{path}: unsupported file type {suffix or '(none)'}; expected one of {', '.join(FORMATS)}")
    return path
