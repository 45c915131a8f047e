"""The take as a radiance field, by stage. No bpy; callers import from the module a name lives in.

- volume.py: volume rendering as small pure functions over rays and samples (NeP eq. 9)
- closest.py: exact closest points on a triangle mesh, and the grid that finds them fast
- shell.py: the field itself (HeadField, the field of one frame, per-frame warps)
- render_dense.py: the dense reference renderer and the worker pool of its rays
- render_fast.py: the renderer that skips empty space by rasterizing the frame's mesh
- file.py: the field's .npz file
- fit.py: fitting the field's texture to captured images
- band.py: the hybrid field's volumetric band (prismatic shells addressed by (u, v, h)) and its SH residual
- render_band.py: the band drawn layer by layer with the rasterizer, composited by eq. 9
- fit_band.py: fitting the band, T_E and the residual to a capture (Adam, then conjugate gradients)
"""
