"""Workflows driven by scene files (``fem-grains run SCENE``).

Each scene type is one module that declares its schema once, as typed settings, validates a
scene in one pass (``read_scene``) and runs the pipeline from those settings (``run_scene``):

* :mod:`fem_grains.workflow.grains` (schema: :mod:`fem_grains.workflow.grains_settings`), the
  image-to-stress pipeline: image, labels, meshes or a synthetic sample -> meshed grains in an
  oedometer -> histories, fields, per-grain tables, plots;
* :mod:`fem_grains.workflow.fcc_triaxial`: an FCC array of spheres under triaxial compression,
  the test of :mod:`fem_grains.workflow.fcc_array` (shared with the validation case
  ``thornton``);
* :mod:`fem_grains.workflow.grain_compression`: one grain (from ``virtualise``, a mesh, labels,
  or a sphere) seated on its convex hull's stable face
  (:mod:`fem_grains.workflow.resting_position`) and compressed between two rigid platens (ch. 5.3).

:mod:`fem_grains.workflow.plots` draws the thesis's charts of ch. 3.3 from the histories and
:mod:`fem_grains.workflow.cli` adds the ``run`` and ``scene`` commands.
:mod:`fem_grains.workflow.report` draws a grains run's pictures (sections, chains, 3-D grains) and
writes its ``report.html``.
:mod:`fem_grains.workflow.kinetic_ramp` moves a grains run's platen after the seating as fast as
keeps the sample's kinetic energy at a set fraction of the work done (``ramp = "kinetic_bound"``).
"""
