"""Which remote surface triangles a rank needs: a coarse occupancy grid of its slave nodes.

:class:`~fem_grains.solver.contact.halo.SurfaceHalo` sends a rank the triangles of the other
ranks that can come within ``reach`` (search distance plus skin, m) of its slave nodes. The
bounding box of a rank's slaves alone is far too coarse for that: a graph partition's parts
interleave, so one rank's box covers most of the sample and every rank would receive (and hold,
and refresh every step) almost the whole contact surface of the model (measured on the
oedometer assembly on 2 ranks: the halo was the other rank's whole surface). Here every rank
marks the cells of a grid of side ``h >= 2 reach`` (and at least the largest triangle's extent)
that the boxes ``[x - reach, x + reach]`` of its slaves touch, and a triangle goes to a rank
only when its bounding box touches one of that rank's cells. Each box spans at most two grid
cells per axis, so eight keys per node or triangle; a box and a triangle that overlap share a
point, whose cell both mark, so no triangle within reach of a slave is left out: the candidate
contacts, and hence the forces, are the same as with the whole surface.

Grid keys are packed as ``i + 2^21 j + 2^42 k`` from a common origin (the grid is coarsened so
that the sample spans fewer than 2^21 cells per axis).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

__all__ = ["SurfaceGrid"]

_AXIS_BITS = 21
_AXIS_MAX = (1 << _AXIS_BITS) - 2


class SurfaceGrid:
    """A grid common to all ranks (collective constructor).

    Parameters
    ----------
    comm
        The model's communicator.
    lo, hi
        (3,) corners of everything this rank will key (slave boxes and triangles), m.
    reach
        Search distance plus skin, m (> 0).
    tri_extent
        Largest side of a triangle's bounding box on this rank, m.
    """

    def __init__(self, comm, lo: npt.NDArray, hi: npt.NDArray, reach: float, tri_extent: float):
        glo = np.empty(3)
        ghi = np.empty(3)
        comm.Allreduce(np.ascontiguousarray(lo, dtype=np.float64), glo, op=MPI.MIN)
        comm.Allreduce(np.ascontiguousarray(hi, dtype=np.float64), ghi, op=MPI.MAX)
        ext = comm.allreduce(float(tri_extent), op=MPI.MAX)
        span = float(np.max(ghi - glo)) if np.all(np.isfinite(ghi - glo)) else 0.0
        self.origin = glo if np.all(np.isfinite(glo)) else np.zeros(3)
        self.h = max(2.0 * float(reach), ext, span / _AXIS_MAX, 1e-300)

    def _keys(self, lo: npt.NDArray, hi: npt.NDArray) -> npt.NDArray[np.int64]:
        """(n, 8) keys of the grid cells touched by the boxes ``[lo, hi]`` ((n, 3) each; a box
        spans at most two cells per axis, repeated keys where it spans one)."""
        a = np.floor((lo - self.origin) / self.h).astype(np.int64)
        b = np.floor((hi - self.origin) / self.h).astype(np.int64)
        np.clip(a, 0, _AXIS_MAX + 1, out=a)
        np.clip(b, 0, _AXIS_MAX + 1, out=b)
        out = np.empty((len(a), 8), dtype=np.int64)
        for c in range(8):
            i = np.where(c & 1, b[:, 0], a[:, 0])
            j = np.where(c & 2, b[:, 1], a[:, 1])
            k = np.where(c & 4, b[:, 2], a[:, 2])
            out[:, c] = i | (j << _AXIS_BITS) | (k << (2 * _AXIS_BITS))
        return out

    def node_cells(self, x: npt.NDArray, reach: float) -> npt.NDArray[np.int64]:
        """Sorted keys of the cells touched by the boxes ``[x - reach, x + reach]`` of the points x."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        return np.unique(self._keys(x - reach, x + reach))

    def triangles_touching(self, tlo: npt.NDArray, thi: npt.NDArray, cells: npt.NDArray) -> npt.NDArray[np.bool_]:
        """Mask of the triangles (bounding boxes ``tlo``, ``thi``) that touch one of ``cells`` (sorted keys)."""
        if len(cells) == 0 or len(tlo) == 0:
            return np.zeros(len(tlo), dtype=bool)
        keys = self._keys(tlo, thi)
        i = np.minimum(np.searchsorted(cells, keys), len(cells) - 1)
        return np.any(cells[i] == keys, axis=1)
