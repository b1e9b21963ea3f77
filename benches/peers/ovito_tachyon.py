"""The default scene's lattice rendered by OVITO's Tachyon: the peer `cand-gpu render` is
measured against (BENCHMARKS.md, "OVITO Tachyon on this machine").

CsCl, a = 4.12 Å, 80³ cells (1,024,000 atoms) with the radii and colours cand-gpu draws, a
perspective view along (4, 3, -2), 1920×1080, Tachyon with antialiasing and without ambient
occlusion. Run it as a whole process:

    python -m venv venv && venv/bin/pip install ovito
    /usr/bin/time venv/bin/python benches/peers/ovito_tachyon.py tachyon.png
"""
import sys
import numpy as np
from ovito.data import DataCollection, SimulationCell, ParticleType
from ovito.pipeline import Pipeline, StaticSource
from ovito.vis import Viewport, TachyonRenderer

n, a = 80, 4.12
g = np.arange(n)
base = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * a
pos = np.concatenate([base, base + a / 2])
types = np.concatenate([np.full(len(base), 1), np.full(len(base), 2)])
data = DataCollection()
cell = SimulationCell(pbc=(False, False, False))
cell[...] = [[n * a, 0, 0, 0], [0, n * a, 0, 0], [0, 0, n * a, 0]]
cell.vis.enabled = False
data.objects.append(cell)
p = data.create_particles(count=len(pos))
p.create_property("Position", data=pos)
t = p.create_property("Particle Type", data=types)
t.types.append(ParticleType(id=1, name="Cs", radius=1.22, color=(0.34, 0.09, 0.56)))
t.types.append(ParticleType(id=2, name="Cl", radius=0.51, color=(0.12, 0.94, 0.12)))
pipe = Pipeline(source=StaticSource(data=data))
pipe.add_to_scene()
vp = Viewport(type=Viewport.Type.Perspective, camera_dir=(4, 3, -2), fov=np.radians(15.0))
vp.zoom_all(size=(1920, 1080))
vp.render_image(size=(1920, 1080), filename=sys.argv[1], renderer=TachyonRenderer(ambient_occlusion=False, antialiasing=True))
