"""Building blocks of the pairs tables, COLMAP's pair generators and the pairs summary.

Private: import the public names from :mod:`heritage_survey.flown.pairs`. Images are handled by
their integer rank in name order (:class:`_Images`); a pairs table is built from rank
arrays once, at the end (:func:`_frame`, :func:`_table`), its string columns taken in
Arrow from the sorted names.

The baselines on the same images table follow COLMAP's pair generators (checked against
pycolmap 4.2.1): :func:`pairs_exhaustive`, :func:`pairs_spatial`, :func:`pairs_sequential`.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from scipy.spatial import cKDTree

from .._checks import integer, number
from ..errors import ParameterError, TableError
from ..tables import Column, TableSchema, validate

log = logging.getLogger("heritage_survey.flown.pairs")

#: Pair kinds, strongest first: the order that decides a row's ``kind``.
KINDS = ("station", "convergent", "lateral", "vertical", "cross", "spatial", "sequential", "exhaustive")
_BIT = {k: 1 << i for i, k in enumerate(KINDS)}

# image_name uniqueness is checked on the sorted names (cheaper than a hash pass)
_POSITIONED = TableSchema(
    "images",
    (
        Column("image_name", "str", "file name, unique"),
        Column("x_m", "float", "local position", nullable=True),
        Column("y_m", "float", "local position", nullable=True),
        Column("z_m", "float", "local position", nullable=True),
    ),
)
_NAMED = TableSchema("images", (Column("image_name", "str", "file name, unique"),))
_STR = pd.StringDtype("pyarrow", na_value=np.nan)


# ----------------------------------------------------------------------------- images
class _Images:
    """The images in name order: ``order`` (rank -> input row), sorted names, positions."""

    def __init__(self, images: pd.DataFrame, where: str, *, positions: bool | None) -> None:
        has_xyz = isinstance(images, pd.DataFrame) and all(c in images.columns for c in ("x_m", "y_m", "z_m"))
        schema = _POSITIONED if (positions or (positions is None and has_xyz)) else _NAMED
        validate(images, schema, where=where)
        label = f"images table ({where})"
        col = images["image_name"]
        arrow = _arrow_names(col, label)
        self.n = len(col)
        if arrow is not None:
            self.order = pc.sort_indices(arrow).to_numpy().astype(np.int64)  # stable, UTF-8 byte order
            self.arrow = arrow.take(pa.array(self.order))
            self._names: np.ndarray | None = None
            same = pc.equal(self.arrow[1:], self.arrow[:-1]).to_numpy(zero_copy_only=False) if self.n > 1 else None
        else:  # strings Arrow cannot encode (lone surrogates): Python's order
            names = col.to_numpy(dtype=object)
            self.order = np.argsort(names, kind="stable")
            self._names = names[self.order]
            self.arrow = None
            same = self._names[1:] == self._names[:-1] if self.n > 1 else None
        if same is not None and same.any():
            dup = np.zeros(self.n, bool)
            dup[self.order] = np.r_[same, False] | np.r_[False, same]
            bad = list(images.index[dup][:5])
            more = int(dup.sum()) - len(bad)
            raise TableError(f"{label}: 'image_name' must be unique; duplicates at rows "
                             + ", ".join(map(repr, bad)) + (f" and {more} more" if more > 0 else ""))
        if schema is _POSITIONED:
            xyz = images[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float64, na_value=np.nan)[self.order]
        else:
            xyz = np.full((self.n, 3), np.nan)
        self.xyz = xyz
        self.has_pos = np.isfinite(xyz).all(axis=1)

    @property
    def names(self) -> np.ndarray:
        """Sorted names as a numpy object array (built on first use)."""
        if self._names is None:
            self._names = self.arrow.to_numpy(zero_copy_only=False).astype(object)
        return self._names

    def name_list(self, ranks: np.ndarray) -> list[str]:
        if self.arrow is None:
            return [str(v) for v in self.names[ranks]]
        return self.arrow.take(pa.array(np.asarray(ranks, np.int64))).to_pylist()


def _arrow_names(col: pd.Series, label: str) -> pa.Array | None:
    """The names as an Arrow large_string array; TableError unless all are strings."""
    if not len(col):
        return pa.array([], type=pa.large_string())
    if pd.api.types.is_object_dtype(col.dtype) or not pd.api.types.is_string_dtype(col.dtype):
        values = col.to_numpy(dtype=object)
        if pd.api.types.infer_dtype(values, skipna=False) != "string":
            raise TableError(f"{label}: column 'image_name' must hold strings")
        source: object = values
    else:
        source = col.array
    try:
        arr = pa.array(source, type=pa.large_string(), from_pandas=True)
    except (pa.ArrowException, UnicodeError):
        return None
    return arr.combine_chunks() if isinstance(arr, pa.ChunkedArray) else arr


# ----------------------------------------------------------------------------- tables
def _frame(imgs: _Images, a: np.ndarray, b: np.ndarray, kind_bits: np.ndarray, step: np.ndarray,
           score: np.ndarray) -> pd.DataFrame:
    """One row per pair (a < b, name ranks), kinds merged (bits OR, step max, score fmax), sorted."""
    a, b, bits, step, score = _merge(np.asarray(a, np.int64), np.asarray(b, np.int64),
                                     np.asarray(kind_bits, np.int64), np.asarray(step, np.int64),
                                     np.asarray(score, np.float64), imgs.n)
    return _table(imgs, a, b, bits, step, score, _distance(imgs.xyz, a, b))


def _merge(a: np.ndarray, b: np.ndarray, bits: np.ndarray, step: np.ndarray, score: np.ndarray,
           n: int) -> tuple[np.ndarray, ...]:
    """Order each pair (a < b), sort by (a, b) and merge repeated pairs."""
    swap = a > b
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    key = a * max(n, 1) + b
    if len(key) and not (key[1:] > key[:-1]).all():
        o = np.argsort(key, kind="stable")
        key, bits, step, score = key[o], bits[o], step[o], score[o]
        first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        bits = np.bitwise_or.reduceat(bits, first)
        step = np.maximum.reduceat(step, first)
        score = np.fmax.reduceat(score, first)
        key = key[first]
    return key // max(n, 1), key % max(n, 1), bits, step, score


def _distance(xyz: np.ndarray, a: np.ndarray, b: np.ndarray, chunk: int = 1 << 16) -> np.ndarray:
    """|xyz[b] - xyz[a]| per pair, in chunks (the same arithmetic as numpy's norm)."""
    out = np.empty(len(a))
    for s in range(0, len(a), chunk):
        out[s:s + chunk] = np.linalg.norm(xyz[b[s:s + chunk]] - xyz[a[s:s + chunk]], axis=1)
    return out


def _table(imgs: _Images, a: np.ndarray, b: np.ndarray, bits: np.ndarray, step: np.ndarray,
           score: np.ndarray, distance: np.ndarray) -> pd.DataFrame:
    """The pairs table of sorted, merged rank pairs; string columns built last, in Arrow."""
    count = np.zeros(1 << len(KINDS), np.int64)
    for s in range(0, len(bits), 1 << 20):  # in slices: bincount would copy to intp
        count += np.bincount(bits[s:s + (1 << 20)], minlength=1 << len(KINDS))
    present = np.flatnonzero(count)
    strongest = np.full(1 << len(KINDS), "", dtype=object)
    listing = strongest.copy()
    for m in present.tolist():
        if m:
            strongest[m] = KINDS[(m & -m).bit_length() - 1]
            listing[m] = ",".join(k for k in KINDS if m & _BIT[k])
    return pd.DataFrame(
        {
            "image_a": _strings(imgs, a),
            "image_b": _strings(imgs, b),
            "kind": _strings(strongest, bits),
            "kinds": _strings(listing, bits),
            "step": np.asarray(step, np.int64),
            "distance_m": np.asarray(distance, np.float64),
            "score": np.asarray(score, np.float64),
        },
        copy=False,
    )


def _strings(values: _Images | np.ndarray, idx: np.ndarray) -> pd.Series:
    """``values[idx]`` as a str column, taken in Arrow (int32 indices where they fit)."""
    arrow = values.arrow if isinstance(values, _Images) else pa.array(values.tolist(), type=pa.large_string())
    if arrow is None:
        return pd.Series(values.names[idx] if len(idx) else np.zeros(0, dtype=object), dtype=_STR)
    if idx.dtype not in (np.uint8, np.int32, np.int64):
        idx = idx.astype(np.int64)
    # the system allocator: its 4 KiB pages come cheaper than mimalloc's huge ones on a VM
    return pd.Series(pc.take(arrow, pa.array(idx), memory_pool=pa.system_memory_pool()), dtype=_STR)


def _empty(n: int, dtype: type) -> np.ndarray:
    """``np.empty(n, dtype)`` from the system allocator, for the few big arrays of a pairs run.

    numpy advises huge pages for big arrays; where the kernel then has to compact memory
    on the first touch (virtual machines with fragmented memory), that costs several times
    the work done on the array. Plain 4 KiB pages do not stall so.
    """
    dt = np.dtype(dtype)
    buf = pa.allocate_buffer(max(int(n), 1) * dt.itemsize, memory_pool=pa.system_memory_pool())
    return np.frombuffer(buf, dtype=dt, count=int(n))


def _empty_bits(n: int, kind: str) -> np.ndarray:
    return np.full(n, _BIT[kind], np.int64)


def _none() -> tuple[np.ndarray, ...]:
    z = np.zeros(0, np.int64)
    return z, z, z, z, np.zeros(0)


def _norm3(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` for 3-vectors, the same sums ((x² + y²) + z²), faster."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt((x * x + y * y) + z * z)


def _join(imgs: _Images, big: list[tuple[np.ndarray, ...]],
          small: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """The sorted plan links (chunks) with the few other rows merged in at their places:
    no global sort; each column allocated once, at its final size."""
    sa, sb, sbits, sstep, sscore = _merge(*(np.concatenate([x[c] for x in small]) if small else _none()[c]
                                            for c in range(5)), imgs.n)
    scols = (sa, sb, sbits, sstep, sscore, _distance(imgs.xyz, sa, sb))
    big = [c for c in big if len(c[0])]
    n = max(imgs.n, 1)
    ks = sa * n + sb
    first = np.array([int(c[0][0]) * n + int(c[1][0]) for c in big], np.int64)  # each chunk's smallest key
    where = np.maximum(np.searchsorted(first, ks, side="right") - 1, 0)  # the chunk each row goes in
    starts = np.searchsorted(where, np.arange(len(big) + 1)) if big else np.array([0, len(sa)])
    parts: list[tuple[np.ndarray, ...]] = []
    for c, chunk in enumerate(big):
        lo, hi = starts[c], starts[c + 1] if c + 1 < len(big) else len(sa)
        if lo == hi:
            parts.append(chunk)
            continue
        a, b, bits, step, score, dist = (x.astype(s.dtype) for x, s in zip(chunk, scols))
        kb = a * n + b
        pos = np.searchsorted(kb, ks[lo:hi])
        hit = kb[np.minimum(pos, len(kb) - 1)] == ks[lo:hi]
        if hit.any():  # a pair found twice: merge as _frame does
            h, ph = np.flatnonzero(hit) + lo, pos[hit]
            bits[ph] |= sbits[h]
            step[ph] = np.maximum(step[ph], sstep[h])
            score[ph] = np.fmax(score[ph], sscore[h])
        new = np.flatnonzero(~hit)
        at, rows = pos[new], new + lo
        parts.append(tuple(np.insert(col, at, scol[rows]) for col, scol in zip((a, b, bits, step, score, dist), scols)))
    if not big:
        parts.append(scols)
    total = sum(len(x[0]) for x in parts)
    itype = np.int32 if imgs.n < 2**31 else np.int64
    out = tuple(_empty(total, dt) for dt in (itype, itype, np.uint8, np.int64, np.float64, np.float64))
    at = 0
    for x in parts:
        for col, v in zip(out, x):
            col[at:at + len(v)] = v
        at += len(x[0])
    return out


def _spatial_for(imgs: _Images, need: np.ndarray, k: int, max_d: float | None) -> tuple[np.ndarray, ...]:
    """Each image in ``need`` with its ``k`` nearest positioned images (``spatial``)."""
    pos = np.flatnonzero(imgs.has_pos)
    if len(need) == 0 or k == 0 or len(pos) < 2:
        return _none()
    kk = min(k + 1, len(pos))
    d, nb = cKDTree(imgs.xyz[pos]).query(imgs.xyz[need], k=kk,
                                         distance_upper_bound=np.inf if max_d is None else max_d * (1 + 1e-12))
    d, nb = d.reshape(len(need), kk), nb.reshape(len(need), kk)
    a = np.repeat(need, kk)
    valid = (nb.ravel() < len(pos))
    b = pos[np.minimum(nb.ravel(), len(pos) - 1)]
    valid &= b != a
    a, b = a[valid], b[valid]
    return a, b, _empty_bits(len(a), "spatial"), np.zeros(len(a), np.int64), np.full(len(a), np.nan)


def _sequence_for(n: int, rows: np.ndarray, m: int) -> tuple[np.ndarray, ...]:
    """Each row with ``m`` images either side in name order (``sequential``)."""
    offs = np.r_[np.arange(-m, 0), np.arange(1, m + 1)]
    a = np.repeat(rows, len(offs))
    b = a + np.tile(offs, len(rows))
    ok = (b >= 0) & (b < n)
    a, b = a[ok], b[ok]
    return a, b, _empty_bits(len(a), "sequential"), np.zeros(len(a), np.int64), np.full(len(a), np.nan)


def _note_unpaired(out: pd.DataFrame, imgs: _Images, a: np.ndarray, b: np.ndarray, reasons: dict[int, str]) -> None:
    seen = np.zeros(imgs.n, bool)
    seen[a] = True
    seen[b] = True
    lone = np.flatnonzero(~seen)
    why = [reasons.get(int(r), "no other image within reach" if imgs.n > 1 else "the only image") for r in lone]
    # a plain dict (a DataFrame in attrs breaks pandas.concat of pairs tables)
    names = imgs.name_list(lone)
    out.attrs["unpaired"] = dict(zip(names, why))
    if len(lone):
        log.warning("%d image(s) in no pair, e.g. %s: %s", len(lone), names[0], why[0])


# ----------------------------------------------------------------------------- baselines
def pairs_exhaustive(images: pd.DataFrame, *, max_pairs: int | None = 10_000_000) -> pd.DataFrame:
    """All n(n-1)/2 pairs (COLMAP's exhaustive matcher), as a pairs table of kind ``exhaustive``.

    Parameters
    ----------
    images
        A table with ``image_name`` (unique); ``x_m, y_m, z_m`` when present give ``distance_m``.
    max_pairs
        Guard: refuse (ParameterError) when n(n-1)/2 is larger; None: no limit.

    Examples
    --------
    >>> pairs_exhaustive(pd.DataFrame({"image_name": ["c", "a", "b"]}))[["image_a", "image_b"]].values.tolist()
    [['a', 'b'], ['a', 'c'], ['b', 'c']]
    """
    imgs = _Images(images, "pairs_exhaustive images", positions=None)
    total = imgs.n * (imgs.n - 1) // 2
    if max_pairs is not None:
        integer("max_pairs", max_pairs, low=0, where="pairs_exhaustive")
        if total > max_pairs:
            raise ParameterError("max_pairs", max_pairs, f"at least n(n-1)/2 = {total} for {imgs.n} images "
                                 "(or None for no limit)", where="pairs_exhaustive")
    a, b = np.triu_indices(imgs.n, 1)
    return _frame(imgs, a, b, _empty_bits(len(a), "exhaustive"), np.zeros(len(a), np.int64), np.full(len(a), np.nan))


def pairs_spatial(images: pd.DataFrame, *, max_num_neighbors: int = 50, max_distance_m: float = 100.0,
                  min_num_neighbors: int = 0, ignore_z: bool = True) -> pd.DataFrame:
    """COLMAP's spatial matcher: each image with its nearest images by position, symmetrised.

    The defaults are COLMAP's ``SpatialPairingOptions`` (src/colmap/feature/pairing.h;
    pycolmap 4.2.1 shows the same): ``max_num_neighbors = 50``, ``min_num_neighbors = 0``,
    ``max_distance = 100`` (m), ``ignore_z = true``. As ``SpatialPairGenerator::Next`` does,
    the query's ``max_num_neighbors + 1`` nearest (itself included) are walked in order of
    distance, itself skipped, stopping at the first farther than ``max_distance`` once
    ``min_num_neighbors`` are taken. Images without a position (NaN), or at exactly
    (0, 0[, 0]), have no prior for COLMAP and are left out. Each pair appears once
    (``image_a < image_b``) however many of its two images chose it, so an image may end
    up with more than ``max_num_neighbors`` partners.

    Examples
    --------
    >>> imgs = pd.DataFrame({"image_name": list("abcd"), "x_m": [1.0, 2.0, 3.0, 500.0], "y_m": 1.0, "z_m": 0.0})
    >>> pairs_spatial(imgs, max_num_neighbors=1)[["image_a", "image_b"]].values.tolist()
    [['a', 'b'], ['b', 'c']]
    """
    w = "pairs_spatial"
    imgs = _Images(images, f"{w} images", positions=True)
    k = integer("max_num_neighbors", max_num_neighbors, low=1, where=w)
    kmin = integer("min_num_neighbors", min_num_neighbors, low=0, where=w)
    dmax = number("max_distance_m", max_distance_m, low=0.0, where=w)
    xyz = imgs.xyz.copy()
    if ignore_z:
        xyz[:, 2] = 0.0
    zero = np.all(xyz == 0.0, axis=1)
    pos = np.flatnonzero(imgs.has_pos & ~zero)
    if len(pos) < 2:
        return _frame(imgs, *_none())
    pts = xyz[pos] - xyz[pos].mean(axis=0)
    knn = min(k + 1, len(pos))
    d, nb = cKDTree(pts).query(pts, k=knn)
    d, nb = d.reshape(len(pos), knn), nb.reshape(len(pos), knn)
    col = np.arange(knn)[None, :]
    self_hit = nb == np.arange(len(pos))[:, None]
    far = (d * d > dmax * dmax) & (col > kmin)
    stop = np.where(far.any(axis=1), np.argmax(far, axis=1), knn)
    take = (~self_hit) & (col < stop[:, None])
    a = pos[np.repeat(np.arange(len(pos)), knn)[take.ravel()]]
    b = pos[nb.ravel()[take.ravel()]]
    return _frame(imgs, a, b, _empty_bits(len(a), "spatial"), np.zeros(len(a), np.int64), np.full(len(a), np.nan))


def pairs_sequential(images: pd.DataFrame, *, overlap: int = 10, quadratic_overlap: bool = True) -> pd.DataFrame:
    """COLMAP's sequential matcher: each image with the next ones in name order.

    Defaults are COLMAP's ``SequentialPairingOptions`` (pairing.h; pycolmap 4.2.1):
    ``overlap = 10``, ``quadratic_overlap = true``. Images are ordered by name (DJI names
    count in flight order). As ``SequentialPairGenerator::Next`` does in COLMAP 3.10+ and
    pycolmap 4.2.1, image i is paired with i + 1, ..., i + overlap, or, with quadratic
    overlap, with i + 2^0, i + 2^1, ..., i + 2^(overlap-1) (older COLMAP paired both sets).
    ``step`` holds the offset.

    Examples
    --------
    >>> imgs = pd.DataFrame({"image_name": [f"{i:02d}" for i in range(6)]})
    >>> sorted(set(pairs_sequential(imgs, overlap=3).step))
    [1, 2, 4]
    >>> len(pairs_sequential(imgs, overlap=2, quadratic_overlap=False))
    9
    """
    w = "pairs_sequential"
    imgs = _Images(images, f"{w} images", positions=None)
    m = integer("overlap", overlap, low=1, where=w)
    if not isinstance(quadratic_overlap, bool):
        raise ParameterError("quadratic_overlap", quadratic_overlap, "True or False", where=w)
    offs = (1 << np.arange(min(m, 62), dtype=np.int64)) if quadratic_overlap else np.arange(1, m + 1, dtype=np.int64)
    offs = offs[offs < max(imgs.n, 1)]
    a = np.repeat(np.arange(imgs.n, dtype=np.int64), len(offs))
    st = np.tile(offs, imgs.n)
    b = a + st
    ok = b < imgs.n
    a, b, st = a[ok], b[ok], st[ok]
    return _frame(imgs, a, b, _empty_bits(len(a), "sequential"), st, np.full(len(a), np.nan))


# ----------------------------------------------------------------------------- summary
def pairs_summary(pairs: pd.DataFrame, images: pd.DataFrame, *, exhaustive_count: int | None = None) -> pd.DataFrame:
    """Pairs per kind, pairs per image (mean/min/max) and the ratio to exhaustive matching.

    Parameters
    ----------
    pairs
        A pairs table (``image_a``, ``image_b``, ``kind``).
    images
        The images the pairs are over (``image_name``): images in no pair count with 0.
    exhaustive_count
        Pairs of exhaustive matching; default n(n-1)/2 of ``images``.

    Returns
    -------
    DataFrame
        One row per kind present (strongest kind of each pair) and a last row ``all``:
        ``kind, pairs, share, per_image_mean, per_image_min, per_image_max,
        images_unpaired, ratio_to_exhaustive``.

    Examples
    --------
    >>> imgs = pd.DataFrame({"image_name": list("abcd")})
    >>> s = pairs_summary(pairs_sequential(imgs, overlap=1), imgs)
    >>> s[["kind", "pairs", "per_image_min", "per_image_max", "ratio_to_exhaustive"]].values.tolist()
    [['sequential', 3, 1, 2, 0.5], ['all', 3, 1, 2, 0.5]]
    """
    imgs = _Images(images, "pairs_summary images", positions=False)
    for c in ("image_a", "image_b", "kind"):
        if c not in pairs.columns:
            raise TableError(f"pairs table (pairs_summary): missing column {c!r}")
    rank = pd.Index(imgs.names)
    ia = rank.get_indexer(pairs["image_a"].to_numpy(dtype=object))
    ib = rank.get_indexer(pairs["image_b"].to_numpy(dtype=object))
    if (ia < 0).any() or (ib < 0).any():
        bad = pairs.index[(ia < 0) | (ib < 0)][:5].tolist()
        raise TableError(f"pairs table (pairs_summary): rows {bad} name images not in the images table")
    total = imgs.n * (imgs.n - 1) // 2 if exhaustive_count is None else integer(
        "exhaustive_count", exhaustive_count, low=0, where="pairs_summary")
    kinds = pairs["kind"].to_numpy(dtype=object)
    present = [k for k in KINDS if (kinds == k).any()] + sorted({str(k) for k in kinds} - set(KINDS))
    rows = []
    for k in present + ["all"]:
        sel = np.ones(len(kinds), bool) if k == "all" else kinds == k
        deg = np.bincount(ia[sel], minlength=imgs.n) + np.bincount(ib[sel], minlength=imgs.n)
        n = int(sel.sum())
        rows.append({
            "kind": k, "pairs": n, "share": n / len(kinds) if len(kinds) else 0.0,
            "per_image_mean": float(deg.mean()) if imgs.n else 0.0,
            "per_image_min": int(deg.min()) if imgs.n else 0, "per_image_max": int(deg.max()) if imgs.n else 0,
            "images_unpaired": int((deg == 0).sum()),
            "ratio_to_exhaustive": n / total if total else math.nan,
        })
    return pd.DataFrame(rows)
