"""The procedural harbour: a seeded container terminal as one MuJoCo model.

One concept a module, read in this order:

- :mod:`~simgen.harbour.config`: dimensions, rendering constants, :class:`SceneConfig`;
- :mod:`~simgen.harbour.layout`: what stands where, pure data (no MuJoCo);
- :mod:`~simgen.harbour.textures`: procedural textures (numpy);
- :mod:`~simgen.harbour.mesh`: the mesh builder that merges boxes into a few meshes;
- :mod:`~simgen.harbour.materials`: which texture and material each class gets;
- :mod:`~simgen.harbour.geometry`: layout objects -> quads in merged meshes;
- :mod:`~simgen.harbour.build`: the :class:`mujoco.MjSpec`, lights, sky, fog; geom classes;
- :mod:`~simgen.harbour.cli`: the ``simgen scene`` command.

This package's top level imports no MuJoCo: the layout and its queries are usable without
it (``from simgen.harbour import SceneConfig, flight_area``); the model is built by
``simgen.harbour.build.build_spec``.
"""

from simgen.harbour.config import SceneConfig, SceneConfigError
from simgen.harbour.layout import (
    Layout,
    container_boxes,
    flight_area,
    plan_layout,
    sun_direction,
    sun_position,
)

__all__ = [
    "Layout",
    "SceneConfig",
    "SceneConfigError",
    "container_boxes",
    "flight_area",
    "plan_layout",
    "sun_direction",
    "sun_position",
]
