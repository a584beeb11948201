"""Image-based fabric analysis (thesis ch. 2 and 3.2.1).

Modules: :mod:`~fem_grains.imaging.io` (read/write volumes), :mod:`~.segment` (threshold,
distance map, watershed with T and l), :mod:`~.contacts` (contacts, normals, areas),
:mod:`~.morphology` (volume, sphericity, EI, inertia), :mod:`~.fabric` (fabric tensor, roses),
:mod:`~.network` (3-cycles, force chains, vectorial volume), :mod:`~.synthetic` (volumes with
known truth), :mod:`~.analyze` (the whole pipeline), :mod:`~.plots`, :mod:`~.cli`;
:mod:`~.surface` (rough-surface height maps, ch. 6) with :mod:`~.surface_cli`.
Submodules are imported on use (``from fem_grains.imaging import synthetic``).
"""
