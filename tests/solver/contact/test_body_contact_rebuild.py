"""The energy ledger across a surface rebuild (erosion; BodyContact.rebuild_surface): the penalty
springs of a contact whose master faces and slave nodes leave the model take their energy with
them as dissipation, so that the balance residual does not jump when a grain loses cells."""

import fem_grains  # noqa: F401
import numpy as np
import pytest

from tests.solver.test_active_surface import E, bar, erode_middle

NU = 0.3  # the bar's Poisson ratio (tests.solver.test_active_surface.bar)


def _strain_energy_density(sigma):
    """psi = sigma : C^-1 : sigma / 2 of undamaged isotropic cells (J/m^3), Voigt [xx yy zz yz xz xy]."""
    tr = sigma[:, :3].sum(axis=1)
    normal = ((1 + NU) * (sigma[:, :3] ** 2).sum(axis=1) - NU * tr ** 2) / E
    shear = 2 * (1 + NU) * (sigma[:, 3:] ** 2).sum(axis=1) / E
    return 0.5 * (normal + shear)


def _ledger(s) -> float:
    """E_K + E_U + the interactions' stored and dissipated energy - their work, this rank, with the
    forces evaluated again at the current displacement (no step: E_K and u unchanged)."""
    from fem_grains.solver.kernels import kinetic_energy

    e_int = s.compute_forces(s.t)
    acts = s.interactions
    return (kinetic_energy(s.mass, s.v.array) + e_int + sum(p.stored + p.dissipated - p.work for p in acts))


def _pressed_then_left_piece_eroded():
    """The bar of test_active_surface, split by hand and pressed (the right piece on the left one
    through the new faces); then, at that displacement, the left piece is eroded by hand (its
    strain energy booked as the damage kernel books it at erosion) and the surfaces are rebuilt:
    what was the contact are springs whose master faces and slave nodes have left the model.
    Returns (solver, contact, W_ext, spring energy, ledger before, ledger after the rebuild)."""
    s, t_load, h = bar()
    erode_middle(s, h)
    s.run(1.2 * t_load, progress=False)
    contact = s.interactions[1]
    before = s.comm.allreduce(_ledger(s))
    spring = s.comm.allreduce(contact.stored)
    (index, st), = s.material_states()
    cen = s.model.x0.reshape(-1, 3)[s.model.cells[index]].mean(axis=1)
    left = cen[:, 0] < h
    st.w_damage[left] += _strain_energy_density(s.cell_stress()[index][left])
    st.eroded[left] = 1.0
    st.d_t[left] = 1.0
    removed = np.zeros(len(s.model.cells), bool)
    removed[index[st.eroded > 0]] = True
    s.model.remove_cells(removed)  # what the solver's check does when the eroded count changed
    for p in s.interactions:
        if "surface" in p.hooks:
            p.rebuild_surface()
    after = s.comm.allreduce(_ledger(s))
    return s, contact, s.comm.allreduce(s.interactions[0].work), spring, before, after


@pytest.fixture(scope="module")
def eroded():
    return _pressed_then_left_piece_eroded()


def test_an_eroded_contact_takes_its_spring_energy_as_dissipation(eroded):
    s, contact, w_ext, spring, before, after = eroded
    # the springs held a good part of the work when the pieces pressed (measured 0.18 of W_ext):
    # without the booking the ledger fell by all of it at the rebuild (the contact found nothing)
    assert spring > 0.05 * w_ext
    assert s.comm.allreduce(contact.n_active()) == 0  # no master face left to press on
    assert s.comm.allreduce(contact.rebuild_released) == pytest.approx(spring, rel=1e-12)
    assert s.comm.allreduce(contact.rebuild_created) == 0.0
    # the ledger at one displacement, before and after the erosion and the rebuild: the same to
    # round-off (sums of a few hundred terms of the size of W_ext: 1e-9 is far above it, and far
    # below the springs' 0.18 W_ext that it lost before the booking)
    assert after == pytest.approx(before, abs=1e-9 * w_ext)
