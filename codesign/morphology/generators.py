"""Leg-direction generators and the ``SPEC`` strings that name them.

Accepted specs (see :func:`parse`):

- ``tetrahedron``, ``octahedron``, ``cube``, ``icosahedron``, ``dodecahedron``,
  ``rhombic_triacontahedron``: legs along the vertex directions of the polyhedron;
- ``thomson:N[:SEED]``: N legs at a minimum of the Thomson energy (sum of 1/r between unit
  points), best of several deterministic starts;
- ``fibonacci:N``: the N-point spherical Fibonacci lattice;
- ``random:N[:SEED]``: N directions uniform on the sphere;
- ``perturbed:BASE:SCALE[:SEED]``: the layout BASE (any spec above) with every leg turned by
  an isotropic Gaussian angle of standard deviation SCALE radians per tangent axis;
- ``squashed:BASE:FACTOR``: BASE with z scaled by FACTOR in (0, 1] and re-normalised, which
  crowds legs towards the equator (a deliberately anisotropic family);
- ``band:BASE:HEIGHT``: BASE with z compressed linearly into ``|z| <= HEIGHT`` (azimuths kept,
  area-preserving, so an even base stays evenly spread inside the band);
- a path to a ``.json``, ``.npy`` or ``.csv`` file (see :mod:`codesign.morphology.io`);
- ``NAME[:ARG...]`` for a generator registered with :func:`register_generator` (a plug-in's).
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import optimize

from codesign.errors import MorphologyError, UserError, did_you_mean
from codesign.fileio import atomic_path
from codesign.morphology import io
from codesign.morphology.core import Morphology, check_leg_limit
from codesign.registry import Registry, calling_module

__all__ = [
    "POLYHEDRA",
    "KNOWN_THOMSON_MINIMA",
    "polyhedron",
    "thomson",
    "thomson_energy",
    "write_thomson_table",
    "fibonacci",
    "random_directions",
    "perturbed",
    "squashed",
    "band",
    "parse",
    "ACCEPTED_SPECS",
    "GENERATORS",
    "Generator",
    "GeneratorCall",
    "register_generator",
    "accepted_specs",
]

_PHI = (1.0 + math.sqrt(5.0)) / 2.0

#: Thomson energies (sum of 1/r, unit sphere) of the known global minima.
KNOWN_THOMSON_MINIMA = {
    12: 49.165253058,
    20: 150.881568334,
    32: 412.261274651,
    40: 660.675278835,
}

def _cyclic(points: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    out = []
    for x, y, z in points:
        out += [(x, y, z), (z, x, y), (y, z, x)]
    return out


def _signs(*values: float) -> list[tuple[float, ...]]:
    """Every sign combination of the non-zero entries."""
    combos: list[tuple[float, ...]] = [()]
    for v in values:
        combos = [c + (s * v,) for c in combos for s in ((1.0, -1.0) if v != 0 else (1.0,))]
    return combos


def _icosahedron(dual: bool = False) -> np.ndarray:
    """Icosahedron vertices; ``dual=True`` gives the one whose vertices are the face centres
    of :func:`_dodecahedron` (the two lattices of a rhombic triacontahedron)."""
    a, b = (_PHI, 1.0) if dual else (1.0, _PHI)
    return np.array(_cyclic([p for p in _signs(0.0, a, b)]))  # type: ignore[arg-type]


def _dodecahedron() -> np.ndarray:
    cube = _signs(1.0, 1.0, 1.0)
    rest = _cyclic([p for p in _signs(0.0, 1.0 / _PHI, _PHI)])  # type: ignore[arg-type]
    return np.array(cube + rest)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


POLYHEDRA = {
    "tetrahedron": lambda: np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], dtype=float),
    "octahedron": lambda: np.vstack([np.eye(3), -np.eye(3)]),
    "cube": lambda: np.array(_signs(1.0, 1.0, 1.0)),
    "icosahedron": _icosahedron,
    "dodecahedron": _dodecahedron,
    # 12 five-fold (icosahedron) and 20 three-fold (dodecahedron) vertices of dual orientation;
    # as leg directions only the unit directions matter, so the two radii need not match.
    "rhombic_triacontahedron": lambda: np.vstack([_unit(_icosahedron(dual=True)), _unit(_dodecahedron())]),
}


def polyhedron(name: str) -> Morphology:
    """Legs along the vertex directions of a named polyhedron (see ``POLYHEDRA``)."""
    try:
        make = POLYHEDRA[name]
    except KeyError:
        raise MorphologyError(f"unknown polyhedron {name!r}; accepted: {', '.join(POLYHEDRA)}") from None
    return Morphology(_unit(make()), name=name, generator="polyhedron", params={"spec": name})


def thomson_energy(directions: np.ndarray) -> float:
    """Sum over leg pairs of 1 / |d_i - d_j| for unit directions (the Thomson energy)."""
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    i, j = np.triu_indices(len(d), 1)
    r = np.linalg.norm(d[i] - d[j], axis=1)
    with np.errstate(divide="ignore"):
        return float(np.sum(1.0 / r))


def _thomson_objective(y: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    """Energy and gradient for unconstrained points y projected onto the sphere."""
    y = y.reshape(n, 3)
    norms = np.linalg.norm(y, axis=1, keepdims=True)
    x = y / norms
    diff = x[:, None, :] - x[None, :, :]
    r2 = np.einsum("ijk,ijk->ij", diff, diff)
    np.fill_diagonal(r2, 1.0)
    inv_r = 1.0 / np.sqrt(r2)
    np.fill_diagonal(inv_r, 0.0)
    energy = 0.5 * inv_r.sum()
    grad_x = -np.einsum("ij,ijk->ik", inv_r**3, diff)
    # Chain rule through x = y / |y|: drop the radial part, scale by 1/|y|.
    grad_y = (grad_x - np.sum(grad_x * x, axis=1, keepdims=True) * x) / norms
    return float(energy), grad_y.ravel()


def _thomson_local(start: np.ndarray) -> tuple[float, np.ndarray]:
    n = len(start)
    res = optimize.minimize(
        _thomson_objective, start.ravel(), args=(n,), jac=True, method="L-BFGS-B",
        options={"maxiter": 20000, "gtol": 1e-12, "ftol": 1e-15, "maxcor": 30},
    )
    x = _unit(res.x.reshape(n, 3))
    return thomson_energy(x), x


def _canonical_orientation(x: np.ndarray) -> np.ndarray:
    """Rotate so the layout's inertia axes align with x, y, z (ties broken deterministically)."""
    x = x - 0.0
    _, vecs = np.linalg.eigh(x.T @ x)
    vecs = vecs[:, ::-1]
    # Fix the sign of each axis by the third moment, then make it right-handed.
    for k in range(3):
        if np.sum((x @ vecs[:, k]) ** 3) < -1e-12:
            vecs[:, k] = -vecs[:, k]
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] = -vecs[:, 2]
    return x @ vecs


#: The packaged layouts (``codesign/data``): what :func:`thomson` computes at seed 0 and 12 starts for
#: ``THOMSON_TABLE_LEGS``, read instead of recomputed (1-4 core-s a layout, once per process: every
#: Ray worker and test process paid it). Written by :func:`write_thomson_table`.
THOMSON_TABLE = "thomson.npz"
THOMSON_TABLE_LEGS = range(4, 49)


@functools.lru_cache(maxsize=1)
def _thomson_table() -> dict[int, tuple[float, bytes]]:
    path = resources.files("codesign") / "data" / THOMSON_TABLE
    if not path.is_file():
        return {}
    with path.open("rb") as f, np.load(f) as z:
        return {int(k[1:]): (float(z[f"e{k[1:]}"]), np.ascontiguousarray(z[k], dtype=np.float64).tobytes())
                for k in z.files if k.startswith("x")}


def write_thomson_table(path: str | Path, leg_counts=THOMSON_TABLE_LEGS) -> Path:
    """Compute the seed-0, 12-start layout of every leg count in ``leg_counts`` (never the table) and
    write them to ``path`` (``.npz``: ``x{N}`` the (N, 3) directions, ``e{N}`` the energy)."""
    arrays = {}
    for n in leg_counts:
        energy, raw = _thomson_search(int(n), 0, 12)
        arrays[f"x{n}"], arrays[f"e{n}"] = np.frombuffer(raw).reshape(int(n), 3), np.float64(energy)
    path = Path(path)
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)
    return path


@functools.lru_cache(maxsize=256)
def _thomson_cached(n: int, seed: int, n_starts: int) -> tuple[float, bytes]:
    if seed == 0 and n_starts == 12 and n in _thomson_table():
        return _thomson_table()[n]
    return _thomson_search(n, seed, n_starts)


def _thomson_search(n: int, seed: int, n_starts: int) -> tuple[float, bytes]:
    """The best of ``n_starts`` L-BFGS polishes (energy, directions' bytes in the inertia frame)."""
    rng = np.random.default_rng([seed, n])
    starts = [fibonacci(n).directions] + [_unit(rng.standard_normal((n, 3))) for _ in range(n_starts - 1)]
    best_e, best_x = math.inf, None
    for start in starts:
        e, x = _thomson_local(np.asarray(start))
        if e < best_e - 1e-12:
            best_e, best_x = e, x
    assert best_x is not None
    return best_e, _canonical_orientation(best_x).tobytes()


def thomson(n: int, seed: int = 0, n_starts: int = 12) -> Morphology:
    """N legs at the lowest Thomson energy found from ``n_starts`` starts.

    The first start is the Fibonacci lattice, the others are uniform random points drawn from
    ``seed``; each is polished with L-BFGS. The result is rotated into its inertia frame, so
    equal seeds give identical layouts. For N in ``KNOWN_THOMSON_MINIMA`` the default settings
    reach the published minimum to 1e-8.
    """
    n = _check_count(n, "thomson")
    check_leg_limit(n, "thomson")  # its energy and gradient hold (n, n, 3) arrays
    if n_starts < 1:
        raise MorphologyError(f"thomson: n_starts must be >= 1, got {n_starts}")
    energy, raw = _thomson_cached(n, int(seed), int(n_starts))
    x = np.frombuffer(raw).reshape(n, 3)
    return Morphology(
        x, name=f"thomson-{n}", generator="thomson",
        params={"spec": f"thomson:{n}" + (f":{seed}" if seed else ""), "n": n, "n_starts": n_starts, "energy": energy},
        seed=int(seed),
    )


def fibonacci(n: int) -> Morphology:
    """The N-point spherical Fibonacci lattice (golden-angle spiral, equal-area z bands)."""
    n = _check_count(n, "fibonacci")
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = 2.0 * math.pi * k / _PHI
    r = np.sqrt(1.0 - z**2)
    d = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    return Morphology(d, name=f"fibonacci-{n}", generator="fibonacci", params={"spec": f"fibonacci:{n}", "n": n})


def random_directions(n: int, seed: int = 0) -> Morphology:
    """N directions drawn uniformly on the sphere (normalised Gaussians) from ``seed``."""
    n = _check_count(n, "random")
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    return Morphology(d, name=f"random-{n}-{seed}", generator="random",
                      params={"spec": f"random:{n}:{seed}", "n": n}, seed=int(seed))


def rotate_tangent(directions: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Move unit ``directions`` (n, 3) along great circles by tangent vectors (n, 3).

    The tangent vectors are projected onto each direction's tangent plane first; the
    rotation angle is their length in radians (the sphere's exponential map).
    """
    d = np.asarray(directions, dtype=np.float64)
    t = tangent - np.sum(tangent * d, axis=1, keepdims=True) * d
    angle = np.linalg.norm(t, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(angle > 1e-15, t / angle, 0.0)
    return np.cos(angle) * d + np.sin(angle) * axis


def perturbed(base: Morphology, scale_rad: float, seed: int = 0) -> Morphology:
    """``base`` with isotropic Gaussian angular noise of ``scale_rad`` radians per axis.

    Each leg is moved along a great circle by a tangent vector whose two components are
    N(0, scale_rad^2); small scales keep the symmetric layout's isotropy, large scales tend to
    uniform random directions, which spans a range of isotropy at a fixed leg count.
    """
    if not (math.isfinite(scale_rad) and scale_rad >= 0):
        raise MorphologyError(f"perturbed: scale must be a non-negative number of radians, got {scale_rad}")
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((base.n_legs, 3)) * scale_rad
    d = rotate_tangent(base.directions, noise)
    spec = f"perturbed:{base.spec}:{float(scale_rad)!r}:{seed}"  # repr: the spec must rebuild it exactly
    return Morphology(d, base.force_limits, name=f"{base.name}~{scale_rad:g}#{seed}", generator="perturbed",
                      params={"spec": spec, "base": base.spec, "scale_rad": float(scale_rad)}, seed=int(seed))


def squashed(base: Morphology, factor: float) -> Morphology:
    """``base`` with its z components scaled by ``factor`` in (0, 1], then re-normalised.

    Legs crowd towards the xy-plane, so the robot pushes weakly along z: a controlled way to
    reach low isotropy with many legs.
    """
    if not (math.isfinite(factor) and 0 < factor <= 1):
        raise MorphologyError(f"squashed: factor must be in (0, 1], got {factor}")
    d = base.directions * np.array([1.0, 1.0, factor])
    spec = f"squashed:{base.spec}:{float(factor)!r}"
    return Morphology(d, base.force_limits, name=f"{base.name}/z{factor:g}", generator="squashed",
                      params={"spec": spec, "base": base.spec, "factor": float(factor)}, seed=base.seed)


def band(base: Morphology, height: float) -> Morphology:
    """``base`` with z compressed linearly into ``[-height, height]``, azimuths kept.

    The map z -> height z (x, y rescaled onto the sphere) scales every area by ``height``, so an
    evenly spread base stays evenly spread inside the band; a leg exactly at the north (south)
    pole goes to azimuth 0 (pi).
    The robot pushes weakly along z: eta falls roughly as 0.78 * height for a Fibonacci base.
    """
    if not (math.isfinite(height) and 0 < height <= 1):
        raise MorphologyError(f"band: height must be in (0, 1], got {height}")
    d = base.directions
    z = height * d[:, 2]
    rho = np.hypot(d[:, 0], d[:, 1])
    new_rho = np.sqrt(np.maximum(1.0 - z**2, 0.0))
    at_pole = rho < 1e-12
    scale = np.divide(new_rho, rho, out=np.zeros_like(rho), where=~at_pole)
    xy = d[:, :2] * scale[:, None]
    # A pole has no azimuth; send north to +x and south to -x so antipodal legs stay antipodal.
    xy[at_pole] = np.column_stack([np.sign(z[at_pole]) * new_rho[at_pole], np.zeros(int(at_pole.sum()))])
    spec = f"band:{base.spec}:{float(height)!r}"
    return Morphology(np.column_stack([xy, z]), base.force_limits, name=f"{base.name}|band{height:g}", generator="band",
                      params={"spec": spec, "base": base.spec, "height": float(height)}, seed=base.seed)


def _check_count(n: int | str, what: str) -> int:
    if isinstance(n, (bool, float)) or not isinstance(n, (int, np.integer, str)):
        raise MorphologyError(f"{what}: leg count must be an integer, got {n!r}")
    try:
        value = int(n)
    except ValueError:
        raise MorphologyError(f"{what}: leg count must be an integer, got {n!r}") from None
    if value < 4:
        raise MorphologyError(f"{what}: leg count must be >= 4, got {value}")
    return value


def _count_arg(token: str, what: str) -> int:
    """A spec's leg count, within the limit (the Python functions take any size; a SPEC string or file,
    which any user can type, is bounded before its (n, n) pairwise arrays are made)."""
    value = _check_count(token, what)
    check_leg_limit(value, what)
    return value


#: Seeds go to numpy's SeedSequence, which takes integers >= 0; the study's seeds stop at 2**32 - 1.
_SEED_MAX = 2**32 - 1


def _int(token: str, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise MorphologyError(f"{what} must be an integer, got {token!r}") from None


def _seed(token: str, what: str) -> int:
    value = _int(token, what)
    if not 0 <= value <= _SEED_MAX:
        raise MorphologyError(f"{what} must be an integer in [0, {_SEED_MAX}], got {token!r}")
    return value


def _float(token: str, what: str) -> float:
    try:
        return float(token)
    except ValueError:
        raise MorphologyError(f"{what} must be a number, got {token!r}") from None


def _is_int(token: str) -> bool:
    try:
        int(token)
        return True
    except ValueError:
        return False


#: Longest spec string and deepest BASE nesting (perturbed:perturbed:...) that :func:`parse` reads: a
#: nested BASE may be read two ways, so each level can double the work.
_MAX_SPEC_CHARS = 1000
_MAX_NESTING = 8


def _exists(text: str, file: bool = False) -> bool:
    """Whether ``text`` names an existing path (a name too long or with a NUL byte names none)."""
    try:
        return Path(text).is_file() if file else Path(text).exists()
    except (OSError, ValueError):
        return False


@dataclass(frozen=True)
class GeneratorCall:
    """One use of a generator in a SPEC string: ``NAME:ARG:ARG...``, as its factory receives it.

    Attributes:
      text: the whole spec (for messages).
      args: the colon-separated arguments after the name (a nested BASE keeps its own colons).
      base: reads a nested BASE spec (one level deeper: nesting is bounded).
    """

    text: str
    args: tuple[str, ...]
    base: Callable[[str], Morphology]


@dataclass(frozen=True)
class Generator:
    """A morphology generator as a SPEC string names it.

    Attributes:
      name: the SPEC's head (before the first colon), lower case.
      build: ``build(call) -> Morphology`` for a :class:`GeneratorCall`.
      usage: the forms it takes (``thomson:N[:SEED]``), for the list of accepted specs.
      description: one line.
    """

    name: str
    build: Callable[[GeneratorCall], Morphology]
    usage: str
    description: str = ""


#: The morphology-generator registry: a SPEC's head -> :class:`Generator` (:func:`register_generator`).
GENERATORS: Registry[Generator] = Registry("generator", plural="morphology generators")


def register_generator(name: str, build: Callable[[GeneratorCall], Morphology], *, usage: str | None = None,
                       description: str = "", replace: bool = False, origin: str | None = None) -> Generator:
    """Make the SPEC ``NAME[:ARG...]`` build ``build(GeneratorCall)``, everywhere a SPEC is accepted.

    ``usage`` lists its forms (default: the bare name). ``replace=True`` redefines a name registered
    from the same plug-in or module (:mod:`codesign.registry`)."""
    if not isinstance(name, str) or name != name.lower() or ":" in name or Path(name).suffix:
        raise UserError(f"a generator name is lower case, without a colon or a file suffix, got {name!r}")
    if not callable(build):
        raise UserError(f"generator {name!r}: build must be callable, got {build!r}")
    entry = Generator(name, build, usage or name, description)
    return GENERATORS.register(name, entry, origin=origin, replace=replace, caller=calling_module())


def accepted_specs() -> str:
    """Every SPEC form the registered generators take, and the file forms."""
    return ", ".join(g.usage for g in GENERATORS.values()) + ", or a .json/.npy/.csv file"


def _polyhedron_spec(call: GeneratorCall) -> Morphology:
    head = call.text.partition(":")[0].lower()
    if call.args:
        raise MorphologyError(f"{call.text!r}: polyhedron {head!r} takes no arguments")
    return polyhedron(head)


def _thomson_spec(call: GeneratorCall) -> Morphology:
    args = call.args
    if len(args) not in (1, 2):
        raise MorphologyError(f"{call.text!r}: expected thomson:N[:SEED]")
    return thomson(_count_arg(args[0], "thomson"), seed=_seed(args[1], "thomson seed") if len(args) == 2 else 0)


def _fibonacci_spec(call: GeneratorCall) -> Morphology:
    if len(call.args) != 1:
        raise MorphologyError(f"{call.text!r}: expected fibonacci:N")
    return fibonacci(_count_arg(call.args[0], "fibonacci"))


def _random_spec(call: GeneratorCall) -> Morphology:
    args = call.args
    if len(args) not in (1, 2):
        raise MorphologyError(f"{call.text!r}: expected random:N[:SEED]")
    return random_directions(_count_arg(args[0], "random"), seed=_seed(args[1], "random seed") if len(args) == 2 else 0)


def _perturbed_spec(call: GeneratorCall) -> Morphology:
    args = call.args
    if len(args) < 2:
        raise MorphologyError(f"{call.text!r}: expected perturbed:BASE:SCALE[:SEED]")
    # BASE may itself contain colons (thomson:20), so read SCALE and SEED from the right.
    # Fall back to "no SEED" only when BASE does not parse with one; a bad SCALE must report
    # itself rather than be re-read as part of BASE, and when neither reading of BASE parses
    # the first reading's error is the one that names the user's BASE.
    if len(args) >= 3 and _is_int(args[-1]):
        try:
            base = call.base(":".join(args[:-2]))
        except MorphologyError as exc:
            try:
                base = call.base(":".join(args[:-1]))
            except MorphologyError:
                raise exc from None
            return perturbed(base, _float(args[-1], "perturbed scale"), seed=0)
        return perturbed(base, _float(args[-2], "perturbed scale"), seed=_seed(args[-1], "perturbed seed"))
    return perturbed(call.base(":".join(args[:-1])), _float(args[-1], "perturbed scale"), seed=0)


def _squashed_spec(call: GeneratorCall) -> Morphology:
    if len(call.args) < 2:
        raise MorphologyError(f"{call.text!r}: expected squashed:BASE:FACTOR")
    return squashed(call.base(":".join(call.args[:-1])), _float(call.args[-1], "squashed factor"))


def _band_spec(call: GeneratorCall) -> Morphology:
    if len(call.args) < 2:
        raise MorphologyError(f"{call.text!r}: expected band:BASE:HEIGHT")
    return band(call.base(":".join(call.args[:-1])), _float(call.args[-1], "band height"))


for _name in POLYHEDRA:
    register_generator(_name, _polyhedron_spec, description=f"legs along the vertex directions of the {_name}")
register_generator("thomson", _thomson_spec, usage="thomson:N[:SEED]",
                   description="N legs at a minimum of the Thomson energy")
register_generator("fibonacci", _fibonacci_spec, usage="fibonacci:N", description="the N-point spherical Fibonacci lattice")
register_generator("random", _random_spec, usage="random:N[:SEED]", description="N directions uniform on the sphere")
register_generator("perturbed", _perturbed_spec, usage="perturbed:BASE:SCALE[:SEED]",
                   description="BASE with every leg turned by a Gaussian angle of SCALE radians")
register_generator("squashed", _squashed_spec, usage="squashed:BASE:FACTOR",
                   description="BASE with z scaled by FACTOR and re-normalised")
register_generator("band", _band_spec, usage="band:BASE:HEIGHT", description="BASE with z compressed into |z| <= HEIGHT")

#: The SPEC forms of the built-in generators (:func:`accepted_specs` adds the registered ones).
ACCEPTED_SPECS = accepted_specs()


def parse(spec: str | Path, _depth: int = 0) -> Morphology:
    """Build a morphology from a generator spec string or a file path (see module docs); the
    generator is looked up in :data:`GENERATORS`, so a plug-in's generator is a SPEC too."""
    if isinstance(spec, Path):
        return io.load(spec)
    text = str(spec).strip()
    if not text:
        raise MorphologyError(f"empty morphology spec; accepted: {accepted_specs()}")
    if len(text) > _MAX_SPEC_CHARS:
        raise MorphologyError(f"a morphology spec of at most {_MAX_SPEC_CHARS} characters, got {len(text)}")
    if _depth > _MAX_NESTING:
        raise MorphologyError(f"{text[:60]!r}: at most {_MAX_NESTING} nested BASE layouts")
    suffix = Path(text).suffix.lower()
    if suffix in (".json", ".npy", ".csv"):
        if not _exists(text, file=True):
            raise MorphologyError(f"{text}: no such file; accepted: {accepted_specs()}")
        return io.load(Path(text))
    head, _, rest = text.partition(":")
    generator = GENERATORS.find(head.lower())
    if generator is not None:
        call = GeneratorCall(text, tuple(rest.split(":")) if rest else (), lambda base: parse(base, _depth + 1))
        return generator.build(call)
    if _exists(text):
        raise MorphologyError(f"{text}: unsupported file type {suffix or '(none)'}; expected .json, .npy or .csv")
    raise MorphologyError(f"unknown morphology {text!r}; accepted: {accepted_specs()}"
                          f"{did_you_mean(head.lower(), GENERATORS)}")
