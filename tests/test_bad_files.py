"""Every reader answers a broken file with one line on stderr naming the file and exit status 2,
never a traceback (issue 13, "Bad input"): TIFF stack and folder, npy, raw, h5 (image analyze;
npy also mesh), msh and xdmf meshes, TOML scene and checkpoint (run), each fed an empty, a truncated and
a random-bytes file and one of a wrong dtype or shape, through ``fem_grains.cli.main``.
"""

import io

import h5py
import numpy as np
import pytest
import tifffile

from fem_grains import cli

RNG = np.random.default_rng(13)
JUNK = RNG.integers(0, 256, 4096, dtype=np.uint8).tobytes()


def _tif_bytes(array):
    buf = io.BytesIO()
    tifffile.imwrite(buf, array)
    return buf.getvalue()


def _npy_bytes(array):
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _h5(path, data):
    with h5py.File(path, "w") as f:
        f["labels"] = data


MESH_SCENE = """type = "grains"
[input]
mesh = "{mesh}"
[materials.default]
E = "100GPa"
nu = 0.15
rho = 2650
[loading]
vertical_strain = 0.01
"""

GOOD = np.arange(6 * 6 * 6, dtype=np.uint8).reshape(6, 6, 6)


def _content(kind, good: bytes):
    """Bytes of a broken file: empty, the first half of a good one, or random bytes."""
    return {"empty": b"", "truncated": good[: len(good) // 2], "random": JUNK}[kind]


def _write(tmp_path, reader, kind):
    """Write the broken file for ``reader``; returns (path named in the message, argv)."""
    analyze = ["image", "analyze"]
    opts = ["--voxel-size", "5um", "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]
    if reader == "tiff":
        f = tmp_path / "bad.tif"
        if kind == "wrong":
            f.write_bytes(_tif_bytes(np.zeros((6, 6), np.uint8)))  # a 2D image, not a stack
        else:
            f.write_bytes(_content(kind, _tif_bytes(GOOD)))
        return f, analyze + [str(f)] + opts
    if reader == "tiff_folder":
        d = tmp_path / "slices"
        d.mkdir()
        (d / "s0.tif").write_bytes(_tif_bytes(GOOD[0]))
        f = d / "s1.tif"
        if kind == "wrong":
            f.write_bytes(_tif_bytes(GOOD[:2]))  # a stack among the slices
        else:
            f.write_bytes(_content(kind, _tif_bytes(GOOD[1])))
        return f, analyze + [str(d)] + opts
    if reader == "npy":
        f = tmp_path / "junk.npy"
        if kind == "wrong":
            f.write_bytes(_npy_bytes(RNG.random((6, 6, 6))))  # reals, not labels
        else:
            f.write_bytes(_content(kind, _npy_bytes(GOOD.astype(np.int32))))
        return f, ["mesh", str(f), "--voxel-size", "5um", "--out", str(tmp_path / "out"), "--quiet"]
    if reader == "npy_image":
        f = tmp_path / "junk.npy"
        if kind == "wrong":
            f.write_bytes(_npy_bytes(np.ones((6, 6, 6), complex)))  # not booleans, integers or reals
        else:
            f.write_bytes(_content(kind, _npy_bytes(GOOD.astype(np.float32))))
        return f, analyze + [str(f)] + opts
    if reader == "raw":
        f = tmp_path / "bad.raw"
        f.write_bytes(b"\0" * 216 if kind == "wrong" else _content(kind, GOOD.tobytes()))
        dtype = "complex64" if kind == "wrong" else "uint8"
        return f, analyze + [str(f), "--shape", "6,6,6", "--dtype", dtype] + opts
    if reader == "h5":
        f = tmp_path / "bad.h5"
        if kind == "wrong":
            _h5(f, np.zeros((6, 6), np.uint8))
        else:
            _h5(tmp_path / "good.h5", GOOD)
            f.write_bytes(_content(kind, (tmp_path / "good.h5").read_bytes()))
        return f, analyze + [str(f)] + opts
    if reader in ("msh", "xdmf"):
        f = tmp_path / f"bad.{reader}"
        if reader == "msh":
            good = b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 4 1 4\n3 1 0 4\n1\n2\n3\n4\n0 0 0\n1 0 0\n"
            wrong = b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n"  # a mesh without nodes or cells
        else:
            good = (b'<?xml version="1.0"?>\n<Xdmf Version="3.0"><Domain><Grid Name="grains"><Topology '
                    b'TopologyType="Tetrahedron"><DataItem Format="HDF">bad.h5:/Mesh/grains/topology</DataItem>'
                    b'</Topology></Grid></Domain></Xdmf>\n')
            wrong = b'<?xml version="1.0"?>\n<Mesh><Nodes/></Mesh>\n'  # XML, not XDMF
        f.write_bytes(wrong if kind == "wrong" else _content(kind, good))
        scene = tmp_path / "scene.toml"
        scene.write_text(MESH_SCENE.format(mesh=f.name))
        return f, ["run", str(scene), "--out", str(tmp_path / "out"), "--quiet"]
    if reader == "scene":
        f = tmp_path / "bad.toml"
        good = b'type = "grains"\n[input]\nmesh = "grains.msh"\n'
        f.write_bytes(b'type = ["grains"]\n' if kind == "wrong" else _content(kind, good))  # a list, not a name
        return f, ["run", str(f), "--out", str(tmp_path / "out"), "--check"]
    if reader == "checkpoint":
        out = tmp_path / "out"
        out.mkdir()
        f = out / "checkpoint.h5"
        if kind == "wrong":
            _h5(f, GOOD)  # an HDF5 file, not a checkpoint
        else:
            _h5(tmp_path / "good.h5", GOOD)
            f.write_bytes(_content(kind, (tmp_path / "good.h5").read_bytes()))
        return f, ["run", "default", "--out", str(out), "--resume", "--quiet"]
    if reader == "height_map":
        f = tmp_path / "heights.npy"
        if kind == "wrong":
            bad = np.zeros((16, 16))
            bad[5, 5] = np.nan  # a measurement hole
            f.write_bytes(_npy_bytes(bad))
        else:
            f.write_bytes(_content(kind, _npy_bytes(np.zeros((16, 16)))))
        return f, ["surface", "analyze", str(f), "--spacing", "1um", "--json", str(tmp_path / "stats.json")]
    raise AssertionError(reader)


READERS = ["tiff", "tiff_folder", "npy", "npy_image", "raw", "h5", "msh", "xdmf", "scene", "checkpoint",
           "height_map"]


@pytest.mark.parametrize("kind", ["empty", "truncated", "random", "wrong"])
@pytest.mark.parametrize("reader", READERS)
def test_broken_file_is_one_line_and_exit_2(tmp_path, capsys, reader, kind):
    f, argv = _write(tmp_path, reader, kind)
    rc = cli.main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert str(f.name) in lines[0], lines[0]
