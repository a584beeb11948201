"""Reading 3D images and writing labelled volumes, with the voxel size (metres) carried along.

Readers: multi-page TIFF stacks, folders of 2D TIFF slices (sorted by the numbers in their
names), raw binaries (shape, dtype and byte order given), ``.npy`` and HDF5 datasets. Arrays
are ``(nz, ny, nx)``: TIFF pages / slices / the slowest raw axis are ``z``. Each reader checks
the file first (non-empty, the format's signature) and turns the library's error on a corrupt
or truncated file into one :class:`~fem_grains.errors.InputError` naming the file
(:class:`~fem_grains.errors.reading`); ``_validate_image`` checks what was read (3D, non-empty,
booleans, integers or reals).

The voxel size comes from the caller, else from the file: HDF5 attribute ``voxel_size``
(metres), or the JSON ``{"voxel_size": ...}`` description fem-grains writes into TIFFs.
"""

from __future__ import annotations

import json
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fem_grains.errors import InputError, check_input_file, one_line, reading

__all__ = ["Volume", "read_volume", "write_labels"]


@dataclass
class Volume:
    """A 3D image and its voxel edge length in metres (None when unknown)."""

    data: np.ndarray
    voxel_size: float | None
    source: str = ""


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name)]


def _tiff_voxel(tf) -> float | None:
    try:
        desc = tf.pages[0].description
        d = json.loads(desc)
        if isinstance(d, dict) and "voxel_size" in d:
            return float(d["voxel_size"])
    except (ValueError, TypeError, IndexError, AttributeError):
        pass
    return None


def read_volume(
    path: str | os.PathLike,
    voxel_size: float | None = None,
    shape: tuple[int, int, int] | None = None,
    dtype: str | None = None,
    byte_order: str = "little",
    dataset: str | None = None,
    offset: int = 0,
) -> Volume:
    """Read a 3D image.

    Parameters
    ----------
    path
        ``.tif``/``.tiff`` (multi-page stack), a folder of 2D ``.tif`` slices, ``.raw``/``.bin``
        (needs ``shape`` and ``dtype``), ``.npy``, ``.h5``/``.hdf5`` (``dataset``, default the
        only or first 3D dataset).
    voxel_size
        Voxel edge in metres; overrides the file's value.
    shape
        Raw files: ``(nz, ny, nx)``.
    dtype
        Raw files: numpy dtype name (``uint8``, ``uint16``, ``float32`` ...).
    byte_order
        Raw files: ``"little"`` or ``"big"``.
    dataset
        HDF5 dataset path.
    offset
        Raw files: header bytes to skip.

    Returns
    -------
    Volume
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"no such file or folder: {p}")
    suffix = p.suffix.lower()
    if p.is_dir():
        data, vs = _read_tiff_folder(p), None
    elif suffix in (".tif", ".tiff"):
        data, vs = _read_tiff_stack(p)
    elif suffix in (".raw", ".bin", ".vol"):
        data, vs = _read_raw(p, shape, dtype, byte_order, offset), None
    elif suffix == ".npy":
        data, vs = _read_npy(p), None
    elif suffix in (".h5", ".hdf5"):
        data, vs = _read_h5(p, dataset)
    else:
        raise InputError(f"unknown image format {suffix!r} ({p.name}): use tif, raw, npy or h5")
    _validate_image(data, p)
    if voxel_size is not None:
        vs = float(voxel_size)
    if vs is not None and not vs > 0:
        raise InputError(f"voxel size must be positive, got {vs}")
    return Volume(np.asarray(data), vs, str(p))


def _validate_image(data: np.ndarray, p: Path) -> None:
    """A 3D, non-empty array of booleans, integers or reals (what the analysis reads)."""
    if data.ndim != 3:
        raise InputError(f"{p}: expected a 3D image, got shape {data.shape}")
    if data.size == 0:
        raise InputError(f"{p}: the image is empty (shape {data.shape})")
    if data.dtype.kind not in "biuf":
        raise InputError(f"{p}: the image holds {data.dtype} values; expected booleans, integers or reals")


def _validate_magic(p: Path, what: str, magics: tuple[bytes, ...]) -> None:
    """A non-empty file whose first bytes are one of ``magics`` (the format's signature)."""
    check_input_file(p, what)
    with open(p, "rb") as f:
        head = f.read(max(len(m) for m in magics))
    if not any(head.startswith(m) for m in magics):
        raise InputError(f"{what} {p}: not a {what} (its first bytes are {head[:8]!r})")


_TIFF_MAGIC = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


def _read_tiff_stack(p: Path) -> tuple[np.ndarray, float | None]:
    import tifffile

    _validate_magic(p, "TIFF stack", _TIFF_MAGIC)
    with _TifffileErrors(p, "TIFF stack"), reading(p, "TIFF stack"), tifffile.TiffFile(p) as tf:
        return tf.asarray(), _tiff_voxel(tf)


class _TifffileErrors(logging.Handler):
    """tifffile logs (instead of raising) a truncated file's lost pages and returns the others:
    catch its ERROR records while reading ``path`` and raise them as one InputError."""

    def __init__(self, path: Path, what: str):
        super().__init__(logging.ERROR)
        self.path, self.what, self.records = path, what, []
        self.log = logging.getLogger("tifffile")

    def emit(self, record):
        self.records.append(record.getMessage())

    def __enter__(self):
        self._propagate = self.log.propagate
        self.log.addHandler(self)
        self.log.propagate = False
        return self

    def __exit__(self, kind, err, tb):
        self.log.removeHandler(self)
        self.log.propagate = self._propagate
        if err is None and self.records:
            raise InputError(f"{self.what} {self.path}: the file is corrupt or truncated "
                             f"(tifffile: {one_line(self.records[0])})")
        return False


def _read_tiff_folder(p: Path) -> np.ndarray:
    import tifffile

    files = sorted([f for f in p.iterdir() if f.suffix.lower() in (".tif", ".tiff")], key=_natural_key)
    if not files:
        raise InputError(f"folder {p} holds no .tif slices")
    slices = []
    for f in files:
        _validate_magic(f, "TIFF slice", _TIFF_MAGIC)
        with _TifffileErrors(f, "TIFF slice"), reading(f, "TIFF slice"):
            s = tifffile.imread(f)
        if s.ndim != 2:
            raise InputError(f"TIFF slice {f}: not 2D (shape {s.shape})")
        if slices and s.shape != slices[0].shape:
            raise InputError(f"TIFF slice {f}: shape {s.shape}, the first slice has {slices[0].shape}")
        if slices and s.dtype != slices[0].dtype:
            raise InputError(f"TIFF slice {f}: dtype {s.dtype}, the first slice has {slices[0].dtype}")
        slices.append(s)
    return np.stack(slices)


def _read_raw(p: Path, shape, dtype, byte_order: str, offset: int) -> np.ndarray:
    if shape is None or dtype is None:
        raise InputError(f"raw file {p.name}: give its shape (nz, ny, nx) and dtype")
    if byte_order not in ("little", "big"):
        raise InputError(f"byte_order must be 'little' or 'big', got {byte_order!r}")
    try:
        dt = np.dtype(dtype).newbyteorder("<" if byte_order == "little" else ">")
    except TypeError:
        raise InputError(f"raw file {p}: unknown dtype {dtype!r}") from None
    if dt.kind not in "biuf":
        raise InputError(f"raw file {p}: dtype {dtype!r} is not a boolean, integer or real type")
    shp = tuple(int(s) for s in shape)
    if len(shp) != 3 or min(shp) < 1:
        raise InputError(f"raw shape must be three positive sizes, got {shape}")
    need = int(np.prod(shp)) * dt.itemsize
    have = check_input_file(p, "raw image").stat().st_size - int(offset)
    if have != need:
        raise InputError(
            f"raw file {p} holds {have} bytes after the offset but shape {shp} of {dt.name} "
            f"needs {need}: check shape, dtype and offset"
        )
    with reading(p, "raw image"):
        return np.fromfile(p, dtype=dt, offset=int(offset)).reshape(shp).astype(dt.newbyteorder("="))


def _read_npy(p: Path) -> np.ndarray:
    _validate_magic(p, ".npy file", (b"\x93NUMPY",))
    with reading(p, ".npy file"):
        return np.load(p, mmap_mode="r", allow_pickle=False)


def _read_h5(p: Path, dataset: str | None) -> tuple[np.ndarray, float | None]:
    import h5py

    check_input_file(p, "HDF5 file")
    vs = None
    with reading(p, "HDF5 file"), h5py.File(p, "r") as f:
        if dataset is None:
            found = []
            f.visititems(lambda n, o: found.append(n) if isinstance(o, h5py.Dataset) and o.ndim == 3 else None)
            if not found:
                raise InputError(f"HDF5 file {p}: holds no 3D dataset")
            dataset = found[0]
        if dataset not in f or not isinstance(f[dataset], h5py.Dataset):
            raise InputError(f"HDF5 file {p}: has no dataset {dataset!r}")
        ds = f[dataset]
        data = ds[()]
        for attrs in (ds.attrs, f.attrs):
            if "voxel_size" in attrs:
                try:
                    vs = float(np.asarray(attrs["voxel_size"]).reshape(-1)[0])
                except (TypeError, ValueError, IndexError):
                    raise InputError(f"{p}: attribute voxel_size {attrs['voxel_size']!r} is not a number") from None
                break
    return np.asarray(data), vs


def write_labels(path: str | os.PathLike, labels: np.ndarray, voxel_size: float,
                 dataset: str = "labels") -> Path:
    """Write a labelled volume to ``.tif`` (multi-page, uint16 or uint32, voxel size in a JSON
    page description) or ``.h5`` (dataset with a ``voxel_size`` attribute in metres)."""
    p = Path(path)
    lab = np.asarray(labels)
    if lab.ndim != 3:
        raise InputError(f"labels must be 3D, got shape {lab.shape}")
    if not voxel_size > 0:
        raise InputError(f"voxel size must be positive, got {voxel_size}")
    dt = np.uint16 if lab.max() < 65536 else np.uint32
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix.lower() in (".tif", ".tiff"):
        import tifffile

        tifffile.imwrite(p, lab.astype(dt), description=json.dumps({"voxel_size": float(voxel_size)}),
                         metadata=None, compression="zlib", photometric="minisblack")
    elif p.suffix.lower() in (".h5", ".hdf5"):
        import h5py

        with h5py.File(p, "w") as f:
            ds = f.create_dataset(dataset, data=lab.astype(dt), compression="gzip", compression_opts=1)
            ds.attrs["voxel_size"] = float(voxel_size)
    else:
        raise InputError(f"write_labels: use a .tif or .h5 path, got {p.name}")
    return p
