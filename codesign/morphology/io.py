"""Read and write morphologies as JSON, ``.npy`` (n x 3) and CSV (x, y, z columns).

JSON: ``{"directions": [[x, y, z], ...], "force_limits": [...]}`` with ``force_limits``
optional (default 375 N per leg); extra keys written by :func:`save` (name, generator,
params, seed) are read back when present. CSV: columns ``x,y,z`` and optionally ``force_limit``,
named in a header line or, without one, in that order. ``.npy`` cannot hold limits, so saving non-default ones there is an error.
Writes go to a temporary file that is renamed into place.
"""

from __future__ import annotations

import csv
import io as _io
import json
from pathlib import Path

import numpy as np

from codesign.errors import MorphologyError
from codesign.fileio import atomic_path, atomic_write_text
from codesign.morphology.core import DEFAULT_FORCE_LIMIT_N, Morphology, check_leg_limit
from codesign.limits import LIMITS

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

    size_limit = LIMITS["file_bytes"]
    try:
        size = path.stat().st_size
        if size > size_limit.value:  # before reading: a layout of up to the leg limit is a few kB
            raise MorphologyError(f"{path}: a morphology file of at most {size_limit.value} bytes "
                                  f"({size_limit.how()}), got {size}")
        if suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
        else:
            text = path.read_text(encoding="utf-8")
    except MorphologyError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise MorphologyError(f"{path}: cannot read: {exc}") from None
    if suffix == ".npy":
        # Validated outside the try: a MorphologyError is a ValueError and must not be re-wrapped.
        _check_legs(path, len(arr) if arr.ndim else 0)
        return _from_file(path, arr)
    if suffix == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MorphologyError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
        except RecursionError:  # the decoder recurses per level of nesting: [[[[...]]]]
            raise MorphologyError(f"{path}: JSON nested too deeply to be a morphology") from None
        if not isinstance(doc, dict) or "directions" not in doc:
            raise MorphologyError(f"{path}: expected an object with key 'directions'")
        unknown = set(doc) - {"directions", "force_limits", "name", "generator", "params", "seed"}
        if unknown:
            raise MorphologyError(f"{path}: unknown key {sorted(unknown)[0]!r}; expected directions, force_limits")
        meta = {k: doc[k] for k in ("name", "generator", "params", "seed") if doc.get(k) is not None}
        if not isinstance(meta.get("params", {}), dict):
            raise MorphologyError(f"{path}: params: expected an object, got {type(meta['params']).__name__}")
        if isinstance(doc["directions"], list):
            _check_legs(path, len(doc["directions"]))
        return _from_file(path, doc["directions"], doc.get("force_limits"), **meta)
    # CSV: a first line of 3 or 4 numbers means no header (the columns are x, y, z[, force_limit])
    first = next(csv.reader(_io.StringIO(text)), [])
    if len(first) in (3, 4) and all(_is_number(c) for c in first):
        names = ["x", "y", "z", "force_limit"][:len(first)]
        text = ",".join(names) + "\n" + text
    reader = csv.DictReader(_io.StringIO(text))
    cols = [c.strip().lower() for c in (reader.fieldnames or [])]
    if not {"x", "y", "z"} <= set(cols):
        raise MorphologyError(f"{path}: expected CSV columns x, y, z (and optionally force_limit), got {cols}")
    rows = []
    for row in reader:
        rows.append({(k or "").strip().lower(): v for k, v in row.items()})
        _check_legs(path, len(rows))
    try:
        d = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
        f = np.array([float(r["force_limit"]) for r in rows]) if "force_limit" in cols else None
    except (TypeError, ValueError) as exc:
        raise MorphologyError(f"{path}: non-numeric value: {exc}") from None
    return _from_file(path, d.reshape(-1, 3), f)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_legs(path: Path, n: int) -> None:

    check_leg_limit(n, str(path))


def save(morphology: Morphology, path: str | Path) -> Path:
    """Write ``morphology`` to ``path`` in the format given by its suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        atomic_write_text(path, json.dumps(morphology.to_dict(), indent=2))
    elif suffix == ".npy":
        # .npy holds directions only; refusing beats reading back different limits later.
        if np.any(morphology.force_limits != DEFAULT_FORCE_LIMIT_N):
            raise MorphologyError(f"{path}: .npy stores directions only and would drop the force limits; "
                                  f"use .json or .csv")
        with atomic_path(path) as tmp:
            np.save(tmp, morphology.directions)
    elif suffix == ".csv":
        buf = _io.StringIO()
        w = csv.writer(buf)
        w.writerow(["x", "y", "z", "force_limit"])
        for d, f in zip(morphology.directions, morphology.force_limits):
            w.writerow([repr(float(d[0])), repr(float(d[1])), repr(float(d[2])), repr(float(f))])
        atomic_write_text(path, buf.getvalue())
    else:
        raise MorphologyError(f"{path}: unsupported file type {suffix or '(none)'}; expected one of {', '.join(FORMATS)}")
    return path
