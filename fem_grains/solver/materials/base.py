"""The material protocol, the per-point state of named arrays and the registry of models.

A material model is a class deriving from :class:`Material`. It owns

- its **validated parameters** (checked in its constructor, raising :class:`InputError`), among
  them the density ``rho`` and the initial elastic moduli ``E``, ``nu``, ``lam``, ``mu``, from
  which the solver takes the lumped mass, the dilatational wave speed and the stiffness action
  of the stable-step estimate (Eq. 3-5);
- its **per-point state**: :attr:`Material.state_fields` names the arrays, their per-point shapes
  and initial values; :class:`MaterialState` holds them, checks them on restore
  (:meth:`MaterialState.from_dict`), and the checkpoint code writes and reads them without
  knowing the model;
- its **compiled internal-force kernel** behind :meth:`Material.internal_force`: for the cells of
  a :class:`CellGroup` and the displacement ``u`` it subtracts ``int_e sigma . grad N_a dV`` from
  the force ``f`` (Eq. 3-1, F_int), updates the state, and returns the recoverable strain energy
  and the cumulative dissipated energy of the cells (J), the two internal-energy terms of the
  energy balance (Eqs. 3-6 and 3-7);
- its **stress for output** without state update (:meth:`Material.cell_stress`);
- the point-level law (:meth:`Material.stress`, :meth:`Material.strain_energy_density`) and
  :meth:`Material.to_dict` for the resolved scene.

Materials whose :meth:`Material.batch_key` are equal are evaluated together, in one call of the
first one's kernel over the cells of all of them (``CellGroup.member`` tells each cell's
material): several elastic bodies with different constants cost one kernel call.

A model makes itself known to scene files by :func:`register_material`; :func:`material_from_mapping`
dispatches on the table's ``model`` key through that registry. Strain and stress rows are
``[xx, yy, zz, yz, xz, xy]`` tensor components (shear entries ``eps_ij``); SI units.
"""

from __future__ import annotations

import difflib
import keyword
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.solver.kernels import cell_strain

__all__ = [
    "CellGroup",
    "Material",
    "MaterialState",
    "StateField",
    "check_spec_keys",
    "group_cells",
    "material_from_mapping",
    "material_label",
    "register_material",
    "registered_materials",
]

#: Model of a scene-file material table without a ``model`` key.
DEFAULT_MODEL = "elastic"


def material_label(name: str) -> str:
    """``"material 'name'"`` (or ``"material"``), the owner named first in error messages."""
    return f"material {name!r}" if name else "material"


# ----------------------------------------------------------------------------- state
_RESERVED = frozenset({"n", "fields", "names", "nbytes", "new", "copy", "to_dict", "from_dict"})


@dataclass(frozen=True)
class StateField:
    """One named per-point array of a material state.

    Attributes
    ----------
    name
        Array name (an identifier; the key in checkpoints and the attribute of the state).
    shape
        Per-point shape: ``()`` for a scalar, ``(6,)`` for a strain-like tensor row.
    initial
        Value of a virgin point.
    minimum
        Smallest admissible value (checked on restore), or None.
    """

    name: str
    shape: tuple[int, ...] = ()
    initial: float = 0.0
    minimum: float | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or keyword.iskeyword(self.name) or self.name in _RESERVED:
            raise InputError(f"state field name {self.name!r} is not a usable identifier")
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))
        if any(s < 1 for s in self.shape):
            raise InputError(f"state field {self.name!r}: per-point shape {self.shape} has an empty axis")


class MaterialState:
    """Internal variables at the ``n`` quadrature points of one body (or one cell group).

    Each :class:`StateField` is a float64 array of shape ``(n,) + field.shape``, readable as an
    attribute (``state.alpha``) or by name (``state["alpha"]``) and updated in place by the
    material's kernel. A material without internal variables has a state with no fields.
    """

    def __init__(self, fields: Iterable[StateField], n: int, arrays: Mapping[str, np.ndarray] | None = None):
        self.__dict__["fields"] = tuple(fields)
        self.__dict__["n"] = int(n)
        if len(set(self.names)) != len(self.names):
            raise InputError(f"state field names must be unique, got {list(self.names)}")
        if self.n < 0:
            raise InputError(f"number of quadrature points must be >= 0, got {n}")
        for f in self.fields:
            arr = np.full((self.n,) + f.shape, f.initial, dtype=np.float64) if arrays is None else arrays[f.name]
            self.__dict__[f.name] = arr

    @classmethod
    def new(cls, fields: Iterable[StateField], n: int) -> "MaterialState":
        """A virgin state (every field at its initial value) for ``n`` points."""
        return cls(fields, n)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the fields, in order."""
        return tuple(f.name for f in self.fields)

    @property
    def nbytes(self) -> int:
        """Bytes held by the state arrays."""
        return int(sum(self[k].nbytes for k in self.names))

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise KeyError(name)
        return self.__dict__[name]

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("a MaterialState's arrays are updated in place, not reassigned")

    def copy(self) -> "MaterialState":
        """Deep copy (e.g. to evaluate a stress without touching the state)."""
        return MaterialState(self.fields, self.n, {k: self[k].copy() for k in self.names})

    def to_dict(self) -> dict[str, np.ndarray]:
        """The arrays by name (for HDF5)."""
        return {k: self[k] for k in self.names}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], fields: Iterable[StateField], n: int | None = None,
                  name: str = "") -> "MaterialState":
        """Rebuild a state written by :meth:`to_dict`: arrays copied and checked.

        Parameters
        ----------
        data
            Mapping of arrays by field name (numpy arrays or h5py datasets); other keys are
            ignored.
        fields
            The material's :attr:`Material.state_fields`.
        n
            Expected number of points (default: that of the first field).
        name
            Name of the body, used in error messages.

        Raises
        ------
        InputError
            A field is missing, has the wrong shape, holds non-finite values or values below
            its minimum.
        """
        fields = tuple(fields)
        where = f"{material_label(name)} checkpoint: "
        missing = [f.name for f in fields if f.name not in data]
        if missing:
            raise InputError(f"{where}missing {missing}")
        arrays = {f.name: np.array(data[f.name], dtype=np.float64) for f in fields}
        if n is None:
            n = arrays[fields[0].name].shape[0] if fields and arrays[fields[0].name].ndim else 0
        bad = {f.name: arrays[f.name].shape for f in fields if arrays[f.name].shape != (n,) + f.shape}
        if bad:
            want = {f.name: (n,) + f.shape for f in fields}
            raise InputError(f"{where}inconsistent shapes {bad} (expected {want})")
        for f in fields:
            arr = arrays[f.name]
            if not np.all(np.isfinite(arr)):
                raise InputError(f"{where}{f.name} holds non-finite values")
            if f.minimum is not None and np.any(arr < f.minimum):
                sign = " (negative)" if f.minimum == 0.0 else ""
                raise InputError(f"{where}{f.name} holds values below {f.minimum!r}{sign}")
        return cls(fields, n, arrays)

    def __repr__(self) -> str:
        return f"MaterialState(n={self.n}, fields={list(self.names)})"


# ----------------------------------------------------------------------------- cell groups
@dataclass(eq=False)
class CellGroup:
    """The owned cells that one material kernel call evaluates, and their state.

    Attributes
    ----------
    index
        (k,) indices of the cells among the model's owned cells.
    cells, gv, inv_vol, vol
        Their node indices (k, 4), volume-weighted gradients V_e dN_a/dx (k, 4, 3), inverse
        volumes and volumes (k,): contiguous arrays for the kernels.
    members
        The materials of the group (equal :meth:`Material.batch_key`); ``members[0]`` runs it.
    member
        (k,) int32 index into ``members`` of each cell.
    state
        The group's :class:`MaterialState` (``k`` points, fields of ``members[0]``).
    params
        What ``members[0].kernel_params(members)`` returned: the kernel's parameters, computed
        once (e.g. per-member tables of constants).
    """

    index: npt.NDArray[np.int64]
    cells: npt.NDArray[np.int32]
    gv: npt.NDArray[np.float64]
    inv_vol: npt.NDArray[np.float64]
    vol: npt.NDArray[np.float64]
    members: tuple
    member: npt.NDArray[np.int32]
    state: MaterialState
    params: tuple = ()

    @property
    def material(self) -> "Material":
        """The material whose kernel evaluates the group."""
        return self.members[0]

    @property
    def n(self) -> int:
        """Number of cells."""
        return len(self.cells)

    def strain(self, u: npt.NDArray) -> npt.NDArray:
        """Small strain (k, 6) of the group's cells for the displacement ``u`` (flat, local dofs)."""
        eps = np.empty((self.n, 6))
        cell_strain(self.cells, self.gv, self.inv_vol, u, eps)
        return eps

    # the solver's hooks, by the protocol of the group's material
    def internal_force(self, u: npt.NDArray, f: npt.NDArray) -> tuple[float, float]:
        """``members[0].internal_force(self, u, f)``: (recoverable, dissipated) energy, J."""
        return self.members[0].internal_force(self, u, f)

    def cell_stress(self, u: npt.NDArray) -> npt.NDArray:
        """``members[0].cell_stress(self, u)``: stress (k, 6), state untouched."""
        return self.members[0].cell_stress(self, u)


def group_cells(materials: list, mat: npt.NDArray, cells: npt.NDArray, gv: npt.NDArray,
                inv_vol: npt.NDArray, vol: npt.NDArray) -> list[CellGroup]:
    """Group owned cells by :meth:`Material.batch_key` and give each group a virgin state.

    Parameters
    ----------
    materials
        The model's materials; ``mat[c]`` indexes the material of cell ``c``.
    cells, gv, inv_vol, vol
        The owned cells' arrays (as in :class:`CellGroup`).

    Returns
    -------
    list of CellGroup
        Groups without internal variables first, then the others, each in the order of their
        first material; a group holding every cell uses the arrays given (no copies).
    """
    keys: dict[Hashable, list[int]] = {}
    for k, m in enumerate(materials):
        keys.setdefault(m.batch_key(), []).append(k)
    groups = []
    for ks in keys.values():  # a group on every rank, also where it has no cells here
        local = np.full(len(materials), -1, dtype=np.int32)
        local[ks] = np.arange(len(ks), dtype=np.int32)
        members = tuple(materials[k] for k in ks)
        if len(ks) == len(materials):  # every cell: the model's arrays themselves
            index = np.arange(len(cells))
            parts = (cells, gv, inv_vol, vol)
        else:
            index = np.flatnonzero(np.isin(mat, ks))
            parts = (cells[index], np.ascontiguousarray(gv[index]), inv_vol[index], vol[index])
        member = local[mat[index]]
        group = CellGroup(index, *parts, members=members, member=member,
                          state=members[0].new_state(len(index)), params=members[0].kernel_params(members))
        members[0].check_group(group)
        groups.append(group)
    groups.sort(key=lambda g: len(g.state.fields) > 0)  # stable: stateless groups first
    return groups


# ----------------------------------------------------------------------------- protocol
class Material(ABC):
    """What the explicit solver needs from a constitutive model (see the module docstring).

    Subclasses set :attr:`model_name` and :attr:`state_fields`, validate their parameters in
    ``__init__`` and implement the abstract members; :meth:`cell_stress`, :meth:`new_state`,
    :meth:`state_from_dict` and :meth:`batch_key` have working defaults.
    """

    #: Registry key, written as ``model`` by :meth:`to_dict`.
    model_name: ClassVar[str] = ""
    #: The per-point internal variables (none: an elastic material).
    state_fields: ClassVar[tuple[StateField, ...]] = ()
    #: Name of the body, used in error messages.
    name: str = ""
    #: Linear thermal expansion coefficient alpha (1/K) of the isotropic eigenstrain alpha dT I
    #: (:mod:`~fem_grains.solver.materials.thermal`); 0: none.
    thermal_expansion: float = 0.0
    #: Whether an isotropic eigenstrain alpha dT I changes this model's stress by exactly
    #: -3 K alpha dT I and nothing else (elastic volumetric response, pressure-independent
    #: yield, state unchanged): then one kernel applies it to every such model
    #: (:class:`~fem_grains.solver.materials.thermal.ThermalStrain`). A model must declare it in
    #: its own class body (it is not inherited); one that does not is refused a thermal strain.
    thermal_pressure_shift: ClassVar[bool] = False

    # --- parameters ---------------------------------------------------------------------------
    @property
    @abstractmethod
    def rho(self) -> float:
        """Density, kg/m^3 (the lumped mass, Eq. 3-4)."""

    @property
    @abstractmethod
    def E(self) -> float:
        """Initial Young's modulus, Pa."""

    @property
    @abstractmethod
    def nu(self) -> float:
        """Initial Poisson's ratio."""

    @property
    @abstractmethod
    def lam(self) -> float:
        """Initial first Lame constant, Pa (stiffness action of the stable-step estimate)."""

    @property
    @abstractmethod
    def mu(self) -> float:
        """Initial shear modulus, Pa."""

    @property
    def bulk(self) -> float:
        """Initial bulk modulus ``K = lam + 2 mu / 3``, Pa (the thermal pressure -3 K alpha dT)."""
        return float(self.lam + 2.0 * self.mu / 3.0)

    @property
    def wave_speed(self) -> float:
        """Dilatational wave speed ``sqrt((lam + 2 mu) / rho)`` of the initial moduli, m/s (Eq. 3-5)."""
        return float(np.sqrt((self.lam + 2.0 * self.mu) / self.rho))

    # --- state --------------------------------------------------------------------------------
    def new_state(self, n: int) -> MaterialState:
        """A virgin state for ``n`` quadrature points."""
        if int(n) < 0:
            raise InputError(f"{material_label(self.name)}: number of quadrature points must be >= 0")
        return MaterialState.new(self.state_fields, n)

    def state_from_dict(self, data: Mapping[str, Any], n: int) -> MaterialState:
        """A state of ``n`` points restored from :meth:`MaterialState.to_dict` output, checked."""
        return MaterialState.from_dict(data, self.state_fields, n=n, name=self.name)

    # --- solver hooks -------------------------------------------------------------------------
    def batch_key(self) -> Hashable:
        """Materials with equal keys share one :meth:`internal_force` call (default: none)."""
        return id(self)

    def kernel_params(self, members: tuple) -> tuple:
        """Parameters of the kernel for a group of these ``members`` (``CellGroup.params``),
        computed once when the solver groups the cells (default: none)."""
        return ()

    def check_group(self, group: CellGroup) -> None:
        """Raise :class:`InputError` if the group's cells do not suit the model (e.g. too long for
        a crack band), before any stepping (default: any cells do)."""

    def inactive_cells(self, group: CellGroup) -> npt.NDArray[np.bool_] | None:
        """(k,) mask of the group's cells that have left the model (e.g. eroded), or None (none
        have): the solver's checks (inverted elements) skip them."""
        return None

    def describe_cell(self, group: CellGroup, i: int) -> str:
        """A few words on the state of the group's cell ``i`` for error messages (default none)."""
        return ""

    @abstractmethod
    def internal_force(self, group: CellGroup, u: npt.NDArray, f: npt.NDArray) -> tuple[float, float]:
        """Subtract the internal force of the group's cells from ``f``, update ``group.state``.

        Parameters
        ----------
        group
            The cells (all of materials with this one's :meth:`batch_key`) and their state.
        u
            Displacement of the local nodes, flat (x0, y0, z0, x1, ...), m.
        f
            Force vector of the local nodes (same layout), N; updated in place.

        Returns
        -------
        (recoverable, dissipated)
            Recoverable strain energy of the cells now and the energy they have dissipated
            since the start (cumulative), J.
        """

    def cell_stress(self, group: CellGroup, u: npt.NDArray) -> npt.NDArray:
        """Stress (k, 6) of the group's cells at ``u`` for output; the state is not updated."""
        return self.stress(group.strain(u), group.state.copy())

    # --- point-level law ----------------------------------------------------------------------
    @abstractmethod
    def stress(self, eps: np.ndarray, state: MaterialState | None = None,
               out: np.ndarray | None = None) -> np.ndarray:
        """Cauchy stress (n, 6), Pa, for the total strain ``eps`` (n, 6); updates ``state``."""

    @abstractmethod
    def strain_energy_density(self, eps: np.ndarray, state: MaterialState | None = None) -> np.ndarray:
        """Recoverable strain energy per unit volume (n,), J/m^3."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Parameters as plain values, with ``model`` (:attr:`model_name`), for a resolved scene."""


# ----------------------------------------------------------------------------- registry
_REGISTRY: dict[str, Callable[[dict, str], Material]] = {}


def register_material(model_name: str, factory: Callable[[dict, str], Material], *,
                      replace: bool = False) -> None:
    """Make a model known to :func:`material_from_mapping`.

    Parameters
    ----------
    model_name
        The ``model`` value of a scene-file material table (case-insensitive).
    factory
        ``factory(spec, name) -> Material``: ``spec`` is the table without ``model`` (a fresh
        dict), ``name`` the body's name for error messages.
    replace
        Allow a different factory to take over a registered name.
    """
    key = str(model_name).lower()
    if not key or not callable(factory):
        raise InputError(f"register_material needs a model name and a callable factory, got {model_name!r}")
    old = _REGISTRY.get(key)
    if old is not None and old != factory and not replace:
        raise InputError(f"material model {key!r} is already registered (pass replace=True to override)")
    _REGISTRY[key] = factory


def registered_materials() -> tuple[str, ...]:
    """Names of the registered material models, sorted."""
    return tuple(sorted(_REGISTRY))


def material_from_mapping(spec: Mapping[str, Any], name: str = "") -> Material:
    """Build a material from a scene-file table through the registry.

    Parameters
    ----------
    spec
        ``model`` (default ``"elastic"``) and the model's parameters (see each model's
        ``from_mapping``; docs/materials.md lists them).
    name
        Name of the body, used in error messages.
    """
    spec = dict(spec)
    model = str(spec.pop("model", DEFAULT_MODEL)).lower()
    factory = _REGISTRY.get(model)
    if factory is None:
        close = difflib.get_close_matches(model, _REGISTRY, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(f"{material_label(name)}: unknown material model {model!r}{hint}; "
                         f"registered models: {', '.join(registered_materials())}")
    return factory(spec, name)


def check_spec_keys(spec: Mapping[str, Any], model: str, name: str, required: Iterable[str],
                    optional: Iterable[str] = ()) -> None:
    """InputError unless ``spec`` holds every ``required`` key and no key outside both lists."""
    required = tuple(required)
    unknown = set(spec) - set(required) - set(optional)
    if unknown:
        raise InputError(f"{material_label(name)}: unknown keys {sorted(unknown)} for model {model!r}")
    for key in required:
        if key not in spec:
            raise InputError(f"{material_label(name)}: missing {key}")
