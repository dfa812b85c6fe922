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
Marker label resolution: the one rule of the live node and of every file reader.

A source label (a MarkerArray marker's ``ns`` or ``text``, a C3D point label, the ``<label>``
of a CSV column ``<label>_x``) resolves to one of the 25 canonical ``LANDMARKS`` like this,
first hit wins:

1. surrounding white space is ignored (an empty label resolves to nothing);
2. the label map ``{their_label: canonical}`` on the whole label;
3. the label itself, if it is canonical;
4. the label without its prefix: with a configured ``label_prefix`` (e.g. ``'RHand:'``), that
   prefix, if the label starts with it (a label with another prefix, ``'LHand:BH0'``,
   resolves to nothing: the prefix chooses one subject of several); with no configured
   prefix, a ``Subject:``-style prefix, the text up to the last ``':'``;
5. the label map on that stripped name;
6. the stripped name itself, if it is canonical;
7. otherwise the label is unknown (ignored).

So ``RHand:PIP2`` is ``PIP2`` with ``label_prefix='RHand:'`` and with no prefix; a label
map entry may name either the whole label (``'HandOrigin=BH0'``) or the name after the
prefix (``'IndexTip=Tip2'`` for ``RHand:IndexTip``), and an entry for a canonical label
re-labels it (``'Tip2=Tip3'``, ``'Tip3=Tip2'`` undo two swapped markers).

Two markers that resolve to the same canonical label are ambiguous and treated as missing:
in one frame for the live node and rosbag2 (``LabelResolver`` per marker), in the whole file
for C3D and CSV (``match_labels``). A bag recorded from the live topic therefore resolves
offline exactly as the node resolved it, given the same ``label_map`` and ``label_prefix``.

A file whose labels leave some canonical markers unresolved (``LabelMatch.absent``) is still
read: those markers are NaN and ``check_absent`` names them by digit, one warning line per
digit. Only a missing palm cluster (``PALM_CLUSTER``: BH0, BHx, BHy, which define the hand
base {BH}) is fatal.

This module is ROS-free (used by ``hand_kinematics.ros`` and ``hand_kinematics.io`` alike).
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Dict, Iterable, List, Optional, Sequence, Tuple, Union

from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, LANDMARKS

#: The BH cluster: without all three no frame has a hand base and no digit can be processed.
PALM_CLUSTER = ('BH0', 'BHx', 'BHy')

#: The landmarks of each digit, ``DIGITS`` order: its chain markers (what processing needs),
#: and for the thumb also the BT cluster's BTx and BTy (used by identification only).
DIGIT_LANDMARKS = {
    d: tuple(sorted([m for m in DIGIT_CHAINS[d].markers if m]
                    + (['BTx', 'BTy'] if d == 'thumb' else []), key=LANDMARKS.index))
    for d in DIGITS}

#: Largest number of labels a ``LabelResolver`` remembers (a source inventing labels must not
#: grow its cache without bound; labels beyond it are resolved every time).
CACHE_SIZE = 10000

#: Most file labels quoted in a message (a full-body C3D file has hundreds).
MAX_QUOTED_LABELS = 60

_LANDMARK_INDEX = {name: i for i, name in enumerate(LANDMARKS)}
_CHAIN_MARKERS = frozenset(m for d in DIGITS for m in DIGIT_CHAINS[d].markers if m)

assert sorted(PALM_CLUSTER + sum(DIGIT_LANDMARKS.values(), ())) == sorted(LANDMARKS)

LabelMapEntries = Union[Mapping, Sequence[str], None]


def parse_label_map(entries: LabelMapEntries) -> Dict[str, str]:
    """
    Parse ``'their_label=canonical'`` entries into a dict.

    Parameters
    ----------
    entries : sequence of str or mapping
        A mapping is taken as ``{their_label: canonical}`` directly (its keys as strings);
        None or empty: no map.

    Returns
    -------
    dict
        ``{their_label: canonical}``.

    Raises
    ------
    ValueError
        If an entry has no ``=``, an empty side, a canonical label that is not one of the 25
        ``LANDMARKS``, or repeats a label.

    """
    if isinstance(entries, Mapping):
        items = [(str(theirs), canonical) for theirs, canonical in entries.items()]
    else:
        items = []
        for entry in entries or ():
            if not isinstance(entry, str) or '=' not in entry:
                raise ValueError(f'label_map entry {entry!r} must read "their_label=canonical"')
            theirs, _, canonical = entry.partition('=')
            items.append((theirs.strip(), canonical.strip()))
    out = {}
    for theirs, canonical in items:
        if not theirs or not canonical:
            raise ValueError(f'label_map entry {theirs!r}={canonical!r} has an empty side')
        if canonical not in _LANDMARK_INDEX:
            raise ValueError(f'label_map entry {theirs}={canonical}: {canonical!r} is not a '
                             f'canonical label; expected one of {list(LANDMARKS)}')
        if theirs in out:
            raise ValueError(f'label_map: label {theirs!r} is mapped twice')
        out[theirs] = canonical
    return out


def strip_label_prefix(label: str, label_prefix: str = '') -> Optional[str]:
    """
    Return ``label`` without its prefix (step 4 of the module's rule), or None if it has none.

    Parameters
    ----------
    label : str
        A source label, white space already stripped.
    label_prefix : str
        The configured prefix; empty: a ``Subject:``-style prefix (up to the last ``':'``).

    """
    if label_prefix:
        return label[len(label_prefix):].strip() if label.startswith(label_prefix) else None
    head, sep, tail = label.rpartition(':')
    return tail.strip() if sep else None


def resolve_label(label: str, label_map: Optional[Mapping] = None,
                  label_prefix: str = '') -> Optional[str]:
    """
    Return the canonical label of a source label by the module's rule, or None if unknown.

    Parameters
    ----------
    label : str
        A source label.
    label_map : mapping, optional
        ``{their_label: canonical}``, already checked (``parse_label_map``).
    label_prefix : str
        The configured prefix (``''``: strip a ``Subject:``-style prefix).

    """
    name = str(label).strip()
    if not name:
        return None
    label_map = label_map or {}
    canonical = label_map.get(name)
    if canonical is not None:
        return canonical
    if name in _LANDMARK_INDEX:
        return name
    short = strip_label_prefix(name, label_prefix or '')
    if not short or short == name:
        return None
    canonical = label_map.get(short)
    if canonical is not None:
        return canonical
    return short if short in _LANDMARK_INDEX else None


class LabelResolver:
    """
    Map a source label to its canonical landmark index (cached: labels repeat every frame).

    The rule is the module's. Callable: ``resolver(label)`` returns the ``LANDMARKS`` index
    of ``label`` or -1 if it is unknown.

    Parameters
    ----------
    label_map : sequence of str or mapping
        ``'their_label=canonical'`` entries (see :func:`parse_label_map`).
    label_prefix : str
        The subject prefix (e.g. ``'RHand:'``); empty: a ``Subject:``-style prefix is
        stripped from any label that has one.

    Raises
    ------
    ValueError
        If ``label_map`` does not parse (``parse_label_map``).

    """

    def __init__(self, label_map: LabelMapEntries = (), label_prefix: str = '') -> None:
        self.label_map = parse_label_map(label_map)
        self.label_prefix = label_prefix or ''
        self._cache: Dict[str, int] = {}

    def __call__(self, label: str) -> int:
        """Return the ``LANDMARKS`` index of ``label``, or -1 if it is unknown."""
        try:
            return self._cache[label]
        except KeyError:
            pass
        canonical = resolve_label(label, self.label_map, self.label_prefix)
        index = -1 if canonical is None else _LANDMARK_INDEX[canonical]
        if len(self._cache) < CACHE_SIZE:
            self._cache[label] = index
        return index


@dataclass(frozen=True)
class LabelMatch:
    """
    A file's labels matched to the 25 canonical labels (``match_labels``).

    Attributes
    ----------
    labels : tuple of str
        The file's labels, in its order.
    index : tuple of int, length 25
        For each label of ``LANDMARKS``, the position in ``labels`` of the one label that
        resolves to it; -1 where none does or several do.
    unknown : tuple of str
        File labels that resolve to no canonical label (ignored).
    duplicates : dict
        ``{canonical: (file labels, ...)}`` for canonical labels that more than one file
        label resolves to (ambiguous: treated as missing).
    missing : tuple of str
        Canonical labels that no file label resolves to, ``LANDMARKS`` order.

    """

    labels: Tuple[str, ...]
    index: Tuple[int, ...]
    unknown: Tuple[str, ...]
    duplicates: Dict[str, Tuple[str, ...]]
    missing: Tuple[str, ...]

    @property
    def absent(self) -> Tuple[str, ...]:
        """Canonical labels without a unique file label (missing or duplicated), in order."""
        return tuple(name for name, i in zip(LANDMARKS, self.index) if i < 0)

    def check(self, source: str) -> List[str]:
        """
        Refuse a missing palm cluster; return one warning line per digit with absent markers.

        See :func:`check_absent`.
        """
        return check_absent(self.absent, source, self.labels, self.duplicates, self.unknown)


def match_labels(labels: Iterable[str], label_map: LabelMapEntries = None,
                 label_prefix: str = '') -> LabelMatch:
    """
    Match a file's labels to the 25 canonical labels by the module's rule.

    Parameters
    ----------
    labels : iterable of str
        The file's labels (C3D point labels, CSV column labels, the labels of a bag).
    label_map : mapping or sequence of str, optional
        ``{their_label: canonical}`` or ``'their_label=canonical'`` entries.
    label_prefix : str
        The subject prefix (``''``: a ``Subject:``-style prefix is stripped).

    Returns
    -------
    LabelMatch

    Raises
    ------
    ValueError
        If ``label_map`` does not parse (``parse_label_map``).

    """
    label_map = parse_label_map(label_map)
    labels = tuple(str(label) for label in labels)
    hits: Dict[str, List[int]] = {}
    unknown = []
    for i, label in enumerate(labels):
        canonical = resolve_label(label, label_map, label_prefix)
        if canonical is None:
            unknown.append(label)
        else:
            hits.setdefault(canonical, []).append(i)
    index = tuple(hits[n][0] if len(hits.get(n, ())) == 1 else -1 for n in LANDMARKS)
    duplicates = {n: tuple(labels[i] for i in hits[n]) for n in LANDMARKS
                  if len(hits.get(n, ())) > 1}
    missing = tuple(n for n in LANDMARKS if n not in hits)
    return LabelMatch(labels, index, tuple(unknown), duplicates, missing)


def absent_by_digit(absent: Iterable[str]) -> Dict[str, Tuple[str, ...]]:
    """
    Group canonical labels by ``'palm'`` (the BH cluster) and digit.

    Returns
    -------
    dict
        ``{'palm' or digit: (labels, ...)}`` in ``LANDMARKS`` order, only groups with labels.

    """
    absent = set(absent)
    groups = {'palm': PALM_CLUSTER}
    groups.update(DIGIT_LANDMARKS)
    out = {}
    for group, names in groups.items():
        hit = tuple(n for n in names if n in absent)
        if hit:
            out[group] = hit
    return out


def _quote(labels: Sequence[str]) -> str:
    labels = list(labels)
    if len(labels) <= MAX_QUOTED_LABELS:
        return repr(labels)
    more = len(labels) - MAX_QUOTED_LABELS
    return f'{labels[:MAX_QUOTED_LABELS]!r} and {more} more'


def check_absent(absent: Iterable[str], source: str, labels: Sequence[str] = (),
                 duplicates: Optional[Mapping] = None,
                 unknown: Sequence[str] = ()) -> List[str]:
    """
    Refuse a missing palm cluster; describe the other absent markers, one line per digit.

    Parameters
    ----------
    absent : iterable of str
        Canonical labels the file has no (unique) marker for.
    source : str
        What was read (a path, a topic), for the messages.
    labels : sequence of str
        The file's labels, quoted in the error.
    duplicates : mapping, optional
        ``{canonical: (file labels, ...)}`` of ambiguous labels, quoted where relevant.
    unknown : sequence of str
        File labels that resolved to nothing: quoted (as candidates for the label map) when
        markers are absent.

    Returns
    -------
    list of str
        Warning lines (empty when nothing is absent): for each digit with absent markers,
        which, and that the digit is NaN (invalid) in every frame (or, for the thumb's BTx
        and BTy alone, that processing does not use them); then the unknown labels.

    Raises
    ------
    ValueError
        If a label of ``PALM_CLUSTER`` is absent (the message names the absent ones, any
        ambiguous source labels, and the file's labels).

    """
    groups = absent_by_digit(absent)
    duplicates = dict(duplicates or {})
    hint = 'give a label map {their_label: canonical} (--label-map) or a label prefix ' \
        '(--label-prefix) for other names'
    if 'palm' in groups:
        palm = list(groups['palm'])
        ambiguous = {n: list(duplicates[n]) for n in palm if n in duplicates}
        why = (f'; ambiguous: {ambiguous} resolve to the same label (a label prefix '
               'chooses one subject)' if ambiguous else '')
        raise ValueError(f'{source}: no point for the palm cluster {palm} (BH0, BHx and BHy '
                         'define the hand base {BH}: without them no digit can be processed)'
                         f'{why}; the file has {_quote(labels)} ({hint})')
    lines = []
    for digit, names in groups.items():
        ambiguous = {n: list(duplicates[n]) for n in names if n in duplicates}
        what = f'no point for {list(names)}'
        if ambiguous:
            what += f' (ambiguous: {ambiguous})'
        if set(names) & _CHAIN_MARKERS:
            effect = ('that digit is invalid (NaN) in every frame; the other digits are '
                      'processed')
        else:
            effect = 'those markers are NaN (processing does not use them; identification does)'
        lines.append(f'{source}: {digit}: {what}: {effect}')
    if lines and unknown:
        lines.append(f'{source}: labels that resolve to no canonical label (ignored; map them '
                     f'if they are hand markers): {_quote(unknown)}')
    return lines


__all__ = ['CACHE_SIZE', 'DIGIT_LANDMARKS', 'LabelMatch', 'LabelResolver', 'PALM_CLUSTER',
           'absent_by_digit', 'check_absent', 'match_labels', 'parse_label_map',
           'resolve_label', 'strip_label_prefix']
