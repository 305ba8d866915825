r"""Wing planforms and blade elements for the CDAM (thesis section 2.2, eq. 2.12-2.23).

Wing frame (the same as the CFD data, see :mod:`flap_ros.core.frames`): x chordwise, positive toward
the leading edge; y spanwise from the root (the hinge / pivot, y = 0) to the tip; z the wing normal.
The feathering (rotation) axis is the line x = 0, z = 0, and blade-element points lie at (0, r, 0).
Everything in a :class:`WingGeometry` is SI (metres); the Fourier files and the parametric shape
parameters are in units of the wing length R.

Three ways to a :class:`WingGeometry`:

- :func:`load_fourier_wing` reads a WABBIT/FLUSI wing-shape file (``type=fourier``) into a
  :class:`FourierWingShape`; :func:`blade_elements` cuts it into N spanwise strips.
- :class:`ContourPlanform` holds any closed outline (for instance digitized points, or an analytic
  test shape) and goes through the same :func:`blade_elements`.
- :func:`parametric_planform` builds a wing from the morphology of Table 2.1 (R, c_m) with a
  beta-distribution chord (Ellington 1984) and a straight rotation axis at a fixed chord fraction.

Blade elements. The span [y_root, y_tip] actually covered by the outline is split into N strips of
equal width. Element i has midpoint ``r_m[i]`` and width ``dr_m[i]``; ``x_le_m[i]`` and
``x_te_m[i]`` are the *strip averages* of the leading-edge curve f_l(r) and of the trailing-edge curve
f_t(r) (signed x; f_t < 0 behind the axis), and ``chord_m[i] = x_le_m[i] - x_te_m[i]``. With strip
averages ``sum(chord_m * dr_m)`` is the planform area for every N (the rounded wing ends, where
c(r) ~ sqrt(r - r_root), cost no accuracy), and the midpoint sums of r-weighted quantities such as
S2 = sum(c r^2 dr) converge as O(N^-2). The strip averages of the Fourier outline are computed
exactly on a dense polygon of the outline (2^15 vertices by default; polygon error ~1e-8 relative).
"""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy import special

__all__ = [
    "WingShapeError",
    "FourierWingShape",
    "ContourPlanform",
    "WingGeometry",
    "SpanIntegrals",
    "load_fourier_wing",
    "blade_elements",
    "outline_edges",
    "parametric_planform",
    "beta_chord_parameters",
    "ellington_r1_from_r2",
    "PARAMETRIC_DEFAULTS",
    "DEFAULT_N_ELEMENTS",
]

#: Default number of blade elements. With strip-averaged edges the area is exact for any N; r2 of the
#: digitized bumblebee wings converges as N^-2 (tests/core/test_wing_geometry.py::test_convergence_with_n_elements
#: checks it and how close N = 50 is).
DEFAULT_N_ELEMENTS = 50

#: Defaults of :func:`parametric_planform`, each with its source (not taken from the digitized wing files).
PARAMETRIC_DEFAULTS = {
    "r2_hat": {
        "value": 0.55,
        "source": "nondimensional radius of the second moment of wing area r2(S) of bumblebees, "
                  "Ellington (1984) Phil. Trans. R. Soc. Lond. B 305:17-40 (morphological parameters) "
                  "and Dudley & Ellington (1990) J. exp. Biol. 148:19-52 (Bombus spp.)",
    },
    "le_fraction": {
        "value": 0.25,
        "source": "rotation axis at one quarter of the local chord behind the leading edge, the "
                  "convention of the quasi-steady / CFD insect-wing literature (e.g. Sun & Tang 2002, "
                  "J. exp. Biol. 205:55-70; Sun & Du 2003, J. exp. Biol. 206:3065-3083, which uses it "
                  "for a bumblebee model wing); Ellington (1984) gives no chordwise axis position",
    },
    "r1_from_r2": {
        "value": "r1 = (r2 / 0.929) ** (1 / 0.732)",
        "source": "Ellington (1984) correlation between the radii of the first and second moments "
                  "of wing area, r2(S) = 0.929 r1(S)^0.732, inverted for r1",
    },
}

_N_CONTOUR = 2 ** 15


class WingShapeError(ValueError):
    """A wing-shape file or planform is missing a key, malformed or not a valid outline.

    Attributes
    ----------
    source : str
        File (or other source) of the shape.
    key : str
        Offending key, e.g. ``ai_wings`` ("" when the problem is not tied to one key).
    """

    def __init__(self, source: str, key: str, message: str):
        self.source = str(source)
        self.key = key
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        super().__init__(where + message)


# --------------------------------------------------------------------------------------------------
# Outlines
# --------------------------------------------------------------------------------------------------

class Outline(Protocol):
    """Anything :func:`blade_elements` can cut: a closed planform outline in units of R."""

    source: str

    def contour(self, n_points: int = _N_CONTOUR) -> tuple[np.ndarray, np.ndarray]:
        """Closed outline ``(x, y)``, each shape ``(n,)``, wing frame, units of R (no repeated end)."""


@dataclasses.dataclass(frozen=True, eq=False)
class FourierWingShape:
    r"""Wing outline as a Fourier series of the radius about a centre (WABBIT/FLUSI ``type=fourier``).

    In the wing frame, lengths in units of the wing length R:

    .. math::
        \theta = \operatorname{atan2}(y - y_{0w}, x - x_{0w}) + \pi \in [0, 2\pi), \qquad
        R(\theta) = \frac{a_0}{2} + \sum_{i=1}^{n} [a_i \cos(i\theta) + b_i \sin(i\theta)],

        x = x_{0w} - R(\theta)\cos\theta, \qquad y = y_{0w} - R(\theta)\sin\theta .

    Attributes
    ----------
    a0 : float
        Constant term (the series uses a0/2), units of R.
    ai, bi : tuple of float, length n
        Cosine and sine coefficients, units of R.
    x0, y0 : float
        Centre of the polar description, wing frame, units of R.
    source : str
        Where the coefficients came from (file path), for messages and provenance.
    """

    a0: float
    ai: tuple
    bi: tuple
    x0: float
    y0: float
    source: str = "<fourier>"

    def __post_init__(self):
        ai = tuple(float(v) for v in self.ai)
        bi = tuple(float(v) for v in self.bi)
        if len(ai) != len(bi):
            raise WingShapeError(self.source, "bi_wings",
                                 f"has {len(bi)} coefficients but ai_wings has {len(ai)}")
        for key, vals in (("a0_wings", (self.a0,)), ("ai_wings", ai), ("bi_wings", bi),
                          ("x0w", (self.x0,)), ("y0w", (self.y0,))):
            if not all(math.isfinite(float(v)) for v in vals):
                raise WingShapeError(self.source, key, "non-finite value")
        object.__setattr__(self, "ai", ai)
        object.__setattr__(self, "bi", bi)
        object.__setattr__(self, "a0", float(self.a0))
        object.__setattr__(self, "x0", float(self.x0))
        object.__setattr__(self, "y0", float(self.y0))
        rmin = float(np.min(self.radius(np.linspace(0.0, 2 * np.pi, 4096, endpoint=False))))
        if not rmin > 0.0:
            raise WingShapeError(self.source, "ai_wings",
                                 f"the radius R(theta) of the series is not positive everywhere "
                                 f"(min {rmin:.4g}); not a valid outline")

    def radius(self, theta) -> np.ndarray:
        """R(theta) in units of R; ``theta`` (rad) of any shape, result of the same shape."""
        theta = np.asarray(theta, dtype=float)
        k = np.arange(1, len(self.ai) + 1)
        kt = theta[..., None] * k
        return 0.5 * self.a0 + np.cos(kt) @ np.asarray(self.ai) + np.sin(kt) @ np.asarray(self.bi)

    def contour(self, n_points: int = _N_CONTOUR) -> tuple[np.ndarray, np.ndarray]:
        """Outline sampled at ``n_points`` equally spaced theta, ``(x, y)`` each ``(n_points,)``, units of R."""
        theta = np.linspace(0.0, 2 * np.pi, int(n_points), endpoint=False)
        rad = self.radius(theta)
        return self.x0 - rad * np.cos(theta), self.y0 - rad * np.sin(theta)


@dataclasses.dataclass(frozen=True, eq=False)
class ContourPlanform:
    """A planform given by a closed polygon outline (wing frame, units of R).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Vertices in order (either sense), without repeating the first vertex at the end.
        x chordwise toward the leading edge, y spanwise from the pivot.
    source : str
        Description for messages and provenance.
    """

    x: np.ndarray
    y: np.ndarray
    source: str = "<contour>"

    def __post_init__(self):
        x = np.array(self.x, dtype=float).ravel()
        y = np.array(self.y, dtype=float).ravel()
        if x.shape != y.shape or x.size < 3:
            raise WingShapeError(self.source, "", f"outline needs >= 3 vertices with matching x and y "
                                                  f"(got {x.size} and {y.size})")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise WingShapeError(self.source, "", "outline has non-finite vertices")
        x.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)

    def contour(self, n_points: int = _N_CONTOUR) -> tuple[np.ndarray, np.ndarray]:
        """The polygon's own vertices ``(x, y)`` (``n_points`` is ignored)."""
        return self.x, self.y


# --------------------------------------------------------------------------------------------------
# WABBIT / FLUSI ini reader
# --------------------------------------------------------------------------------------------------

_REQUIRED = ("a0_wings", "ai_wings", "bi_wings", "x0w", "y0w")
_FLOAT_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?$")


def _parse_float(token: str, source: str, key: str) -> float:
    tok = token.strip()
    if not _FLOAT_RE.match(tok):
        raise WingShapeError(source, key, f"malformed number {tok!r}")
    return float(tok.replace("d", "e").replace("D", "e"))


def _parse_ini(text: str, source: str) -> dict[str, str]:
    """Key -> raw value of the [Wing] section (or of the whole file when it has no [Wing] section)."""
    entries: list[tuple[str | None, str, str, int]] = []
    section = None
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        lineno = i + 1
        i += 1
        if not line or line[0] in ";#!%":
            continue
        if line.startswith("[") and "]" in line:
            section = line[1:line.index("]")].strip().lower()
            continue
        if "=" not in line:
            raise WingShapeError(source, "", f"line {lineno}: expected 'key=value', got {line!r}")
        key, value = line.split("=", 1)
        key = key.strip().lower()
        value = value.strip()
        if "(/" in value:
            # Fortran array constructor, possibly continued over several lines
            while "/)" not in value and i < len(lines):
                nxt = lines[i].strip()
                if "=" in nxt or nxt.startswith("["):
                    break                                   # the next entry begins: array left open
                value += " " + nxt
                i += 1
            if "/)" not in value:
                raise WingShapeError(source, key, f"array starting on line {lineno} is not closed by '/)'")
            value = value[:value.index("/)") + 2]
        else:
            for c in ";#":
                if c in value:
                    value = value[:value.index(c)]
            value = value.strip()
        entries.append((section, key, value, lineno))
    sections = {s for s, _, _, _ in entries}
    wanted = [e for e in entries if e[0] == "wing"] if "wing" in sections else entries
    out: dict[str, str] = {}
    seen: dict[str, int] = {}
    for _, key, value, lineno in wanted:
        if key in out:
            raise WingShapeError(source, key, f"given twice (lines {seen[key]} and {lineno})")
        out[key] = value
        seen[key] = lineno
    return out


def _parse_array(value: str, source: str, key: str) -> tuple[float, ...]:
    v = value.strip()
    if not (v.startswith("(/") and v.endswith("/)")):
        raise WingShapeError(source, key, f"expected a Fortran array '(/ a b c /)', got {v[:40]!r}")
    body = v[2:-2].replace(",", " ").split()
    if not body:
        raise WingShapeError(source, key, "empty coefficient array")
    return tuple(_parse_float(t, source, key) for t in body)


def load_fourier_wing(path: str | Path) -> FourierWingShape:
    """Read a WABBIT/FLUSI wing-shape file (``type=fourier``) into a :class:`FourierWingShape`.

    Tolerant of comments (lines starting with ``;``, ``#``, ``!``, ``%``; text after ``;`` on a
    scalar line), blank lines, section headers, arrays continued over several lines, and extra keys.
    When the file has a ``[Wing]`` section only that section is read. Strict about the shape itself:
    ``a0_wings``, ``ai_wings``, ``bi_wings``, ``x0w``, ``y0w`` must each be present once and be
    well-formed numbers, ``ai_wings`` and ``bi_wings`` must have the same length (and match
    ``nfft_wings`` if given), ``type`` (if given) must be ``fourier``, and R(theta) must stay positive.

    Parameters
    ----------
    path : str or Path
        The ``.ini`` file.

    Returns
    -------
    FourierWingShape
        Coefficients in units of the wing length R, ``source`` set to the path.

    Raises
    ------
    WingShapeError
        (a ``ValueError``) naming the file and the key that is missing or malformed.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise WingShapeError(source, "", f"cannot read wing-shape file ({exc})") from exc
    kv = _parse_ini(text, source)
    if "type" in kv and kv["type"].strip().lower() != "fourier":
        raise WingShapeError(source, "type", f"only type=fourier is supported, got {kv['type']!r}")
    missing = [k for k in _REQUIRED if k not in kv]
    if missing:
        raise WingShapeError(source, missing[0], "missing (required: " + ", ".join(_REQUIRED) + ")")
    a0 = _parse_float(kv["a0_wings"], source, "a0_wings")
    ai = _parse_array(kv["ai_wings"], source, "ai_wings")
    bi = _parse_array(kv["bi_wings"], source, "bi_wings")
    if len(ai) != len(bi):
        raise WingShapeError(source, "bi_wings", f"has {len(bi)} coefficients but ai_wings has {len(ai)}")
    if "nfft_wings" in kv:
        n = _parse_float(kv["nfft_wings"], source, "nfft_wings")
        if n != len(ai):
            raise WingShapeError(source, "nfft_wings", f"is {n:g} but ai_wings has {len(ai)} coefficients")
    x0 = _parse_float(kv["x0w"], source, "x0w")
    y0 = _parse_float(kv["y0w"], source, "y0w")
    return FourierWingShape(a0=a0, ai=ai, bi=bi, x0=x0, y0=y0, source=source)


# --------------------------------------------------------------------------------------------------
# Blade elements
# --------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SpanIntegrals:
    r"""Spanwise sums over the blade elements (SI), the wing-shape factors of eq. 2.13-2.17.

    All are midpoint sums ``sum_i g(r_i) dr_i`` with strip-averaged chord and edges, r from the pivot.

    Attributes
    ----------
    c_dr : float
        sum c dr = S, area (m^2).
    c_r_dr : float
        sum c r dr = S1, first moment of area about the pivot (m^3).
    c_r2_dr : float
        sum c r^2 dr = S2, second moment of area (m^4); translational terms 2.13, 2.15 in hover.
    c2_dr : float
        sum c^2 dr (m^3); rotational circulation 2.14 and added mass 2.17 (first term).
    c2_r_dr : float
        sum c^2 r dr (m^4); 2.14 and 2.17 with a velocity / acceleration proportional to r.
    edge3_dr : float
        sum (f_l^3 + f_t^3) dr (m^4), f_t signed (negative behind the axis); rotational drag 2.16.
    edge3_r_dr : float
        sum (f_l^3 + f_t^3) r dr (m^5); its moment about the pivot.
    edge_c2_dr : float
        sum (f_l + f_t) c^2 dr (m^4); added mass 2.17, second term.
    xa_dr : float
        sum (f_l^2 - f_t^2)/2 dr (m^3), first chordwise moment of area about the rotation axis
        (positive when more area lies ahead of the axis); ``xa_dr / c_dr`` is the chordwise centroid.
    """

    c_dr: float
    c_r_dr: float
    c_r2_dr: float
    c2_dr: float
    c2_r_dr: float
    edge3_dr: float
    edge3_r_dr: float
    edge_c2_dr: float
    xa_dr: float


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class WingGeometry:
    """Blade-element description of one (rigid, flat) wing in the wing frame, SI units.

    Parameters
    ----------
    r_m : array, shape (N,)
        Element midpoints, distance from the pivot along the span (m), strictly increasing.
    dr_m : array, shape (N,)
        Element widths (m), positive; the elements tile [r_m - dr_m/2, r_m + dr_m/2] without gaps.
    chord_m : array, shape (N,)
        Local chord c = f_l - f_t (m), strip average, non-negative.
    x_le_m : array, shape (N,)
        Leading edge f_l, signed chordwise x of the LE (m), strip average.
    x_te_m : array, shape (N,)
        Trailing edge f_t, signed chordwise x of the TE (m), negative behind the rotation axis.
    length_m : float
        Wing length R (m): the unit of the shape description, pivot to the nominal tip.
    source : str
        Provenance (file path or parametric description).

    Attributes
    ----------
    area_m2 : float
        S = sum c dr (m^2).
    r1_m, r2_m : float
        Radii of the first moment S1/S and of gyration sqrt(S2/S) of the area about the pivot (m).
    mean_chord_m : float
        S / R (m).
    aspect_ratio : float
        R^2 / S of one wing (= R / mean chord).
    root_m, tip_m : float
        Inner and outer ends of the element strip (m).
    integrals : SpanIntegrals
        Spanwise sums for the quasi-steady terms.
    """

    r_m: np.ndarray
    dr_m: np.ndarray
    chord_m: np.ndarray
    x_le_m: np.ndarray
    x_te_m: np.ndarray
    length_m: float
    source: str = ""
    area_m2: float = dataclasses.field(init=False)
    r1_m: float = dataclasses.field(init=False)
    r2_m: float = dataclasses.field(init=False)
    mean_chord_m: float = dataclasses.field(init=False)
    aspect_ratio: float = dataclasses.field(init=False)
    root_m: float = dataclasses.field(init=False)
    tip_m: float = dataclasses.field(init=False)
    integrals: SpanIntegrals = dataclasses.field(init=False)

    def __post_init__(self):
        arrs = {}
        for name in ("r_m", "dr_m", "chord_m", "x_le_m", "x_te_m"):
            a = _readonly(getattr(self, name))
            if a.ndim != 1 or a.size == 0:
                raise WingShapeError(self.source, name, f"must be a non-empty 1-D array, got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise WingShapeError(self.source, name, "has non-finite values")
            arrs[name] = a
        n = arrs["r_m"].size
        for name, a in arrs.items():
            if a.size != n:
                raise WingShapeError(self.source, name, f"has {a.size} elements, r_m has {n}")
        r, dr, c, fl, ft = (arrs[k] for k in ("r_m", "dr_m", "chord_m", "x_le_m", "x_te_m"))
        length = float(self.length_m)
        if not (math.isfinite(length) and length > 0):
            raise WingShapeError(self.source, "length_m", f"must be positive and finite, got {self.length_m!r}")
        if np.any(dr <= 0):
            raise WingShapeError(self.source, "dr_m", "element widths must be positive")
        if np.any(r - 0.5 * dr < -1e-12 * length):
            raise WingShapeError(self.source, "r_m", "elements reach inside the pivot (r < 0)")
        if n > 1 and not np.allclose(r[1:] - 0.5 * dr[1:], r[:-1] + 0.5 * dr[:-1], rtol=0, atol=1e-9 * length):
            raise WingShapeError(self.source, "r_m", "elements must be sorted and tile the span without gaps")
        if np.any(c < -1e-12 * length):
            raise WingShapeError(self.source, "chord_m", "negative chord")
        if not np.allclose(c, fl - ft, rtol=0, atol=1e-9 * length):
            raise WingShapeError(self.source, "chord_m", "must equal x_le_m - x_te_m")
        for k, a in arrs.items():
            object.__setattr__(self, k, a)
        object.__setattr__(self, "length_m", length)
        area = float(np.sum(c * dr))
        if not area > 0:
            raise WingShapeError(self.source, "chord_m", "zero planform area")
        ints = SpanIntegrals(
            c_dr=area,
            c_r_dr=float(np.sum(c * r * dr)),
            c_r2_dr=float(np.sum(c * r ** 2 * dr)),
            c2_dr=float(np.sum(c ** 2 * dr)),
            c2_r_dr=float(np.sum(c ** 2 * r * dr)),
            edge3_dr=float(np.sum((fl ** 3 + ft ** 3) * dr)),
            edge3_r_dr=float(np.sum((fl ** 3 + ft ** 3) * r * dr)),
            edge_c2_dr=float(np.sum((fl + ft) * c ** 2 * dr)),
            xa_dr=float(np.sum(0.5 * (fl ** 2 - ft ** 2) * dr)),
        )
        object.__setattr__(self, "integrals", ints)
        object.__setattr__(self, "area_m2", area)
        object.__setattr__(self, "r1_m", ints.c_r_dr / area)
        object.__setattr__(self, "r2_m", math.sqrt(ints.c_r2_dr / area))
        object.__setattr__(self, "mean_chord_m", area / length)
        object.__setattr__(self, "aspect_ratio", length ** 2 / area)
        object.__setattr__(self, "root_m", float(r[0] - 0.5 * dr[0]))
        object.__setattr__(self, "tip_m", float(r[-1] + 0.5 * dr[-1]))

    @property
    def n_elements(self) -> int:
        """Number of blade elements N."""
        return int(self.r_m.size)

    def summary(self) -> dict:
        """Scalar properties, SI and in units of R (``*_hat``), as a plain dict (for tables / JSON)."""
        R = self.length_m
        return {
            "source": self.source, "n_elements": self.n_elements, "length_m": R,
            "area_m2": self.area_m2, "mean_chord_m": self.mean_chord_m, "r1_m": self.r1_m,
            "r2_m": self.r2_m, "root_m": self.root_m, "tip_m": self.tip_m,
            "aspect_ratio": self.aspect_ratio,
            "area_hat": self.area_m2 / R ** 2, "r1_hat": self.r1_m / R, "r2_hat": self.r2_m / R,
            "root_hat": self.root_m / R, "tip_hat": self.tip_m / R,
            # area-weighted share of the chord ahead of the rotation axis, sum(f_l dr) / S
            "le_fraction": float(np.sum(self.x_le_m * self.dr_m)) / self.area_m2,
        }


def _edge_chains(x: np.ndarray, y: np.ndarray, source: str):
    """Split a closed outline into its leading- and trailing-edge chains, each sorted root -> tip."""
    n = x.size
    i0 = int(np.argmin(y))
    i1 = int(np.argmax(y))
    if y[i1] - y[i0] <= 0:
        raise WingShapeError(source, "", "outline has no spanwise extent")
    idx = np.arange(n)
    roll = np.roll(idx, -i0)                     # starts at the root vertex
    k1 = int(np.nonzero(roll == i1)[0][0])
    chain_a = roll[:k1 + 1]                      # root -> tip one way round
    chain_b = np.r_[roll[k1:], roll[:1]][::-1]   # root -> tip the other way round
    out = []
    span = y[i1] - y[i0]
    for ch in (chain_a, chain_b):
        yc, xc = y[ch], x[ch]
        if np.any(np.diff(yc) < -1e-12 * span):
            raise WingShapeError(source, "", "outline is not y-monotone: a spanwise station crosses the "
                                             "outline more than twice, so there is no single leading and "
                                             "trailing edge per blade element")
        yc = np.maximum.accumulate(yc)
        out.append((yc, xc))
    # the leading-edge chain is the one with the larger integral of x dy
    ia = _cumulative(*out[0], np.array([y[i1]]))[0]
    ib = _cumulative(*out[1], np.array([y[i1]]))[0]
    le, te = (out[0], out[1]) if ia >= ib else (out[1], out[0])
    return le, te, float(y[i0]), float(y[i1])


def _cumulative(yc: np.ndarray, xc: np.ndarray, yq: np.ndarray) -> np.ndarray:
    """Exact integral of the piecewise-linear x(y) of a chain from its first vertex to each ``yq``."""
    dy = np.diff(yc)
    seg = 0.5 * (xc[1:] + xc[:-1]) * dy
    cum = np.r_[0.0, np.cumsum(seg)]
    j = np.clip(np.searchsorted(yc, yq, side="right") - 1, 0, yc.size - 2)
    t = np.clip(yq - yc[j], 0.0, None)
    t = np.minimum(t, dy[j])
    slope = np.divide(xc[j + 1] - xc[j], dy[j], out=np.zeros_like(t), where=dy[j] > 0)
    return cum[j] + xc[j] * t + 0.5 * slope * t ** 2


def blade_elements(shape: Outline, n_elements: int = DEFAULT_N_ELEMENTS, *, length_m: float,
                   n_contour: int = _N_CONTOUR) -> WingGeometry:
    """Cut a planform outline into N blade elements of equal width over its actual span.

    Parameters
    ----------
    shape : FourierWingShape or ContourPlanform
        Outline in units of R (anything with ``contour(n_points) -> (x, y)`` and ``source``).
    n_elements : int
        Number of spanwise elements N (>= 1).
    length_m : float
        Wing length R (m): the outline is scaled by this factor into metres.
    n_contour : int
        Vertices used to sample a Fourier outline (ignored for a polygon).

    Returns
    -------
    WingGeometry
        Elements on [y_root, y_tip] * R (the root is where the outline begins, not the pivot);
        ``x_le_m``/``x_te_m`` are strip averages of f_l and f_t (see the module docstring).

    Raises
    ------
    WingShapeError
        If the outline is not y-monotone on each side, or arguments are out of range.
    """
    src = getattr(shape, "source", "<outline>")
    if int(n_elements) != n_elements or n_elements < 1:
        raise WingShapeError(src, "n_elements", f"must be a positive integer, got {n_elements!r}")
    length = float(length_m)
    if not (math.isfinite(length) and length > 0):
        raise WingShapeError(src, "length_m", f"must be positive and finite, got {length_m!r}")
    x, y = shape.contour(int(n_contour))
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    (yl, xl), (yt, xt), y_root, y_tip = _edge_chains(x, y, src)
    if y_root < -1e-12:
        raise WingShapeError(src, "", f"outline reaches inside the pivot (y_min = {y_root:.4g} < 0)")
    y_root = max(y_root, 0.0)
    edges = np.linspace(y_root, y_tip, int(n_elements) + 1)
    dy = np.diff(edges)
    fl = np.diff(_cumulative(yl, xl, edges)) / dy
    ft = np.diff(_cumulative(yt, xt, edges)) / dy
    return WingGeometry(r_m=0.5 * (edges[1:] + edges[:-1]) * length, dr_m=dy * length,
                        chord_m=(fl - ft) * length, x_le_m=fl * length, x_te_m=ft * length,
                        length_m=length, source=src)


def outline_edges(shape: Outline, y, n_contour: int = _N_CONTOUR) -> tuple[np.ndarray, np.ndarray]:
    """Point values of the leading and trailing edges f_l(y), f_t(y) (units of R) at stations ``y``.

    ``y`` of any shape, units of R; stations outside the outline's span give NaN.
    """
    x, yy = shape.contour(int(n_contour))
    (yl, xl), (yt, xt), y_root, y_tip = _edge_chains(np.asarray(x, float), np.asarray(yy, float),
                                                      getattr(shape, "source", "<outline>"))
    y = np.asarray(y, dtype=float)
    fl = np.interp(y, yl, xl)
    ft = np.interp(y, yt, xt)
    out = (y < y_root) | (y > y_tip)
    return np.where(out, np.nan, fl), np.where(out, np.nan, ft)


# --------------------------------------------------------------------------------------------------
# Parametric planform (Ellington 1984 beta-distribution chord)
# --------------------------------------------------------------------------------------------------

def ellington_r1_from_r2(r2_hat: float) -> float:
    """Nondimensional radius of the first moment of area from that of the second moment.

    Ellington (1984) found, over many insect wings, r2(S) = 0.929 r1(S)^0.732; inverted here:
    r1 = (r2 / 0.929) ** (1 / 0.732). (Written the other way round, r1 = 0.929 r2^0.732 would give
    r1 > r2, impossible for any wing since r1 <= r2.)
    """
    return (float(r2_hat) / 0.929) ** (1.0 / 0.732)


def beta_chord_parameters(r2_hat: float, root_offset_hat: float = 0.0,
                          r1_hat: float | None = None) -> tuple[float, float, float]:
    r"""Beta-distribution exponents (p, q) of a chord profile with given area moments (Ellington 1984).

    The chord is :math:`c \propto s^{p-1}(1-s)^{q-1}` on :math:`s = (\hat r - \hat r_0)/(1 - \hat r_0)`,
    :math:`\hat r_0` the root offset. For a beta density, :math:`E[s] = p/(p+q)` and
    :math:`E[s^2] = p(p+1)/((p+q)(p+q+1))`. The targets are the radii about the pivot:
    :math:`\hat r_1 = \hat r_0 + (1-\hat r_0)E[s]`,
    :math:`\hat r_2^2 = \hat r_0^2 + 2\hat r_0(1-\hat r_0)E[s] + (1-\hat r_0)^2E[s^2]`, so with
    :math:`m = E[s]`, :math:`v = E[s^2] - m^2`: :math:`p = m\,[m(1-m)/v - 1]`,
    :math:`q = (1-m)[m(1-m)/v - 1]` (Ellington 1984; for :math:`\hat r_0 = 0`, m = r1, v = r2^2 - r1^2).

    Parameters
    ----------
    r2_hat : float
        Radius of gyration of the area about the pivot / R.
    root_offset_hat : float
        Start of the wing (chord 0) / R, in [0, r1_hat).
    r1_hat : float, optional
        Radius of the first moment / R; default from :func:`ellington_r1_from_r2`.

    Returns
    -------
    (r1_hat, p, q) : tuple of float

    Raises
    ------
    ValueError
        When no beta profile has these moments (r1 >= r2, or a non-positive p or q).
    """
    r2 = float(r2_hat)
    r0 = float(root_offset_hat)
    if not (0.0 < r2 < 1.0):
        raise ValueError(f"r2_hat must be in (0, 1), got {r2_hat!r}")
    if not (0.0 <= r0 < r2):
        raise ValueError(f"root_offset_hat must be in [0, r2_hat), got {root_offset_hat!r}")
    r1 = ellington_r1_from_r2(r2) if r1_hat is None else float(r1_hat)
    if not (r0 < r1 < r2):
        raise ValueError(f"need root_offset_hat < r1_hat < r2_hat, got r0={r0:g}, r1={r1:g}, r2={r2:g}")
    span = 1.0 - r0
    m = (r1 - r0) / span
    es2 = (r2 ** 2 - 2 * r0 * r1 + r0 ** 2) / span ** 2
    v = es2 - m ** 2
    if not v > 0:
        raise ValueError(f"r1_hat={r1:g}, r2_hat={r2:g}, root_offset_hat={r0:g}: no spread of area")
    k = m * (1 - m) / v - 1.0
    p, q = m * k, (1 - m) * k
    if not (p > 0 and q > 0):
        raise ValueError(f"r1_hat={r1:g}, r2_hat={r2:g}, root_offset_hat={r0:g} give beta exponents "
                         f"p={p:.4g}, q={q:.4g}; both must be positive")
    return r1, p, q


def parametric_planform(length_m: float, mean_chord_m: float,
                        r2_hat: float = PARAMETRIC_DEFAULTS["r2_hat"]["value"],
                        le_fraction: float = PARAMETRIC_DEFAULTS["le_fraction"]["value"],
                        root_offset_hat: float = 0.0, n_elements: int = DEFAULT_N_ELEMENTS,
                        r1_hat: float | None = None) -> WingGeometry:
    r"""A wing from the morphology of Table 2.1 (R, c_m): beta-distribution chord, straight axis.

    Chord (Ellington 1984): :math:`c(\hat r) = c_0\, s^{p-1}(1-s)^{q-1}`,
    :math:`s = (\hat r - \hat r_0)/(1-\hat r_0)`, with p, q from :func:`beta_chord_parameters`
    (r1 from Ellington's r2(S) = 0.929 r1(S)^0.732 unless given) and c_0 such that the area is
    R c_m. Edges: :math:`f_l = \lambda c`, :math:`f_t = -(1-\lambda) c`, λ = ``le_fraction``
    (the rotation axis runs a fraction λ of the local chord behind the leading edge).
    Element values are exact strip averages (regularised incomplete beta function), so the area is
    R c_m for every N; r1 and r2 converge to their targets as O(N^-2).

    Defaults (sources in :data:`PARAMETRIC_DEFAULTS`, none taken from the digitized wing files):
    ``r2_hat = 0.55``, bumblebee r2(S) of Ellington (1984) / Dudley & Ellington (1990);
    ``le_fraction = 0.25``, quarter-chord rotation axis of the quasi-steady literature.
    Thesis values for B. ignitus (Table 2.1): R = 15.2 mm, c_m = 4.1 mm.

    Parameters
    ----------
    length_m : float
        Wing length R (m).
    mean_chord_m : float
        Mean chord c_m = S / R (m).
    r2_hat : float
        Radius of gyration of the area about the pivot, / R.
    le_fraction : float
        Fraction of the local chord ahead of the rotation axis, in [0, 1].
    root_offset_hat : float
        Pivot-to-root distance / R (chord is zero there), in [0, r1).
    n_elements : int
        Number of blade elements N, equal widths over [root_offset_hat, 1] R.
    r1_hat : float, optional
        Radius of the first moment / R (default: Ellington's relation).

    Returns
    -------
    WingGeometry
    """
    R = float(length_m)
    cm = float(mean_chord_m)
    lam = float(le_fraction)
    src = "parametric_planform"
    if not (math.isfinite(R) and R > 0):
        raise WingShapeError(src, "length_m", f"must be positive, got {length_m!r}")
    if not (math.isfinite(cm) and cm > 0):
        raise WingShapeError(src, "mean_chord_m", f"must be positive, got {mean_chord_m!r}")
    if not (0.0 <= lam <= 1.0):
        raise WingShapeError(src, "le_fraction", f"must be in [0, 1], got {le_fraction!r}")
    if int(n_elements) != n_elements or n_elements < 1:
        raise WingShapeError(src, "n_elements", f"must be a positive integer, got {n_elements!r}")
    try:
        r1, p, q = beta_chord_parameters(r2_hat, root_offset_hat, r1_hat)
    except ValueError as exc:
        raise WingShapeError(src, "r2_hat", str(exc)) from None
    r0 = float(root_offset_hat)
    span = 1.0 - r0
    s_edges = np.linspace(0.0, 1.0, int(n_elements) + 1)
    ds = np.diff(s_edges)
    # area = R^2 * span * c0_hat * B(p, q) = R * c_m ; strip average of the beta profile via betainc
    frac = np.diff(special.betainc(p, q, s_edges))           # share of the area in each strip
    area = R * cm
    dr = ds * span * R
    chord = frac * area / dr
    r = (r0 + 0.5 * (s_edges[1:] + s_edges[:-1]) * span) * R
    source = (f"parametric_planform(R={R:.6g} m, c_m={cm:.6g} m, r2_hat={float(r2_hat):.4g}, r1_hat={r1:.4g}, "
              f"p={p:.4g}, q={q:.4g}, le_fraction={lam:.4g}, root_offset_hat={r0:.4g})")
    return WingGeometry(r_m=r, dr_m=dr, chord_m=chord, x_le_m=lam * chord, x_te_m=-(1.0 - lam) * chord,
                        length_m=R, source=source)
