"""Stage 1, the door: every input read, checked and repaired once into one record.

``read`` (:func:`~o3d_schrodinger.io.read.read_input`, the one entry), ``record`` (the record,
:class:`~o3d_schrodinger.io.record.InputRecord`, and the intensity rule), ``formats`` (the table
of file formats), ``mesh`` (a triangle mesh's checks and repairs), ``cloud`` (point clouds),
``meshfile`` and ``pointfile`` (one reader per format, through ``plyoff`` for PLY/OFF),
``uvtexture`` (UV images averaged per vertex), ``sampling`` (a textured Open3D mesh as vertex
colours and coloured points, for the user's own Open3D work), ``o3d_tensor`` (Open3D's tensor
API), ``checks`` and ``defects`` (what is wrong with an input). Nothing below this stage reads a file, checks an
Open3D type or repairs an input.
"""

from o3d_schrodinger.io.read import read_input

__all__ = ["read_input"]
