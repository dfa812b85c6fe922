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
Kinematic tree of a robot hand from its URDF: fast numpy forward kinematics and Jacobians.

Only the kinematics is read (links, joints, origins, axes, limits, mimic tags); visuals,
collisions and meshes are ignored, so a URDF whose mesh files are absent loads fine.

Joint values
------------
The *independent* (commandable) joints are the revolute, continuous and prismatic joints
without a ``<mimic>`` tag, in URDF document order (``RobotModel.joint_names``). A mimic joint
``j`` follows its master: ``q_j = multiplier * q_master + offset`` (chains of mimic joints are
resolved to the independent joint at their root). Mimic joints are never commanded: every
vector ``q`` in this module has one entry per independent joint, ``(n,)`` in rad (m for a
prismatic joint).

Speed
-----
The readable reference (:meth:`RobotModel.transforms`, :meth:`PointSet.evaluate_reference`):
joints are grouped by their depth in the tree; each depth level is one batched numpy step
(Rodrigues rotations and ``matmul`` on stacks), so a 16-joint hand's FK costs a handful of
numpy calls, not one per joint. :meth:`PointSet.evaluate` runs the same arithmetic as one
compiled kernel (:mod:`fk_kernel`, numba) where ``compiled.kernel_available()``, a few
microseconds instead of about a hundred; a test holds the two equal to 1e-9.

Point Jacobians are analytic: for a revolute joint with world axis ``a`` through origin
``o``, ``dp/dq = a x (p - o)``; prismatic ``dp/dq = a``; mimic joints add ``multiplier``
times their column to their master's.

"""

from dataclasses import dataclass
import math
from pathlib import Path

from hand_kinematics.compiled import choose_kernel
from hand_kinematics.retargeting import fk_kernel
from lxml import etree
import numpy as np


MOVABLE_TYPES = ('revolute', 'continuous', 'prismatic')
SUPPORTED_TYPES = MOVABLE_TYPES + ('fixed',)


@dataclass(frozen=True)
class UrdfJoint:
    """
    One URDF joint as parsed (SI units).

    Attributes
    ----------
    name, type, parent, child : str
    origin : ndarray, shape (4, 4)
        Parent link frame -> joint frame at zero (``<origin xyz rpy>``).
    axis : ndarray, shape (3,)
        Unit axis in the joint frame.
    lower, upper : float
        Position limits (rad or m); -inf/inf for continuous joints or absent limits.
    velocity : float
        Velocity limit (rad/s or m/s); inf when absent or 0.
    mimic : tuple or None
        ``(master_name, multiplier, offset)``.

    """

    name: str
    type: str  # noqa: A003 - the URDF attribute name
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float
    mimic: tuple


def rpy_matrix(rpy):
    """Return the rotation matrix (3, 3) of URDF roll-pitch-yaw (rad): Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text, n, default, what):
    if text is None:
        return np.array(default, dtype=float)
    values = [float(v) for v in text.split()]
    if len(values) != n:
        raise ValueError(f'{what}: expected {n} numbers, got {text!r}')
    return np.array(values, dtype=float)


def parse_urdf(source):
    """
    Parse a URDF's kinematics.

    Parameters
    ----------
    source : str or Path or bytes
        Path of a URDF file, or its XML text (str starting with ``<`` or bytes).

    Returns
    -------
    name : str
        Robot name.
    links : list of str
        Link names in document order.
    joints : list of UrdfJoint
        Joints in document order.

    Raises
    ------
    ValueError
        If the XML is not a URDF, a joint type is unsupported (floating, planar), or a joint
        refers to an unknown link or mimic master.
    FileNotFoundError
        If ``source`` is a path that does not exist.

    """
    if isinstance(source, bytes) or (isinstance(source, str) and source.lstrip()[:1] == '<'):
        text = source if isinstance(source, bytes) else source.encode('utf-8')
        where = 'URDF text'
    else:
        path = Path(source).expanduser()
        if not path.is_file():
            raise FileNotFoundError(2, 'No such URDF file', str(path))
        text = path.read_bytes()
        where = str(path)
    try:
        root = etree.fromstring(text, parser=etree.XMLParser(remove_comments=True))
    except etree.XMLSyntaxError as exc:
        raise ValueError(f'{where}: not valid XML: {exc}') from None
    if root.tag != 'robot':
        raise ValueError(f'{where}: root element is <{root.tag}>, not <robot>')
    links = [el.get('name') for el in root.findall('link')]
    link_set = set(links)
    joints = []
    for el in root.findall('joint'):
        name = el.get('name')
        jtype = el.get('type')
        if jtype not in SUPPORTED_TYPES:
            raise ValueError(f'{where}: joint {name!r} has unsupported type {jtype!r} '
                             f'(supported: {", ".join(SUPPORTED_TYPES)})')
        parent = el.find('parent').get('link')
        child = el.find('child').get('link')
        for link in (parent, child):
            if link not in link_set:
                raise ValueError(f'{where}: joint {name!r} refers to unknown link {link!r}')
        origin = np.eye(4)
        o = el.find('origin')
        if o is not None:
            origin[:3, :3] = rpy_matrix(_floats(o.get('rpy'), 3, (0, 0, 0), f'{name} rpy'))
            origin[:3, 3] = _floats(o.get('xyz'), 3, (0, 0, 0), f'{name} xyz')
        a = el.find('axis')
        axis = _floats(None if a is None else a.get('xyz'), 3, (1, 0, 0), f'{name} axis')
        if jtype in MOVABLE_TYPES:
            norm = np.linalg.norm(axis)
            if not norm > 0:
                raise ValueError(f'{where}: joint {name!r} has a zero axis')
            axis = axis / norm
        lower, upper, velocity = -math.inf, math.inf, math.inf
        lim = el.find('limit')
        if lim is not None and jtype != 'continuous':
            lower = float(lim.get('lower', '0'))
            upper = float(lim.get('upper', '0'))
        if lim is not None and float(lim.get('velocity', '0') or 0) > 0:
            velocity = float(lim.get('velocity'))
        mimic = None
        m = el.find('mimic')
        if m is not None and jtype in MOVABLE_TYPES:
            mimic = (m.get('joint'), float(m.get('multiplier', '1')),
                     float(m.get('offset', '0')))
        joints.append(UrdfJoint(name, jtype, parent, child, origin, axis, lower, upper,
                                velocity, mimic))
    names = {j.name for j in joints}
    for j in joints:
        if j.mimic is not None and j.mimic[0] not in names:
            raise ValueError(f'{where}: joint {j.name!r} mimics unknown joint {j.mimic[0]!r}')
    return root.get('name', ''), links, joints


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class RobotModel:
    """
    Kinematic tree of one robot hand (see the module docstring).

    Parameters
    ----------
    source : str or Path or bytes
        URDF path or text (see :func:`parse_urdf`).

    Attributes
    ----------
    name : str
        Robot name from the URDF.
    root : str
        Root link (the one link that is no joint's child).
    links : tuple of str
        Link names, in document order.
    joint_names : tuple of str
        Independent (commandable) joints, in document order; the order of every ``q``.
    mimic_joints : dict
        ``{mimic_joint: (independent_master, multiplier, offset)}`` (resolved).
    lower, upper : ndarray, shape (n,)
        Position limits of the independent joints (rad or m).
    velocity : ndarray, shape (n,)
        Velocity limits (rad/s or m/s; inf where absent).

    """

    def __init__(self, source):
        self.name, links, joints = parse_urdf(source)
        self.source = str(source) if not isinstance(source, bytes) and not str(
            source).lstrip().startswith('<') else '<text>'
        self.links = tuple(links)
        self._joints = {j.name: j for j in joints}
        by_child = {}
        for j in joints:
            if j.child in by_child:
                raise ValueError(f'{self.source}: link {j.child!r} has two parent joints '
                                 f'({by_child[j.child].name!r}, {j.name!r})')
            by_child[j.child] = j
        roots = [link for link in links if link not in by_child]
        if len(roots) != 1:
            raise ValueError(f'{self.source}: expected one root link, found {roots}')
        self.root = roots[0]
        self._by_child = by_child
        # Independent joints and the resolved mimic map.
        self.joint_names = tuple(j.name for j in joints
                                 if j.type in MOVABLE_TYPES and j.mimic is None)
        index = {n: i for i, n in enumerate(self.joint_names)}
        self.mimic_joints = {}
        for j in joints:
            if j.mimic is None:
                continue
            mult, off, master, seen = 1.0, 0.0, j, set()
            while master.mimic is not None:
                if master.name in seen:
                    raise ValueError(f'{self.source}: mimic cycle through {master.name!r}')
                seen.add(master.name)
                m_name, m_mult, m_off = master.mimic
                mult, off = mult * m_mult, mult * m_off + off
                master = self._joints[m_name]
                if master.type not in MOVABLE_TYPES:
                    raise ValueError(f'{self.source}: joint {j.name!r} mimics the '
                                     f'{master.type} joint {master.name!r}')
            self.mimic_joints[j.name] = (master.name, mult, off)
        n = len(self.joint_names)
        self.lower = np.array([self._joints[x].lower for x in self.joint_names])
        self.upper = np.array([self._joints[x].upper for x in self.joint_names])
        self.velocity = np.array([self._joints[x].velocity for x in self.joint_names])
        # Tree order: links by depth (breadth first), each with its parent joint.
        children = {}
        for j in joints:
            children.setdefault(j.parent, []).append(j)
        order, depth = [self.root], {self.root: 0}
        frontier = [self.root]
        while frontier:
            nxt = []
            for link in frontier:
                for j in children.get(link, ()):
                    depth[j.child] = depth[link] + 1
                    order.append(j.child)
                    nxt.append(j.child)
            frontier = nxt
        missing = set(links) - set(order)
        if missing:
            raise ValueError(f'{self.source}: links not connected to {self.root!r}: '
                             f'{sorted(missing)}')
        self._order = tuple(order)
        self._link_index = {link: i for i, link in enumerate(order)}
        nl = len(order)
        # Per link (except the root at 0): its parent joint's data.
        self._parent = np.zeros(nl, dtype=np.int64)
        self._R_o = np.tile(np.eye(3), (nl, 1, 1))
        self._t_o = np.zeros((nl, 3))
        self._axis = np.zeros((nl, 3))
        self._K = np.zeros((nl, 3, 3))
        self._K2 = np.zeros((nl, 3, 3))
        self._revolute = np.zeros(nl, dtype=bool)
        self._prismatic = np.zeros(nl, dtype=bool)
        # Joint value of each link's parent joint: B @ q + c.
        self._B = np.zeros((nl, n))
        self._c = np.zeros(nl)
        self._joint_of_link = [None] * nl
        for i, link in enumerate(order[1:], start=1):
            j = by_child[link]
            self._joint_of_link[i] = j.name
            self._parent[i] = self._link_index[j.parent]
            self._R_o[i] = j.origin[:3, :3]
            self._t_o[i] = j.origin[:3, 3]
            if j.type in MOVABLE_TYPES:
                self._axis[i] = j.axis
                if j.type == 'prismatic':
                    self._prismatic[i] = True
                else:
                    self._revolute[i] = True
                    self._K[i] = _skew(j.axis)
                    self._K2[i] = self._K[i] @ self._K[i]
                if j.name in index:
                    self._B[i, index[j.name]] = 1.0
                else:
                    master, mult, off = self.mimic_joints[j.name]
                    self._B[i, index[master]] = mult
                    self._c[i] = off
        self._levels = []
        max_depth = max(depth.values())
        depth_arr = np.array([depth[link] for link in order])
        for d in range(1, max_depth + 1):
            idx = np.nonzero(depth_arr == d)[0]
            self._levels.append((idx, self._parent[idx]))
        # ancestor[i, k]: link k's parent joint moves link i (k is i or an ancestor of i).
        anc = np.zeros((nl, nl), dtype=bool)
        for i in range(1, nl):
            k = i
            while k != 0:
                anc[i, k] = True
                k = self._parent[k]
        self._ancestor = anc
        self._movable = self._revolute | self._prismatic
        # Homogeneous joint-motion terms: Tj = I + sin(t) K + (1 - cos(t)) K^2 + t P.
        self._I4 = np.eye(4)
        self._T_o = np.tile(np.eye(4), (nl, 1, 1))
        self._T_o[:, :3, :3] = self._R_o
        self._T_o[:, :3, 3] = self._t_o
        self._K4 = np.zeros((nl, 4, 4))
        self._K24 = np.zeros((nl, 4, 4))
        self._P4 = np.zeros((nl, 4, 4))
        self._K4[:, :3, :3] = self._K
        self._K24[:, :3, :3] = self._K2
        self._P4[self._prismatic, :3, 3] = self._axis[self._prismatic]
        # The compiled kernel's per-link data (fk_kernel): joint kind, driving independent
        # joint (one per link: B has at most one entry per row) and its multiplier.
        self._kind = np.where(self._revolute, fk_kernel.REVOLUTE,
                              np.where(self._prismatic, fk_kernel.PRISMATIC,
                                       fk_kernel.FIXED)).astype(np.int64)
        self._col = np.full(nl, -1, dtype=np.int64)
        self._mult = np.zeros(nl)
        for i in range(nl):
            nz = np.nonzero(self._B[i])[0]
            if len(nz):
                self._col[i], self._mult[i] = nz[0], self._B[i, nz[0]]

    # ------------------------------------------------------------------ queries

    @property
    def n(self):
        """Return the number of independent joints."""
        return len(self.joint_names)

    def joint(self, name):
        """Return the :class:`UrdfJoint` called ``name`` (KeyError if absent)."""
        return self._joints[name]

    @property
    def all_joint_names(self):
        """Return every joint's name (fixed and mimic included), in document order."""
        return tuple(self._joints)

    def has_link(self, name):
        """Return True if the URDF has a link called ``name``."""
        return name in self._link_index

    def link_index(self, names):
        """Return the internal indices (ndarray of int) of the links ``names``."""
        missing = [x for x in names if x not in self._link_index]
        if missing:
            raise ValueError(f'{self.source}: no links {missing}')
        return np.array([self._link_index[x] for x in names], dtype=np.int64)

    def joints_moving(self, link):
        """Return the independent joints (names) that move ``link``, in ``joint_names`` order."""
        i = self.link_index([link])[0]
        cols = np.any(self._B[self._ancestor[i]] != 0.0, axis=0)
        return tuple(n for n, c in zip(self.joint_names, cols) if c)

    def clip(self, q):
        """Return ``q`` clipped to the position limits."""
        return np.minimum(np.maximum(q, self.lower), self.upper)

    def all_joint_values(self, q):
        """Return ``{joint_name: value}`` of every movable joint (mimic ones from masters)."""
        q = np.asarray(q, dtype=float)
        out = dict(zip(self.joint_names, q.tolist()))
        for name, (master, mult, off) in self.mimic_joints.items():
            out[name] = mult * out[master] + off
        return out

    # ------------------------------------------------------------------ kinematics

    def forward(self, q):
        """
        Forward kinematics of every link.

        Parameters
        ----------
        q : array_like, shape (n,)
            Independent joint values (rad / m), ``joint_names`` order.

        Returns
        -------
        R : ndarray, shape (L, 3, 3)
            Link rotations in the root frame (internal link order, see :meth:`link_index`).
        p : ndarray, shape (L, 3)
            Link origins (m) in the root frame.

        """
        T = self.transforms(q)
        return T[:, :3, :3], T[:, :3, 3]

    def transforms(self, q):
        """Return every link's root_T_link, ndarray (L, 4, 4), internal link order (m)."""
        theta = self._B @ np.asarray(q, dtype=float) + self._c
        Tj = (self._I4 + np.sin(theta)[:, None, None] * self._K4
              + (1.0 - np.cos(theta))[:, None, None] * self._K24
              + theta[:, None, None] * self._P4)
        Tl = np.matmul(self._T_o, Tj)
        T = np.empty_like(Tl)
        T[0] = self._I4
        for idx, par in self._levels:
            T[idx] = np.matmul(T[par], Tl[idx])
        return T

    def link_transforms(self, q, names=None):
        """Return ``{link: (4, 4) root_T_link}`` for ``names`` (default every link)."""
        R, p = self.forward(q)
        names = self._order if names is None else names
        out = {}
        for name in names:
            i = self._link_index[name]
            T = np.eye(4)
            T[:3, :3] = R[i]
            T[:3, 3] = p[i]
            out[name] = T
        return out

    def point_set(self, links, base=None, kernel='auto'):
        """
        Return a :class:`PointSet`: fast positions and Jacobians of the origins of ``links``.

        Parameters
        ----------
        links : sequence of str
            Link names (ValueError naming the missing ones).
        base : str or None
            Express positions in this link's frame; None = the root frame. Joints between
            the root and the base (a wrist) do not change the results
            (``PointSet.base_joints``).
        kernel : {'auto', 'numba', 'numpy'}
            See :class:`PointSet`.

        """
        return PointSet(self, links, base, kernel)

    def positions_and_jacobians(self, q, links, base=None):
        """Return ``(pos (m, 3), jac (m, 3, n))`` of ``links`` (see :class:`PointSet`)."""
        return self.point_set(links, base).evaluate(q)


class PointSet:
    """
    Origins of some links of a :class:`RobotModel` and their analytic Jacobians.

    Parameters
    ----------
    model : RobotModel
    links : sequence of str
    base : str or None
        Frame of the results, None = root. Joints above it (``base_joints``) move the base
        and the links together and have zero Jacobian columns.
    kernel : {'auto', 'numba', 'numpy'}
        How :meth:`evaluate` computes: ``'numba'`` the compiled kernel (:mod:`fk_kernel`),
        ``'numpy'`` the reference (:meth:`evaluate_reference`), ``'auto'`` (default) the
        kernel where ``compiled.kernel_available()``, else numpy. Same results (1e-9).

    Attributes
    ----------
    kernel : str
        The implementation in use: ``'numba'`` or ``'numpy'``.

    Raises
    ------
    ValueError
        If ``kernel`` is not one of ``compiled.KERNELS``.
    RuntimeError
        If ``kernel`` is ``'numba'`` and the compiled kernel cannot be used.

    """

    def __init__(self, model, links, base=None, kernel='auto'):
        self.kernel = choose_kernel(kernel)
        self.model = model
        self.links = tuple(links)
        self._idx = model.link_index(self.links)
        self._Rb = np.eye(3)
        self._pb = np.zeros(3)
        self._base = None
        above_base = np.zeros(len(model._movable), dtype=bool)
        if base is not None:
            b = model.link_index([base])[0]
            above_base = model._ancestor[b] & model._movable
            #: Joints between the root and the base link (a wrist): they move the base and
            #: the links together, so the results do not depend on them.
            self.base_joints = tuple(model._joint_of_link[k] for k in np.nonzero(above_base)[0])
            if self.base_joints:
                self._base = b
            R, p = model.forward(np.zeros(model.n))
            self._Rb, self._pb = R[b], p[b]      # the base at the zero pose
        else:
            self.base_joints = ()
        # (target, joint link) pairs where the joint is movable, moves the target, and is not
        # above the base.
        pairs = [(t, k) for t, i in enumerate(self._idx)
                 for k in np.nonzero(model._ancestor[i] & model._movable & ~above_base)[0]]
        self._pt = np.array([t for t, _ in pairs], dtype=np.int64)
        self._pj = np.array([k for _, k in pairs], dtype=np.int64)
        self._prism = model._prismatic[self._pj]
        self._axis = model._axis[self._pj]
        m = len(self._idx)
        # jac (m, 3 n) = S (m, P) @ G (P, 3 n), G[p] = col_p (3,) outer B[joint_p] (n,).
        self._S = np.zeros((m, len(pairs)))
        self._S[self._pt, np.arange(len(pairs))] = 1.0
        self._Bp = model._B[self._pj]
        self._kernel_args = (
            model._kind, model._col, model._mult, model._c, model._parent,
            np.ascontiguousarray(model._R_o), np.ascontiguousarray(model._t_o),
            np.ascontiguousarray(model._axis), self._idx, self._pt, self._pj,
            -1 if self._base is None else int(self._base),
            np.ascontiguousarray(self._Rb, dtype=float),
            np.ascontiguousarray(self._pb, dtype=float))

    def evaluate(self, q):
        """
        Positions and Jacobians at ``q`` (the compiled kernel or the reference, ``kernel``).

        Parameters
        ----------
        q : array_like, shape (n,)
            Independent joint values (rad / m).

        Returns
        -------
        pos : ndarray, shape (m, 3)
            Link origins (m), in the base frame.
        jac : ndarray, shape (m, 3, n)
            d pos / d q (m/rad or m/m), in the base frame.

        """
        if self.kernel == 'numba':
            return fk_kernel.points_and_jacobians(
                np.ascontiguousarray(q, dtype=float), *self._kernel_args)
        return self.evaluate_reference(q)

    def evaluate_reference(self, q):
        """
        Positions and Jacobians at ``q``: the readable numpy reference of :meth:`evaluate`.

        Parameters
        ----------
        q : array_like, shape (n,)
            Independent joint values (rad / m).

        Returns
        -------
        pos : ndarray, shape (m, 3)
            Link origins (m), in the base frame.
        jac : ndarray, shape (m, 3, n)
            d pos / d q (m/rad or m/m), in the base frame.

        """
        R, p = self.model.forward(q)
        pts = p[self._idx]
        Rb, pb = (self._Rb, self._pb) if self._base is None else (R[self._base], p[self._base])
        a = np.matmul(R[self._pj], self._axis[:, :, None])[:, :, 0]     # world joint axes
        lever = pts[self._pt] - p[self._pj]
        col = np.empty_like(a)
        col[:, 0] = a[:, 1] * lever[:, 2] - a[:, 2] * lever[:, 1]
        col[:, 1] = a[:, 2] * lever[:, 0] - a[:, 0] * lever[:, 2]
        col[:, 2] = a[:, 0] * lever[:, 1] - a[:, 1] * lever[:, 0]
        if self._prism.any():
            col[self._prism] = a[self._prism]
        col = col @ Rb                                           # into the base frame
        G = (col[:, :, None] * self._Bp[:, None, :]).reshape(len(col), -1)
        jac = (self._S @ G).reshape(len(pts), 3, -1)
        return (pts - pb) @ Rb, jac


__all__ = ['parse_urdf', 'PointSet', 'RobotModel', 'rpy_matrix', 'UrdfJoint']
