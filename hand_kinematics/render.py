# Copyright 2026 hand_kinematics contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
#
# SPDX-License-Identifier: Apache-2.0
"""
Headless 3-D pictures of the skeletal hand (matplotlib, Agg backend), from its URDF.

The picture is drawn from the URDF's own visual primitives (cylinders = bones, spheres =
joints and fingertips, the palm box) placed by the URDF's forward kinematics at q, so it shows
exactly what robot_state_publisher and rviz would show. Optionally the measured markers and
the model's reconstructed markers X-hat are overlaid. Everything is drawn in the root frame of
the URDF (the hand base {BH}); axes are labelled in millimetres with equal scaling.
"""

import io
import os

from hand_kinematics.model.names import JOINTS
import numpy as np

#: Colours (matplotlib) of the overlays.
MEASURED_COLOUR = '#1f5fbf'
RECONSTRUCTED_COLOUR = '#d62728'
#: Default view (deg): from dorsal, slightly radial and distal.
DEFAULT_VIEW = (50.0, -130.0)


def load_urdf(source):
    """
    Parse a URDF with yourdfpy (no meshes) and build its scene graph.

    Parameters
    ----------
    source : str or os.PathLike
        A file path, or the URDF text itself (a string starting with ``<``).

    Returns
    -------
    yourdfpy.URDF

    Raises
    ------
    FileNotFoundError
        If ``source`` is a path that does not exist.
    ValueError
        If the text is not a URDF yourdfpy can read.

    """
    import yourdfpy
    if isinstance(source, str) and source.lstrip().startswith('<'):
        stream = io.BytesIO(source.encode('utf-8'))
    else:
        path = os.fspath(source)
        if not os.path.isfile(path):
            raise FileNotFoundError(2, 'No such file', path)
        with open(path, 'rb') as f:
            stream = io.BytesIO(f.read())
    try:
        return yourdfpy.URDF.load(stream, build_scene_graph=True, load_meshes=False)
    except Exception as exc:  # lxml / yourdfpy raise many kinds
        raise ValueError(f'not a readable URDF: {exc}') from None


def joint_prefix(urdf):
    """
    Return the name prefix of the URDF's joints (e.g. ``'rh_'``).

    Raises
    ------
    ValueError
        If the URDF does not have the 26 hand joints with one common prefix.

    """
    first = [n for n in urdf.actuated_joint_names if n.endswith(JOINTS[0])]
    if len(first) != 1:
        raise ValueError(f'the URDF has no unique joint named <prefix>{JOINTS[0]}: '
                         'not a hand_kinematics URDF')
    prefix = first[0][:-len(JOINTS[0])]
    missing = [j for j in JOINTS if prefix + j not in urdf.joint_map]
    if missing:
        raise ValueError(f'the URDF lacks the joints {[prefix + j for j in missing]}')
    return prefix


def set_joints(urdf, q):
    """Set the URDF configuration from q (26,) rad in ``JOINTS`` order (None: all zero)."""
    prefix = joint_prefix(urdf)
    q = np.zeros(len(JOINTS)) if q is None else np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (len(JOINTS),):
        raise ValueError(f'q: expected {len(JOINTS)} joint angles, got {q.shape}')
    urdf.update_cfg({prefix + j: float(v) for j, v in zip(JOINTS, q)})


def urdf_primitives(urdf):
    """
    Return the visual primitives of a URDF at its current configuration, in its root frame.

    Returns
    -------
    dict
        ``cylinders``: list of ``(p0 (3,), p1 (3,), radius)``; ``spheres``: list of
        ``(centre (3,), radius, rgba)``; ``boxes``: list of ``(pose (4, 4), size (3,), rgba)``;
        all in m. ``frames``: ``{link name: pose (4, 4)}``.

    """
    root = urdf.base_link
    out = {'cylinders': [], 'spheres': [], 'boxes': [], 'frames': {}}
    colours = {m.name: m.color.rgba for m in urdf.robot.materials
               if m.color is not None}
    for link in urdf.robot.links:
        T = urdf.get_transform(link.name, root)
        out['frames'][link.name] = T
        for vis in link.visuals:
            V = T @ (vis.origin if vis.origin is not None else np.eye(4))
            rgba = None
            if vis.material is not None:
                if vis.material.color is not None:
                    rgba = vis.material.color.rgba
                else:
                    rgba = colours.get(vis.material.name)
            g = vis.geometry
            if g.cylinder is not None:
                half = 0.5 * g.cylinder.length * V[:3, 2]
                out['cylinders'].append((V[:3, 3] - half, V[:3, 3] + half,
                                         g.cylinder.radius))
            elif g.sphere is not None:
                out['spheres'].append((V[:3, 3], g.sphere.radius, rgba))
            elif g.box is not None:
                out['boxes'].append((V, np.asarray(g.box.size, dtype=float), rgba))
    return out


def _box_faces(T, size):
    half = 0.5 * np.asarray(size)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pts = (corners * half) @ T[:3, :3].T + T[:3, 3]
    quads = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4),
             (1, 3, 7, 5))
    return [pts[list(q)] for q in quads]


def render_primitives(output, primitives, markers=None, markers_hat=None, title=None,
                      view=DEFAULT_VIEW):
    """
    Draw primitives (and optional markers) to a PNG file.

    Parameters
    ----------
    output : str or os.PathLike
        PNG file to write; its folder must exist.
    primitives : dict
        From ``urdf_primitives``.
    markers, markers_hat : ndarray, shape (K, 3), optional
        Measured and reconstructed markers (m) in the root frame; NaN rows are skipped.
    title : str, optional
        Picture title; default ``'hand_kinematics skeletal hand'``.
    view : (float, float)
        Elevation and azimuth (deg).

    Raises
    ------
    FileNotFoundError
        If the output folder does not exist.

    """
    import matplotlib
    matplotlib.use('Agg', force=True)
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    folder = os.path.dirname(os.path.abspath(os.fspath(output)))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f'output folder does not exist: {folder}')
    mm = 1000.0
    fig = Figure(figsize=(8.0, 7.0), dpi=110)
    ax = fig.add_subplot(projection='3d')
    pts = []
    for T, size, rgba in primitives['boxes']:
        faces = [f * mm for f in _box_faces(T, size)]
        colour = rgba if rgba is not None else (0.8, 0.65, 0.55, 1.0)
        ax.add_collection3d(Poly3DCollection(faces, facecolor=(*colour[:3], 0.25),
                                             edgecolor=(*colour[:3], 0.6), linewidth=0.5))
        pts.extend(np.concatenate(faces))
    for p0, p1, r in primitives['cylinders']:
        seg = np.array([p0, p1]) * mm
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color='#c9967a', linewidth=max(1.0, r * mm),
                solid_capstyle='round', alpha=0.9)
        pts.extend(seg)
    if primitives['spheres']:
        c = np.array([s[0] for s in primitives['spheres']]) * mm
        r = np.array([s[1] for s in primitives['spheres']]) * mm
        cols = [s[2] if s[2] is not None else (0.7, 0.3, 0.3, 1.0)
                for s in primitives['spheres']]
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=(1.6 * r) ** 2, c=cols, depthshade=False,
                   edgecolors='k', linewidths=0.3, label='joints (CoRs) and tips')
        pts.extend(c)
    for data, colour, marker, label in ((markers, MEASURED_COLOUR, 'o', 'measured markers X'),
                                        (markers_hat, RECONSTRUCTED_COLOUR, 'x',
                                         'reconstructed markers X-hat')):
        if data is None:
            continue
        d = np.asarray(data, dtype=float) * mm
        d = d[np.isfinite(d).all(axis=1)]
        if len(d):
            ax.scatter(d[:, 0], d[:, 1], d[:, 2], s=22, c=colour, marker=marker,
                       depthshade=False, label=label)
            pts.extend(d)
    pts = np.array(pts) if pts else np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) + 5.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel('x (mm)')
    ax.set_ylabel('y (mm)')
    ax.set_zlabel('z (mm)')
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_title(title or 'hand_kinematics skeletal hand')
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(os.fspath(output), format='png')


def render_urdf(output, urdf, q=None, markers=None, markers_hat=None, title=None,
                view=DEFAULT_VIEW):
    """
    Render a hand URDF at q to a PNG file.

    Parameters
    ----------
    output : str or os.PathLike
        PNG file to write.
    urdf : yourdfpy.URDF or str
        A loaded URDF, its path, or its text.
    q : ndarray, shape (26,), optional
        Joint angles (rad), ``JOINTS`` order; default zeros (posture S1).
    markers, markers_hat : ndarray, shape (K, 3), optional
        Measured / reconstructed markers (m) in the URDF root frame ({BH}).
    title : str, optional
        Picture title.
    view : (float, float)
        Elevation and azimuth (deg).

    """
    if not hasattr(urdf, 'update_cfg'):
        urdf = load_urdf(urdf)
    set_joints(urdf, q)
    render_primitives(output, urdf_primitives(urdf), markers, markers_hat, title, view)


def markers_in_bh(markers):
    """
    Express one frame of markers (25, 3) in {W} in the real {BH} of that frame.

    Raises
    ------
    ValueError
        If the BH cluster of the frame is missing or degenerate.

    """
    from hand_kinematics.kinematics.frames import bh_from_markers
    m = np.asarray(markers, dtype=float)[None]
    bh2w, ok = bh_from_markers(m)
    if not ok[0]:
        raise ValueError('markers: the BH cluster (BH0, BHx, BHy) is missing or degenerate '
                         'in the selected frame')
    R, o = bh2w[0, :3, :3], bh2w[0, :3, 3]
    return (m[0] - o) @ R
