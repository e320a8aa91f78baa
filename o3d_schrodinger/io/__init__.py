"""Stage 1, input: mesh, point-cloud and texture files read and checked, repairs reported.

``meshfile`` (every format, through ``plyoff`` for PLY/OFF), ``uvtexture`` (UV images averaged
per vertex), ``o3d_tensor`` (Open3D's tensor API), ``checks`` and ``defects`` (what is wrong
with an input), ``mesh`` (the checked, repaired :class:`~o3d_schrodinger.io.mesh.MeshData`),
and ``export`` (descriptions back to Open3D geometry).
"""
