"""Spatially compact, balanced blocks of generators: recursive bisection on the sphere.

The distributed evaluator gives each block its owned cells; the work of a block is proportional
to its cells plus its halo, and the halo to the block's perimeter.  Blocks should therefore hold
equal numbers of generators (whatever the density) and be compact.  :func:`partition_points`
splits the generators recursively by a plane through their centroid normal to their principal
axis (the direction of largest spread), at the count that gives each side its share of the
blocks: for B blocks a side gets ``floor(B/2)`` or ``ceil(B/2)`` of them and the same fraction
of the generators.  On the sphere the first cut is a great circle (two hemispheres) and later
cuts split caps into compact pieces -- recursive coordinate bisection (RCB, as in Zoltan),
balanced by count for any density.

The partition depends only on the points and the number of blocks (not on the number of Dask
workers), and the evaluator's results do not depend on it at all (see
:mod:`sphcvt.distributed.block`): it decides cost only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import positive_int
from ..errors import InputError

__all__ = ["Partition", "partition_points"]


@dataclass
class Partition:
    """Generators grouped into blocks.

    Attributes
    ----------
    ptr : (B + 1,) int64
        Block b owns ``ids[ptr[b]:ptr[b + 1]]``.
    ids : (n,) int64
        Generator indices grouped by block, ascending within each block.
    """

    ptr: np.ndarray
    ids: np.ndarray

    @property
    def blocks(self) -> int:
        """Number of blocks B."""
        return len(self.ptr) - 1

    @property
    def n(self) -> int:
        """Number of generators."""
        return len(self.ids)

    def owned(self, b: int) -> np.ndarray:
        """(m_b,) int64: the generators of block ``b`` (ascending)."""
        return self.ids[self.ptr[b]:self.ptr[b + 1]]

    def owner(self) -> np.ndarray:
        """(n,) int32: the block of every generator."""
        out = np.empty(self.n, np.int32)
        for b in range(self.blocks):
            out[self.owned(b)] = b
        return out

    def sizes(self) -> np.ndarray:
        """(B,) int64: generators per block."""
        return np.diff(self.ptr)

    def arrays(self) -> dict[str, np.ndarray]:
        """The partition as checkpoint arrays."""
        return {"dask_block_ptr": self.ptr, "dask_block_ids": self.ids}

    @classmethod
    def from_arrays(cls, arrays: dict, n: int) -> "Partition":
        """The partition saved by :meth:`arrays` (checked against ``n`` generators)."""
        ptr = np.asarray(arrays["dask_block_ptr"], dtype=np.int64)
        ids = np.asarray(arrays["dask_block_ids"], dtype=np.int64)
        if (ptr.ndim != 1 or len(ptr) < 2 or ptr[0] != 0 or ptr[-1] != n or len(ids) != n
                or (np.diff(ptr) < 1).any()
                or not np.array_equal(np.sort(ids), np.arange(n))):
            raise InputError(f"the checkpoint's partition does not describe {n} generators")
        return cls(ptr, ids)


def partition_points(points, blocks: int) -> Partition:
    """Split generators into ``blocks`` compact blocks of (nearly) equal size.

    Parameters
    ----------
    points : (n, 3) array_like of float
        Generators (on a sphere centred at the origin).
    blocks : int
        Number of blocks B, ``1 <= B <= n``.

    Returns
    -------
    Partition
        Block sizes differ by at most one from ``n / B`` (per bisection level).
    """
    z = np.ascontiguousarray(points, dtype=np.float64)
    if z.ndim != 2 or z.shape[1] != 3:
        raise InputError(f"points must have shape (n, 3), got {z.shape}")
    n = len(z)
    blocks = positive_int(blocks, name="blocks")
    if blocks > n:
        raise InputError(f"blocks must be <= the number of generators ({n}), got {blocks}")
    parts: list[np.ndarray] = []
    _bisect(z, np.arange(n, dtype=np.int64), blocks, parts)
    ptr = np.zeros(blocks + 1, np.int64)
    ptr[1:] = np.cumsum([len(p) for p in parts])
    return Partition(ptr, np.concatenate(parts))


def _principal_axis(x: np.ndarray) -> np.ndarray:
    """The unit direction of largest spread of ``x`` (sign fixed: its largest component > 0)."""
    d = x - x.mean(axis=0)
    cov = d.T @ d
    w, vec = np.linalg.eigh(cov)
    axis = vec[:, -1]
    if axis[np.argmax(np.abs(axis))] < 0:
        axis = -axis
    return axis


def _bisect(z: np.ndarray, ids: np.ndarray, blocks: int, out: list) -> None:
    if blocks == 1:
        out.append(np.sort(ids))
        return
    left = blocks // 2
    k = int(round(len(ids) * left / blocks))
    k = min(max(k, left), len(ids) - (blocks - left))  # every block keeps a generator
    x = z[ids]
    proj = x @ _principal_axis(x)
    # ties broken by index: the split is a function of the points alone
    order = np.lexsort((ids, proj))
    _bisect(z, ids[order[:k]], left, out)
    _bisect(z, ids[order[k:]], blocks - left, out)
