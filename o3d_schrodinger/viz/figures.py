"""Headless PNG figures: distance matrices side by side, and per-vertex fields on a mesh.

Everything draws on a :class:`matplotlib.figure.Figure` with the Agg canvas, so no display and
no pyplot state are involved and the caller's matplotlib backend is left alone.

* :func:`distance_matrix_figure` -- one normalised distance matrix per panel, rows and columns
  grouped by class (Fig. 3 of the seed paper).
* :func:`field_figure` -- one mesh drawn once per field (texture, potential, heat kernel,
  distance map ...), flat-shaded with a fixed light so the shape reads as 3-D.
* :func:`choose_view` -- the default camera of :func:`field_figure`.

References
----------
R. Iglesias, R. Kimmel, "Schrodinger Diffusion for Shape Analysis with Texture", ECCV 2012
workshops.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np

from o3d_schrodinger.viz.camera import (axis_index, eye_direction, choose_view, colormap,
                                        lambert_shade)

__all__ = ["distance_matrix_figure", "field_figure", "choose_view", "class_order", "lambert_shade",
           "colormap"]

log = logging.getLogger(__name__)

#: Colormaps (perceptually uniform) used when a field names none.
DEFAULT_CMAP = "viridis"
#: Free border, as a fraction of a panel, around the drawn mesh.
FIT_MARGIN = 0.03
#: Width of one character, as a fraction of the font size (DejaVu Sans averages about 0.55).
CHAR_WIDTH = 0.58
#: Look of a marked vertex (a heat source): a cyan disc with a black rim, drawn on top.
MARK_STYLE = dict(s=70, c=[(0.0, 0.85, 1.0)], edgecolors="black", linewidths=1.0, depthshade=False)


def wrap_text(text, width_inches, fontsize):
    """``text`` broken at spaces into lines that fit ``width_inches`` at ``fontsize`` points.

    Parameters
    ----------
    text : str
        Existing newlines are kept (each part is wrapped on its own).
    width_inches : float
    fontsize : float
        In points.

    Returns
    -------
    (str, int)
        The text with newlines, and its number of lines.
    """
    import textwrap

    chars = max(8, int(width_inches * 72.0 / (CHAR_WIDTH * fontsize)))
    lines = [ln for part in str(text).split("\n") for ln in (textwrap.wrap(part, chars) or [""])]
    return "\n".join(lines), len(lines)


def _figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path, dpi) -> Path:
    out = Path(os.fspath(path))
    if out.suffix.lower() != ".png":
        raise ValueError(f"path must end in .png, got {str(out)!r}")
    if not out.parent.is_dir():
        raise OSError(f"{out.parent}: no such directory")
    from o3d_schrodinger.files import write_atomically

    with write_atomically(out, what="figure") as fh:  # a full disk leaves no partial PNG
        fig.savefig(fh, dpi=dpi, facecolor="white", format="png")
    log.info("wrote %s", out)
    return out


# --------------------------------------------------------------------------- distance matrices
def class_order(labels):
    """Stable order that groups equal labels, classes sorted by name.

    Parameters
    ----------
    labels : sequence of str, length n

    Returns
    -------
    order : (n,) int64
        ``labels[order]`` is grouped by class; within a class the input order is kept.
    classes : list of str
        Class names in display order.
    bounds : (len(classes) + 1,) int64
        Block ``c`` occupies rows ``bounds[c]:bounds[c + 1]`` after reordering.
    """
    lab = np.asarray([str(x) for x in labels])
    classes = sorted(set(lab.tolist()))
    code = np.array([classes.index(x) for x in lab], dtype=np.int64)
    order = np.argsort(code, kind="stable")
    counts = np.bincount(code, minlength=len(classes))
    return order, classes, np.concatenate([[0], np.cumsum(counts)])


def distance_matrix_figure(matrices, labels, path, *, title=None, cmap="viridis", dpi=150) -> Path:
    """Distance matrices side by side, each normalised by its maximum, grouped by class.

    Parameters
    ----------
    matrices : dict of str -> (n, n) array_like of float
        Panel title -> distance matrix, e.g. ``{"V = 0": D0, "log-gradient": D1}``.
    labels : sequence of str, length n
        Class of each shape; rows and columns are reordered by :func:`class_order`.
    path : str or path-like
        Output ``.png`` file.
    title : str, optional
        Figure title.
    cmap : str
        Matplotlib colormap (small = dark with the default).
    dpi : int

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        No matrices, a matrix that is not ``(n, n)`` with ``n = len(labels)``, or a
        non-finite entry.
    """
    if not isinstance(matrices, dict) or not matrices:
        raise ValueError("matrices must be a non-empty dict of name -> (n, n) array, got "
                         f"{type(matrices).__name__} {matrices!r:.40}")
    labels = list(labels)
    n = len(labels)
    if n == 0:
        raise ValueError("labels must name the class of at least one shape, got none")
    mats = {}
    for name, m in matrices.items():
        a = np.asarray(m, dtype=np.float64)
        if a.shape != (n, n):
            raise ValueError(f"matrices[{name!r}] must be ({n}, {n}) for {n} labels, "
                             f"got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"matrices[{name!r}] has {int(np.sum(~np.isfinite(a)))} NaN or "
                             "infinite entries")
        top = np.abs(a).max() if a.size else 0.0
        mats[name] = a / top if top > 0 else a
    order, classes, bounds = class_order(labels)
    centres = 0.5 * (bounds[:-1] + bounds[1:]) - 0.5
    npan = len(mats)
    small = max(len(c) for c in classes) * 0.07 + 0.6          # room for the tick labels, inches
    side = 4.2
    fig = _figure(npan * (side + 0.25) + small + 1.0, side + small + (0.5 if title else 0.2))
    fontsize = 9 if len(classes) <= 12 else 7
    axes = fig.subplots(1, npan, squeeze=False)[0]
    image = None
    for ax, (name, a) in zip(axes, mats.items()):
        image = ax.imshow(a[np.ix_(order, order)], cmap=cmap, vmin=0.0, vmax=1.0,
                          interpolation="nearest")
        for b in bounds[1:-1]:
            ax.axhline(b - 0.5, color="white", lw=0.8)
            ax.axvline(b - 0.5, color="white", lw=0.8)
        ax.set_xticks(centres)
        ax.set_xticklabels(classes, rotation=60, ha="right", rotation_mode="anchor",
                           fontsize=fontsize)
        ax.set_yticks(centres)
        ax.set_yticklabels(classes if ax is axes[0] else [], fontsize=fontsize)
        ax.tick_params(length=0)
        ax.set_title(str(name), fontsize=11)
    cbar = fig.colorbar(image, ax=list(axes), shrink=0.8, pad=0.02, fraction=0.04)
    cbar.set_label("distance / max", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.set_layout_engine("constrained")
    return _save(fig, path, dpi)


# --------------------------------------------------------------------------- mesh views
def _check_field(name, values, n):
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"field {name!r} must have one value per vertex, shape ({n},), "
                         f"got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"field {name!r} has {int(np.sum(~np.isfinite(a)))} NaN or infinite "
                         "values")
    return a


def _parse_fields(fields, n):
    if isinstance(fields, (str, bytes)) or not hasattr(fields, "__iter__"):
        raise ValueError("fields must be a sequence of (title, values) pairs, got "
                         f"{type(fields).__name__}")
    out = []
    for item in fields:
        if not isinstance(item, (tuple, list)) or len(item) not in (2, 3):
            raise ValueError("each field must be (title, values) or (title, values, options), got "
                             f"{item!r:.60}")
        opts = item[2] if len(item) == 3 else {}
        opts = dict(opts) if isinstance(opts, dict) else {"cmap": opts}
        unknown = set(opts) - {"cmap", "vmin", "vmax", "label", "mark"}
        if unknown:
            raise ValueError(f"field {item[0]!r}: unknown options {sorted(unknown)}; "
                             "expected cmap, vmin, vmax, label, mark")
        mark = opts.get("mark")
        if mark is not None and (isinstance(mark, bool) or not isinstance(mark, (int, np.integer))
                                 or not 0 <= int(mark) < n):
            raise ValueError(f"field {item[0]!r}: mark must be a vertex index in [0, {n}), "
                             f"got {mark!r}")
        values = _check_field(item[0], item[1], n)
        vmin = float(values.min()) if opts.get("vmin") is None else float(opts["vmin"])
        vmax = float(values.max()) if opts.get("vmax") is None else float(opts["vmax"])
        if not (math.isfinite(vmin) and math.isfinite(vmax)):
            raise ValueError(f"field {item[0]!r}: vmin and vmax must be finite, got {vmin}, {vmax}")
        if not vmax > vmin:
            vmin, vmax = vmin - 0.5, vmax + 0.5
        out.append((str(item[0]), values, dict(cmap=colormap(opts.get("cmap", DEFAULT_CMAP)),
                                                vmin=vmin, vmax=vmax, label=opts.get("label"),
                                                mark=None if mark is None else int(mark))))
    return out


def _view(view, vertices, focus):
    if view is None:
        return choose_view(vertices, toward=focus)
    if len(view) not in (2, 3):
        raise ValueError(f"view must be (elev, azim) or (elev, azim, vertical_axis), got {view!r}")
    vertical = view[2] if len(view) == 3 else "z"
    if vertical not in ("x", "y", "z"):
        raise ValueError(f"view's vertical axis must be 'x', 'y' or 'z', got {vertical!r}")
    return float(view[0]), float(view[1]), vertical


def _check_geometry(vertices, triangles):
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise ValueError(f"vertices must be an (n, 3) array with n >= 3, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"vertices have {int(np.sum(~np.isfinite(v).all(axis=1)))} rows with NaN "
                         "or infinite coordinates")
    if triangles is None:                      # a point cloud
        return v, np.zeros((0, 3), dtype=np.int64)
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] == 0 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"triangles must be a non-empty (m, 3) array of int, got shape {t.shape} "
                         f"and dtype {t.dtype}; pass None for a point cloud")
    if t.min() < 0 or t.max() >= v.shape[0]:
        raise ValueError(f"triangle indices must lie in [0, {v.shape[0]}), got range "
                         f"[{t.min()}, {t.max()}]")
    return v, t


def _fit_zoom(ax, vertices, extent, *, margin=FIT_MARGIN):
    """The ``set_box_aspect`` zoom at which the projected mesh just fills ``ax``."""
    from mpl_toolkits.mplot3d import proj3d

    ax.set_box_aspect(tuple(extent), zoom=1.0)
    ax.apply_aspect()
    x, y, _ = proj3d.proj_transform(vertices[:, 0], vertices[:, 1], vertices[:, 2], ax.get_proj())
    frac = ax.transAxes.inverted().transform(ax.transData.transform(np.column_stack([x, y])))
    reach = float(np.abs(frac - 0.5).max())
    return float(np.clip((0.5 - margin) / reach, 0.2, 5.0)) if reach > 0 else 1.0


def field_figure(vertices, triangles, fields, path, *, colors=None, title=None, view=None,
                 focus=None, ncols=None, row_starts=(), panel_size=3.4, dpi=150) -> Path:
    """Draw one mesh once per field, side by side, and write a PNG.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int, or None
        None draws the vertices as a point cloud (dots, far to near).
    fields : sequence of (str, (n,) array_like of float[, str or dict])
        ``(title, values[, options])`` per panel: per-vertex scalars, each face coloured by
        the mean of its vertices' values, with a colour bar under the panel. ``options`` is a
        colormap name or a dict with ``cmap`` (default :data:`DEFAULT_CMAP`, passed through
        :func:`colormap`), ``vmin`` and ``vmax`` (default: the values' range; values outside
        are clipped and the colour bar shows an arrow), ``label`` (the colour bar's label,
        with units) and ``mark`` (a vertex drawn as a cyan disc on top, e.g. a heat source).
        Titles and the figure title are wrapped to fit their width.
    path : str or path-like
        Output ``.png`` file.
    colors : (n, 3) array_like of float in [0, 1], optional
        Vertex colours; when given, a first panel shows the texture.
    title : str, optional
        Figure title.
    view : (elev, azim) or (elev, azim, vertical_axis), optional
        Camera in degrees (``Axes3D.view_init``, vertical axis ``"z"`` unless given); default
        :func:`choose_view`.
    focus : int, optional
        Vertex that the default view should show (e.g. a heat source).
    ncols : int, optional
        Panels per row; default: all in one row up to 4 panels, else as few rows of at most
        4 as possible, balanced (6 panels: 2 rows of 3).
    row_starts : sequence of int
        Indices in ``fields`` of panels that begin a new row (the texture panel, drawn first
        when ``colors`` is given, shifts them by one), so that groups stay aligned.
    panel_size : float
        Width of one panel in inches.
    dpi : int

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Bad shapes, indices out of range, non-finite values, colours outside ``[0, 1]``, or
        nothing to draw.

    Notes
    -----
    Faces are flat-shaded (two-sided Lambert, :func:`lambert_shade`), sorted far to near
    (painter's order) and drawn in an orthographic 3-D axes with equal aspect, zoomed so the
    mesh fills its panel (:data:`FIT_MARGIN`).
    """
    v, t = _check_geometry(vertices, triangles)
    n = v.shape[0]
    panels = _parse_fields(fields, n)
    if colors is not None:
        panels.insert(0, ("texture", _checked_colors(colors, n), None))
    if not panels:
        raise ValueError("nothing to draw: give at least one field or colors")
    if focus is not None and not 0 <= int(focus) < n:
        raise ValueError(f"focus must be a vertex index in [0, {n}), got {focus!r}")
    ncols, cells = _grid(len(panels), ncols, {int(i) + (colors is not None) for i in row_starts})
    nrows = cells[-1][0] + 1

    elev, azim, vertical = _view(view, v, None if focus is None else v[int(focus)])
    scene = _Scene(v, t, eye_direction(elev, azim, vertical), vertical, elev, azim)
    has_bar = any(cm is not None for _, _, cm in panels)
    has_label = any(cm is not None and cm.get("label") for _, _, cm in panels)
    names = [wrap_text(name, 0.96 * panel_size, 11) for name, _, _ in panels]
    name_lines = max(k for _, k in names)
    title_text, title_lines = wrap_text(title, 0.96 * panel_size * ncols, 12) if title else ("", 0)
    title_h = 0.12 + 0.22 * title_lines if title else 0.0
    name_h = 0.15 + 0.2 * name_lines
    bar_h = (0.8 + (0.22 if has_label else 0.0)) if has_bar else 0.1
    mesh_h = panel_size * 1.05
    cell_h = name_h + mesh_h + bar_h
    height = title_h + nrows * cell_h
    fig = _figure(panel_size * ncols, height)
    dot = float(np.clip(6000.0 / max(n, 1), 0.5, 12.0)) * (panel_size / 3.4) ** 2
    width = 1.0 / ncols
    for i, (name, values, opts) in enumerate(panels):
        row, col = cells[i]
        bottom = height - title_h - (row + 1) * cell_h          # inches
        ax = fig.add_axes((col * width, (bottom + bar_h) / height, width, mesh_h / height),
                          projection="3d")
        norm = scene.draw(ax, values, opts, dot)
        fig.text((col + 0.5) * width, (bottom + cell_h - 0.08) / height, names[i][0],
                 ha="center", va="top", fontsize=11, linespacing=1.1)
        if opts is not None:
            lift = 0.22 if has_label else 0.0
            cax = fig.add_axes((col * width + 0.15 * width, (bottom + 0.55 + lift) / height,
                                0.7 * width, 0.13 / height))
            _colour_bar(fig, cax, values, opts, norm)
    if title:
        fig.text(0.5, 1.0 - 0.1 / height, title_text, ha="center", va="top", fontsize=12,
                 linespacing=1.15)
    return _save(fig, path, dpi)


def _checked_colors(colors, n):
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != (n, 3):
        raise ValueError(f"colors must be ({n}, 3), got shape {c.shape}")
    if not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 1:
        raise ValueError(f"colors must be finite and lie in [0, 1], got range "
                         f"[{np.nanmin(c):g}, {np.nanmax(c):g}]")
    return c


def _grid(count, ncols, starts):
    """``(ncols, [(row, col) per panel])``: at most ``ncols`` a row (default: all in one row up
    to 4 panels, else balanced rows of at most 4), a new row at each index of ``starts``."""
    if ncols is None:
        rows = -(-count // 4)
        ncols = -(-count // rows)
    elif int(ncols) < 1:
        raise ValueError(f"ncols must be a positive integer, got {ncols!r}")
    ncols = min(int(ncols), count)
    cells, row, col = [], 0, 0
    for i in range(count):
        if col == ncols or (i in starts and col > 0):
            row, col = row + 1, 0
        cells.append((row, col))
        col += 1
    return ncols, cells


class _Scene:
    """One mesh (or point cloud) seen from one camera: its painter's order and shading, drawn
    into each panel's axes alike."""

    def __init__(self, v, t, eye, vertical, elev, azim):
        self.v, self.vertical, self.elev, self.azim = v, vertical, elev, azim
        self.points = t.shape[0] == 0
        if self.points:
            self.order = np.argsort(v @ eye)                       # far to near
            self.shade = np.ones((v.shape[0], 1))
        else:
            shade = lambert_shade(v, t, eye, up=np.eye(3)[axis_index(vertical)])[:, None]
            self.order = np.argsort(v[t].mean(axis=1) @ eye)     # far to near: painter's order
            self.t, self.shade = t[self.order], shade[self.order]
            self.verts = v[self.t]
        lo, hi = v.min(axis=0), v.max(axis=0)
        self.lo = lo
        self.extent = np.maximum(hi - lo, 1e-9 * max(float((hi - lo).max()), 1e-300))
        self.zoom = None

    def draw(self, ax, values, opts, dot):
        """Draw the per-vertex ``values`` (RGB rows when ``opts`` is None) into ``ax``; returns
        the colour scale (None for RGB)."""
        from matplotlib.colors import Normalize
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        v, lo, extent = self.v, self.lo, self.extent
        ax.computed_zorder = False               # draw order = zorder: marks stay on top
        per = (values[self.order] if self.points else values[self.t].mean(axis=1))
        norm = None
        if opts is None:
            rgb = per
        else:
            norm = Normalize(vmin=opts["vmin"], vmax=opts["vmax"], clip=True)
            rgb = opts["cmap"](norm(per))[:, :3]
        rgb = np.clip(rgb * self.shade, 0.0, 1.0)
        if self.points:
            p = v[self.order]
            # a thin grey rim keeps white points visible on the white background
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=rgb, s=dot, marker="o", linewidths=0.2,
                       edgecolors=(0.55, 0.55, 0.55), depthshade=False, zorder=1)
        else:
            ax.add_collection3d(Poly3DCollection(self.verts, facecolors=rgb, edgecolors=rgb,
                                                 linewidths=0.15, antialiased=False,
                                                 zsort="average", zorder=1))
        if opts is not None and opts.get("mark") is not None:
            m = v[opts["mark"]]
            ax.scatter([m[0]], [m[1]], [m[2]], zorder=5, **MARK_STYLE)
        ax.set_proj_type("ortho")
        ax.set_xlim(lo[0], lo[0] + extent[0])
        ax.set_ylim(lo[1], lo[1] + extent[1])
        ax.set_zlim(lo[2], lo[2] + extent[2])
        ax.view_init(elev=self.elev, azim=self.azim, vertical_axis=self.vertical)  # before the
        if self.zoom is None:                                   # aspect: it depends on the vertical
            self.zoom = _fit_zoom(ax, v, extent)
        ax.set_box_aspect(tuple(extent), zoom=self.zoom)
        ax.set_axis_off()
        return norm


def _colour_bar(fig, cax, values, opts, norm):
    """The panel's horizontal colour bar, with an arrow where values were clipped."""
    from matplotlib.cm import ScalarMappable

    over, under = values.max() > opts["vmax"], values.min() < opts["vmin"]
    extend = {(True, True): "both", (True, False): "max", (False, True): "min"}.get(
        (bool(over), bool(under)), "neither")
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=opts["cmap"]), cax=cax,
                       orientation="horizontal", extend=extend)
    bar.ax.tick_params(labelsize=8)
    bar.formatter.set_powerlimits((-3, 4))
    bar.update_ticks()
    if opts.get("label"):
        bar.set_label(opts["label"], fontsize=9)
