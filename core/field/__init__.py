"""The take as a radiance field, by stage: volume rendering (volume.py), closest points on the mesh
(closest.py), the shell field with its renderers and file (shell.py), fitting its texture (fit.py).
No bpy; callers import from the module a name lives in."""
