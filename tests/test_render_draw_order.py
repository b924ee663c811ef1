"""Filament's draw order follows the model: where two geoms' surfaces meet a pixel at one depth,
the same geom wins it in every process (simgen.render.filament, *Draw order*).

Six mesh slabs overlap with their tops in one plane, so every overlap is a tie that the draw
order alone decides. mjrf made the renderables' material instances in the order of a hash
set of their addresses, again at each render call, and four of five fresh processes drew four
different pictures of this scene (docs/notes/renderer-race.md); drawn in fresh processes
here, every frame is the same bytes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

SLABS = 6

#: One fresh process: the scene's frame drawn twice by one renderer, as sha256s and the pixel
#: count of each geom's id.
SCRIPT = r"""
import hashlib, json, sys
import mujoco
import numpy as np
from simgen.render.backend import select_gl_backend
from simgen.render.filament import FilamentRenderer

select_gl_backend()
n = int(sys.argv[1])
box = "-1 -1 0 1 -1 0 1 1 0 -1 1 0 -1 -1 -1 1 -1 -1 1 1 -1 -1 1 -1"
assets = "".join(f'<mesh name="m{k}" vertex="{box}"/>'
                 f'<material name="c{k}" rgba="{k * 37 % 10 / 10} 0.5 {k * 53 % 10 / 10} 1"/>'
                 for k in range(n))
geoms = "".join(f'<geom type="mesh" mesh="m{k}" pos="{0.25 * k} {0.1 * k} 0" material="c{k}"/>'
                for k in range(n))
model = mujoco.MjModel.from_xml_string(
    f'<mujoco><asset>{assets}</asset><worldbody><light pos="0 0 5" dir="0 0 -1"/>{geoms}'
    '<camera name="c" pos="0.8 -3 2.5" xyaxes="1 0 0 0 0.6 0.8"/></worldbody></mujoco>')
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
frames = []
with FilamentRenderer(model, 48, 64, np.arange(1, model.ngeom + 1, dtype=np.uint8)) as r:
    for _ in range(2):
        rgb, depth, seg = r.render(data)
        frames.append({k: hashlib.sha256(a.tobytes()).hexdigest()
                       for k, a in (("rgb", rgb), ("depth", depth), ("seg", seg))})
np.save(sys.argv[2], seg)
print(json.dumps(frames))
"""


def _draw(tmp_path, k: int) -> tuple[list[dict], np.ndarray]:
    out = tmp_path / f"seg{k}.npy"
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(SLABS), str(out)], env=os.environ,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), np.load(out)


def test_ties_resolve_the_same_in_every_process(tmp_path):
    runs = [_draw(tmp_path, k) for k in range(3)]
    first, seg = runs[0]
    for frames, other in runs[1:]:
        assert [f["seg"] for f in frames] == [f["seg"] for f in first]
        assert [f["depth"] for f in frames] == [f["depth"] for f in first]
        assert frames[0]["rgb"] == first[0]["rgb"]  # a fresh context's first frame
        np.testing.assert_array_equal(other, seg)
    assert first[1]["seg"] == first[0]["seg"]  # and from frame to frame
    counts = np.bincount(seg.ravel(), minlength=SLABS + 1)
    assert (counts[1:] > 0).all(), counts  # every slab shows
