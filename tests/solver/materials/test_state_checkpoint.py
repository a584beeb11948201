"""MaterialState checkpoints: to_dict / from_dict through HDF5, and a bitwise-identical restart."""

import h5py
import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.solver.materials import J2Plastic, MaterialState


def path_strains(n, k):
    rng = np.random.default_rng(k)
    return rng.standard_normal((n, 6)) * 3e-3


def test_restart_is_bitwise_identical(tmp_path):
    m = J2Plastic(100e9, 0.15, 2650.0, ([0.0, 0.05], [10e6, 110e6]), name="grain")
    n = 500
    st = m.new_state(n)
    for k in range(3):
        m.stress(path_strains(n, k), st)
    with h5py.File(tmp_path / "ck.h5", "w") as f:
        g = f.create_group("materials/grain")
        for key, arr in st.to_dict().items():
            g.create_dataset(key, data=arr)
    with h5py.File(tmp_path / "ck.h5", "r") as f:
        restored = m.state_from_dict(f["materials/grain"], n)
    assert restored.n == n and restored.nbytes == n * 64  # 6 + 1 + 1 float64 per point
    # Continue both and compare exactly (same arithmetic on the same bits).
    for k in range(3, 6):
        s1 = m.stress(path_strains(n, k), st)
        s2 = m.stress(path_strains(n, k), restored)
        assert np.array_equal(s1, s2)
    for key in ("eps_p", "alpha", "w_plastic"):
        assert np.array_equal(getattr(st, key), getattr(restored, key))
    assert np.all(st.alpha > 0)  # the path really was plastic


def test_bad_checkpoint():
    fields = J2Plastic.state_fields
    good = MaterialState.new(fields, 3).to_dict()
    with pytest.raises(InputError, match="grain 2.*missing"):
        MaterialState.from_dict({"eps_p": good["eps_p"]}, fields, name="grain 2")
    with pytest.raises(InputError, match="shapes"):
        MaterialState.from_dict(good | {"alpha": np.zeros(4)}, fields, name="grain 2")
    with pytest.raises(InputError, match="shapes"):  # the run expects 4 points
        MaterialState.from_dict(good, fields, n=4, name="grain 2")
    with pytest.raises(InputError, match="non-finite"):
        MaterialState.from_dict(good | {"w_plastic": np.array([0.0, np.nan, 0.0])}, fields)
    with pytest.raises(InputError, match="negative"):
        MaterialState.from_dict(good | {"alpha": np.array([0.0, -1.0, 0.0])}, fields)
    st = MaterialState.from_dict(good, fields)
    assert st.n == 3 and st.names == ("eps_p", "alpha", "w_plastic") and st.eps_p.shape == (3, 6)
