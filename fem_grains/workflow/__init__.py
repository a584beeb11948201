"""Workflows driven by scene files (``fem-grains run SCENE``): the image-to-stress pipeline.

:mod:`fem_grains.workflow.grains` is the scene type ``grains`` (image, labels, meshes or a
synthetic sample -> meshed grains in an oedometer -> histories, fields, per-grain tables, plots);
:mod:`fem_grains.workflow.plots` draws the thesis's charts of ch. 3.3 from its histories and
:mod:`fem_grains.workflow.cli` adds the ``run`` and ``scene`` commands.
"""
