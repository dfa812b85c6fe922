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
Self-contained HTML reports of a calibration or a processed trial (``report`` command).

A page has five sections (``SECTIONS``):

- the identification summary: method, model, provenance and every identified parameter with
  its posterior standard deviation (``Calibration.identification``; a table-based
  calibration has none, and the page says so);
- the joint angles q over time;
- the marker error ``||X - X-hat||`` per landmark (the paper's Figure 7);
- the regression of the skeletal angles q on the surface angles Q (Figures 9-10);
- the coverage of the calibration protocol (``hand_kinematics.protocol``).

Figures are PNG pictures drawn with matplotlib (no pyplot, no global backend) and embedded as
``data:`` URIs; the page has inline CSS, no script and no reference to any other file or
network resource. This module only builds text: ``hand_kinematics/tools/cmd_report.py``
reads the inputs and writes the pages. Units: SI in, millimetres and degrees on the page.
"""

import base64
import dataclasses
import datetime
import html
import io
import math
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

from hand_kinematics import __version__
from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS, landmark_index
from hand_kinematics.pipeline import DIGIT_INDEX, RECONSTRUCTED
from hand_kinematics.protocol import coverage, MIN_FRAMES, REQUIREMENTS
import numpy as np

#: Section ids of every page, in order, with their headings.
SECTIONS = (
    ('identification', 'Identification'),
    ('joint-angles', 'Joint angles over time'),
    ('marker-error', 'Marker error per landmark'),
    ('q-Q', 'Skeletal against surface angles (q-Q regression)'),
    ('coverage', 'Coverage of the calibration protocol'),
)
#: One colour per digit (``DIGITS`` order), on every figure.
DIGIT_COLOURS = ('#d62728', '#1f77b4', '#2ca02c', '#9467bd', '#ff7f0e')
#: Resolution of the embedded pictures (pixels per inch); figures are 10.4 in wide (1000 px).
DPI = 96
#: Width of the figures (in).
FIGURE_WIDTH = 10.4
#: At most this many points per q-Q panel (evenly spaced), to keep the page small.
MAX_SCATTER_POINTS = 1500
#: The flexion joints of the q-Q grid: rows distal to proximal (as the paper's Figures 9-10),
#: one column per digit.
QQ_ROWS = (('dip_flex', 'ip_flex'), ('pip_flex', 'mcp_flex'), ('mcp_flex', 'cmc_flex'))
#: Marker errors at or below this (m) are "sub-millimetre" (a reference line on Figure 7).
SUB_MM = 0.001

_MM = 1000.0
_DEG = 180.0 / math.pi


# ----------------------------------------------------------------------------- inputs

@dataclasses.dataclass(frozen=True)
class TrialData:
    """
    One processed trial, as a page shows it.

    Attributes
    ----------
    name : str
        What the page calls it (usually the file name).
    source : str
        Where it came from (a path), for the provenance line.
    time : ndarray, shape (N,)
        Sample times (s).
    q : ndarray, shape (N, 26)
        Skeletal joint angles (rad), ``JOINTS`` order; NaN where a digit is invalid.
    Q : ndarray, shape (N, 26), or None
        Surface joint angles (rad); None when the input had none (a result CSV).
    errors : ndarray, shape (N, 20)
        ``||X - X-hat||`` (m) of the valid digits, ``pipeline.RECONSTRUCTED`` order.
    fitted : bool or None
        True: a refined estimate (the error is a fitted residual); False: the closed form
        (the error is the paper's independent validation); None: not known (a result CSV).

    """

    name: str
    source: str
    time: np.ndarray
    q: np.ndarray
    Q: Optional[np.ndarray]
    errors: np.ndarray
    fitted: Optional[bool]


def trial_from_result(name: str, source: str, time: np.ndarray, result) -> TrialData:
    """
    Return the ``TrialData`` of a ``HandResult``.

    Parameters
    ----------
    name, source : str
        See ``TrialData``.
    time : ndarray, shape (N,)
        Sample times (s).
    result : HandResult
        From ``HandPipeline.process``; the marker errors of invalid digits are dropped.

    Raises
    ------
    ValueError
        If ``time`` and ``result`` differ in length, or there is no frame.

    """
    time = np.asarray(time, dtype=float).reshape(-1)
    n = result.q.shape[0]
    if len(time) != n:
        raise ValueError(f'{name}: time has {len(time)} samples, the result {n} frames')
    if not n:
        raise ValueError(f'{name}: no frames')
    errors = np.full(result.errors.shape, np.nan)
    for c, digit in enumerate(DIGITS):
        cols = list(DIGIT_INDEX[digit].needed)
        rows = np.asarray(result.digit_valid[:, c], dtype=bool)
        errors[np.ix_(rows, cols)] = result.errors[np.ix_(rows, cols)]
    recon = [landmark_index(m) for m in RECONSTRUCTED]
    return TrialData(name, source, time, np.asarray(result.q, dtype=float),
                     np.asarray(result.Q, dtype=float), errors[:, recon], bool(result.fitted))


def trial_from_result_table(name: str, source: str, table: Dict[str, np.ndarray]) -> TrialData:
    """
    Return the ``TrialData`` of a result CSV (``io.results_csv.read_result_csv``'s dict).

    A result CSV has no surface angles (``Q`` is None) and does not say whether it was
    refined (``fitted`` is None).

    Raises
    ------
    ValueError
        If the table has no rows.

    """
    time = np.asarray(table['time'], dtype=float)
    if not len(time):
        raise ValueError(f'{source}: the result CSV has no rows')
    return TrialData(name, source, time, np.asarray(table['q'], dtype=float), None,
                     np.asarray(table['errors'], dtype=float), None)


def _stack(trials: Sequence[TrialData]):
    """Return q (M, 26), Q (M, 26) or None, errors (M, 20) of all trials together."""
    q = np.concatenate([t.q for t in trials])
    Q = (np.concatenate([t.Q for t in trials]) if all(t.Q is not None for t in trials)
         else None)
    return q, Q, np.concatenate([t.errors for t in trials])


# ------------------------------------------------------------------------ statistics

class ErrorStats(NamedTuple):
    """Marker error of one landmark over the frames (mm)."""

    landmark: str
    mean: float
    rms: float
    largest: float
    n: int


def landmark_errors(errors: np.ndarray) -> Tuple[ErrorStats, ...]:
    """
    Return the error statistics of each ``RECONSTRUCTED`` landmark.

    Parameters
    ----------
    errors : ndarray, shape (N, 20)
        ``||X - X-hat||`` (m); NaN entries are skipped.

    Returns
    -------
    tuple of ErrorStats
        In millimetres; NaN and ``n = 0`` for a landmark with no finite sample.

    """
    out = []
    for k, name in enumerate(RECONSTRUCTED):
        v = errors[:, k]
        v = v[np.isfinite(v)] * _MM
        if len(v):
            out.append(ErrorStats(name, float(v.mean()), float(np.sqrt((v * v).mean())),
                                  float(v.max()), int(len(v))))
        else:
            out.append(ErrorStats(name, math.nan, math.nan, math.nan, 0))
    return tuple(out)


class JointRange(NamedTuple):
    """Range of one joint angle over the frames (deg)."""

    joint: str
    minimum: float
    maximum: float
    valid: float


def joint_ranges(q: np.ndarray) -> Tuple[JointRange, ...]:
    """Return min, max (deg) and the valid fraction of every joint of q (N, 26) (rad)."""
    out = []
    for j, name in enumerate(JOINTS):
        v = q[:, j]
        ok = np.isfinite(v)
        if ok.any():
            out.append(JointRange(name, float(v[ok].min() * _DEG), float(v[ok].max() * _DEG),
                                  float(ok.mean())))
        else:
            out.append(JointRange(name, math.nan, math.nan, 0.0))
    return tuple(out)


class RequirementStatus(NamedTuple):
    """How far a recording goes toward one protocol requirement."""

    task: str
    digit: str
    description: str
    frames: Optional[int]
    spans: Dict[str, float]
    needed_spans: Dict[str, float]
    met: bool

    @property
    def progress(self) -> float:
        """Return the smallest ratio of reached to required (frames, spans): 1 = just met."""
        ratios = [] if self.frames is None else [self.frames / MIN_FRAMES]
        ratios += [self.spans[n] / b for n, b in self.needed_spans.items()]
        return float(min(ratios)) if ratios else 1.0


def protocol_status(q: np.ndarray) -> Tuple[RequirementStatus, ...]:
    """Return the status of every ``protocol.REQUIREMENTS`` entry for q (N, 26) (rad)."""
    cover = coverage(q)
    out = []
    for r in REQUIREMENTS:
        frames = r.frames(q) if (r.moving or r.still) else None
        out.append(RequirementStatus(r.task, r.digit, r.description, frames, r.spans(q),
                                     dict(r.span), r in cover.met))
    return tuple(out)


def qq_fits(q: np.ndarray, Q: np.ndarray) -> Dict[str, dict]:
    """Return ``identification.q_Q_regression`` (slope, intercept rad, r2, n) per joint."""
    from hand_kinematics.identification import q_Q_regression
    return q_Q_regression(q, Q)


# --------------------------------------------------------------------------- figures

def _figure(height: float):
    from matplotlib.figure import Figure
    return Figure(figsize=(FIGURE_WIDTH, height), dpi=DPI, layout='constrained')


def _png(fig) -> str:
    """Return the figure as a ``data:image/png;base64,`` URI."""
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=DPI, metadata={'Software': None})
    return 'data:image/png;base64,' + base64.b64encode(buf.getvalue()).decode('ascii')


def _rc():
    import matplotlib
    return matplotlib.rc_context({'font.size': 11, 'axes.titlesize': 11,
                                  'axes.labelsize': 11, 'legend.fontsize': 9,
                                  'xtick.labelsize': 10, 'ytick.labelsize': 10,
                                  'axes.grid': True, 'grid.alpha': 0.3})


def _short(joint: str, digit: str) -> str:
    return joint[len(digit) + 1:].replace('_', ' ')


def joint_angle_figure(trials: Sequence[TrialData]) -> str:
    """
    Draw q over time, one panel per digit; several trials are drawn one after another.

    Returns
    -------
    str
        The PNG as a ``data:`` URI.

    """
    with _rc():
        fig = _figure(2.1 * len(DIGITS) + 0.6)
        axes = fig.subplots(len(DIGITS), 1, sharex=True)
        offset, starts = 0.0, []
        times = []
        for t in trials:
            tt = t.time - t.time[0] + offset
            times.append(tt)
            starts.append((offset, t.name))
            step = float(np.median(np.diff(t.time))) if len(t.time) > 1 else 0.01
            offset = float(tt[-1]) + max(step, 0.01) + (0.5 if len(trials) > 1 else 0.0)
        for c, digit in enumerate(DIGITS):
            ax = axes[c]
            names = [j for j in JOINTS if j.startswith(digit + '_')]
            for k, name in enumerate(names):
                j = JOINTS.index(name)
                for i, (t, tt) in enumerate(zip(trials, times)):
                    ax.plot(tt, t.q[:, j] * _DEG, lw=1.2, color=f'C{k}',
                            label=_short(name, digit) if i == 0 else None)
            ax.set_ylabel(f'{digit}\nangle (deg)')
            if any(np.isfinite(t.q[:, JOINTS.index(names[0])]).any() for t in trials):
                ax.legend(loc='upper left', bbox_to_anchor=(1.0, 1.0), frameon=False)
            else:
                ax.set_yticks([])
                ax.text(0.5, 0.5, 'no valid frame (markers missing or not fitting the hand)',
                        transform=ax.transAxes, ha='center', va='center', color='0.3')
            if len(trials) > 1:
                for x0, _ in starts[1:]:
                    ax.axvline(x0 - 0.25, color='0.4', lw=0.8, ls='--')
        if len(trials) > 1:
            for x0, name in starts:
                axes[0].annotate(name, (x0, 1.0), xycoords=('data', 'axes fraction'),
                                 xytext=(2, 3), textcoords='offset points', fontsize=9,
                                 va='bottom')
            axes[-1].set_xlabel('time (s; the trials one after another)')
        else:
            axes[-1].set_xlabel('time from the first frame (s)')
        return _png(fig)


def error_unit(largest_mm: float) -> Tuple[str, float, int]:
    """Return (unit, factor from mm, decimals) to show errors whose largest is given (mm)."""
    if np.isfinite(largest_mm) and largest_mm < 1e-4:
        return 'nm', 1e6, 2
    if np.isfinite(largest_mm) and largest_mm < 0.1:
        return '\u00b5m', 1000.0, 2
    return 'mm', 1.0, 2


def marker_error_figure(stats: Sequence[ErrorStats]) -> str:
    """Draw the RMS (bars) and largest (ticks, bracketed numbers) error per landmark."""
    largest = max((s.largest for s in stats if np.isfinite(s.largest)), default=math.nan)
    unit, scale, decimals = error_unit(largest)
    with _rc():
        fig = _figure(4.2)
        ax = fig.subplots()
        x = np.arange(len(stats))
        colours = [DIGIT_COLOURS[_digit_of_landmark(s.landmark)] for s in stats]
        rms = np.array([s.rms for s in stats]) * scale
        mx = np.array([s.largest for s in stats]) * scale
        ax.bar(x, np.nan_to_num(rms), color=colours, width=0.7, label='RMS')
        ax.plot(x, mx, ls='none', marker='_', ms=16, mew=2, color='k', label='largest')
        top = np.nanmax(mx) if np.isfinite(mx).any() else 1.0
        for i, v in enumerate(mx):
            if np.isfinite(v):
                ax.annotate(f'[{v:.{decimals}f}]', (i, v), xytext=(0, 5),
                            textcoords='offset points', ha='center', va='bottom', fontsize=8)
            else:
                ax.annotate('n/a', (i, 0), xytext=(0, 3), textcoords='offset points',
                            ha='center', va='bottom', fontsize=8, color='0.4')
        ylim = max(top * 1.3, 1e-6)
        if scale == 1.0 and SUB_MM * _MM <= ylim:
            ax.axhline(SUB_MM * _MM, color='0.3', ls=':', lw=1, label='1 mm')
        ax.set_ylim(0, ylim)
        ax.set_xticks(x, [s.landmark for s in stats])
        ax.set_xlim(-0.6, len(stats) - 0.4)
        ax.set_ylabel(f'|X - X\u0302| ({unit})')
        ax.grid(axis='x', visible=False)
        ax.legend(loc='upper left', ncol=3, frameon=False)
        return _png(fig)


def _digit_of_landmark(name: str) -> int:
    if name.startswith('BT'):
        return 0
    return int(name[-1]) - 1


def qq_figure(q: np.ndarray, Q: np.ndarray, fits: Dict[str, dict],
              stored: Dict[str, dict]) -> str:
    """
    Draw q against Q for the flexion joints: rows DIP, PIP, MCP (thumb IP, MCP, CMC).

    Each panel shows the frames (points), this data's regression line (solid), the
    calibration's stored regression (dashed, where it has one) and q = Q (dotted).
    """
    rng = np.random.default_rng(0)
    with _rc():
        fig = _figure(8.4)
        axes = fig.subplots(len(QQ_ROWS), len(DIGITS), squeeze=False)
        for c, digit in enumerate(DIGITS):
            joints = _qq_joints(digit)
            for r, name in enumerate(joints):
                ax = axes[r][c]
                j = JOINTS.index(name)
                x, y = Q[:, j] * _DEG, q[:, j] * _DEG
                ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
                if len(ok) > MAX_SCATTER_POINTS:
                    ok = np.sort(rng.choice(ok, MAX_SCATTER_POINTS, replace=False))
                ax.set_title(name.replace('_', ' '), fontsize=10)
                if not len(ok):
                    ax.set_xticks([])
                    ax.set_yticks([])
                    ax.text(0.5, 0.5, 'no valid frame', transform=ax.transAxes, ha='center',
                            va='center', color='0.3')
                    continue
                ax.plot(x[ok], y[ok], ls='none', marker='.', ms=2.5, alpha=0.35,
                        color=DIGIT_COLOURS[c])
                lo = float(min(x[ok].min(), y[ok].min()))
                hi = float(max(x[ok].max(), y[ok].max()))
                pad = max(2.0, 0.05 * (hi - lo))
                span = np.array([lo - pad, hi + pad])
                ax.plot(span, span, color='0.5', ls=':', lw=1)
                fit = fits.get(name)
                if fit is not None:
                    ax.plot(span, fit['slope'] * span + fit['intercept'] * _DEG, color='k',
                            lw=1.3)
                    b = _signed(fit['intercept'] * _DEG, 1)
                    text = f"q = {fit['slope']:.3f} Q {b}\u00b0\nR\u00b2 = {fit['r2']:.3f}"
                else:
                    text = 'did not move\n(no fit)'
                if name in stored:
                    s = stored[name]
                    ax.plot(span, s['slope'] * span + s['intercept'] * _DEG, color='#ff7f0e',
                            lw=1.2, ls='--')
                ax.text(0.04, 0.96, text, transform=ax.transAxes, va='top', fontsize=9,
                        bbox={'facecolor': 'white', 'alpha': 0.8, 'edgecolor': 'none'})
                ax.set_xlim(*span)
                ax.set_ylim(*span)
                if r == len(QQ_ROWS) - 1:
                    ax.set_xlabel('Q, surface (deg)')
                if c == 0:
                    ax.set_ylabel('q, skeletal (deg)')
        return _png(fig)


def _signed(value: float, decimals: int) -> str:
    """Return ``value`` with its sign, never as ``-0.0``."""
    return f'{round(float(value), decimals) + 0.0:+.{decimals}f}'


def _qq_joints(digit: str) -> Tuple[str, ...]:
    """Return the flexion joints of ``digit`` for the q-Q grid, distal to proximal."""
    out = []
    for options in QQ_ROWS:
        for o in options:
            name = f'{digit}_{o}'
            if name in JOINTS and name not in out:
                out.append(name)
                break
    return tuple(out)


def coverage_figure(status: Sequence[RequirementStatus]) -> str:
    """Draw, per requirement, how far the recording got toward it (1 = just met)."""
    with _rc():
        fig = _figure(0.32 * len(status) + 1.1)
        ax = fig.subplots()
        y = np.arange(len(status))[::-1]
        progress = np.array([min(s.progress, 2.0) for s in status])
        colours = ['#2ca02c' if s.met else '#d62728' for s in status]
        # A sliver where nothing was reached, so that every row shows its colour.
        ax.barh(y, np.maximum(progress, 0.015), color=colours, height=0.65)
        ax.axvline(1.0, color='k', lw=1)
        ax.set_yticks(y, [f'{s.task}: {s.digit}' for s in status])
        ax.set_xlim(0, 2.05)
        ax.set_xlabel('reached / required (frames and range; capped at 2; green: met)')
        ax.grid(axis='y', visible=False)
        return _png(fig)


def parameter_figure(cal) -> Optional[str]:
    """
    Draw the bone lengths (identified, with 2 sd bars, and the table x HL) and the ||h||.

    Returns None when the calibration has neither.
    """
    params = cal.identification.get('parameters', {}) or {}
    undetermined = set(cal.identification.get('undetermined', []) or [])
    table = bone_lengths_from_hand_length(cal.hand_length)
    bones, values, sds, priors, colours, hatches = [], [], [], [], [], []
    for c, digit in enumerate(DIGITS):
        dc = cal.digits[digit]
        for b, bone in enumerate(DIGIT_CHAINS[digit].bones):
            entry = params.get(f'{digit}.l_{bone}')
            bones.append(f'{digit} {bone}')
            values.append(float(entry['value'] if entry else dc.bone_lengths[b]) * _MM)
            sds.append(float(entry['sd']) * _MM if entry else 0.0)
            priors.append(table[digit][bone] * _MM)
            colours.append(DIGIT_COLOURS[c])
            hatches.append('//' if f'{digit}.l_{bone}' in undetermined else '')
    cors, h, h_sd, h_col, h_hatch = [], [], [], [], []
    for c, digit in enumerate(DIGITS):
        for cor in DIGIT_CHAINS[digit].cor_names:
            if cor is None:
                continue
            entry = params.get(f'{cor}.h')
            value = entry['value'] if entry else cal.offsets.get(cor)
            if value is None:
                continue
            cors.append(cor.replace('_', ' '))
            h.append(float(value) * _MM)
            h_sd.append(float(entry['sd']) * _MM if entry else 0.0)
            h_col.append(DIGIT_COLOURS[c])
            h_hatch.append('//' if f'{cor}.h' in undetermined else '')
    with _rc():
        fig = _figure(7.2)
        ax1, ax2 = fig.subplots(2, 1)
        x = np.arange(len(bones))
        ax1.bar(x, values, color=colours, width=0.7, hatch=hatches, edgecolor='white',
                yerr=2 * np.array(sds) if any(sds) else None, capsize=3,
                label='identified (bars: 2 sd)' if any(sds) else 'in the calibration')
        ax1.plot(x, priors, ls='none', marker='D', ms=5, color='k',
                 label='anthropometric table x hand length')
        ax1.set_xticks(x, bones, rotation=60, ha='right', fontsize=9)
        ax1.set_ylabel('bone length l (mm)')
        ax1.legend(loc='upper right', frameon=False)
        ax1.grid(axis='x', visible=False)
        x = np.arange(len(cors))
        ax2.bar(x, h, color=h_col, width=0.7, hatch=h_hatch, edgecolor='white',
                yerr=2 * np.array(h_sd) if any(h_sd) else None, capsize=3)
        ax2.set_xticks(x, cors, rotation=60, ha='right', fontsize=9)
        ax2.set_ylabel('skin offset |h| (mm)')
        ax2.grid(axis='x', visible=False)
        return _png(fig)


# ------------------------------------------------------------------------------ HTML

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; color: #1a1a1a;
       max-width: 1040px; margin: 0 auto; padding: 16px 24px 48px; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; border-bottom: 2px solid #ccd; padding-bottom: 3px; margin-top: 1.8em; }
h3 { font-size: 1.05em; margin-bottom: 0.3em; }
.sub { color: #555; margin-top: 0; }
nav { background: #f3f4f8; padding: 6px 12px; border-radius: 4px; }
nav a { margin-right: 14px; color: #234; }
table { border-collapse: collapse; margin: 8px 0 12px; font-size: 0.9em; }
th, td { border: 1px solid #ccd; padding: 3px 8px; text-align: right; }
th { background: #eef0f6; }
td:first-child, th:first-child { text-align: left; }
#coverage-table td:nth-child(3), #coverage-table td:nth-child(5),
#coverage-table th:nth-child(3), #coverage-table th:nth-child(5) { text-align: left; }
tr:nth-child(even) td { background: #fafbfd; }
figure { margin: 10px 0 18px; }
figure img { max-width: 100%; height: auto; border: 1px solid #e2e4ea; }
figcaption { color: #444; font-size: 0.9em; margin-top: 4px; }
.note { background: #fff8e0; border-left: 4px solid #e0b000; padding: 6px 10px; }
.empty { background: #f4f4f4; border-left: 4px solid #999; padding: 6px 10px; }
.ok { color: #1b7a1b; font-weight: bold; }
.bad { color: #b31b1b; font-weight: bold; }
dl.kv { display: grid; grid-template-columns: max-content auto; gap: 2px 16px; }
dl.kv dt { font-weight: bold; } dl.kv dd { margin: 0; }
details summary { cursor: pointer; font-weight: bold; margin: 6px 0; }
footer { margin-top: 3em; color: #777; font-size: 0.85em; }
"""


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _num(value, fmt: str) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return _e(value)
    return '-' if not math.isfinite(v) else format(v, fmt)


def _table(table_id: str, headers: Sequence[str], rows: Sequence[Tuple[dict, Sequence[str]]]
           ) -> str:
    """Return an HTML table; each row is (data attributes, already-escaped cells)."""
    out = [f'<table id="{_e(table_id)}">',
           '<tr>' + ''.join(f'<th>{_e(h)}</th>' for h in headers) + '</tr>']
    for attrs, cells in rows:
        a = ''.join(f' data-{_e(k)}="{_e(v)}"' for k, v in attrs.items())
        out.append(f'<tr{a}>' + ''.join(f'<td>{c}</td>' for c in cells) + '</tr>')
    out.append('</table>')
    return '\n'.join(out)


def _figure_html(uri: str, alt: str, caption: str) -> str:
    return (f'<figure><img alt="{_e(alt)}" src="{uri}">'
            f'<figcaption>{caption}</figcaption></figure>')


def _kv(pairs: Sequence[Tuple[str, str]]) -> str:
    return ('<dl class="kv">' + ''.join(f'<dt>{_e(k)}</dt><dd>{v}</dd>' for k, v in pairs)
            + '</dl>')


def _empty(text: str) -> str:
    return f'<p class="empty">{text}</p>'


def _estimate_text(fitted: Optional[bool]) -> str:
    if fitted is None:
        return ('as written by <code>process</code> (a fitted residual of the refinement '
                'unless it was processed with <code>--refine-steps 0</code>; the CSV does not '
                'say)')
    if fitted:
        return ('refined estimate: the marker error is a <em>fitted residual</em>, not the '
                "paper's independent validation (<code>--refine-steps 0</code> gives that)")
    return ("closed form (the paper's method): the marker error is its independent "
            'validation, q &rarr; model &rarr; X&#770;')


# ------------------------------------------------------------------- the sections

def identification_section(cal, source: str, full: bool = True) -> str:
    """
    Return the identification summary of a calibration (HTML).

    Parameters
    ----------
    cal : Calibration
        The calibration.
    source : str
        Its file, for the provenance line.
    full : bool
        Show the parameter table and figure open (the calibration page), or the table
        folded (trial pages).

    """
    from hand_kinematics.subject import ParameterEstimate
    ident = cal.identification or {}
    method = cal.method
    parts = []
    pairs = [('calibration', f'<code>{_e(source)}</code>'),
             ('method', 'identified from motion (bundle adjustment, docs/method.md)'
              if method == 'motion' else "table-based (the paper's: bones = anthropometric "
              'table &times; hand length, skin offsets as given)'),
             ('side', _e(cal.side)),
             ('hand length', f'{cal.hand_length * _MM:.1f} mm'),
             ('model', _e(f'thumb {cal.thumb_dof} DoF, palm arc {cal.palm_arc}, CoR order '
                          f'{cal.cor_order}, {{BH}} fit {cal.bh_fit}'
                          + (', tilted joint axes' if cal.tilted else ''))),
             ]
    if method == 'motion':
        pairs += [('marker noise (measured)', '-' if ident.get('marker_noise') is None else
                   f"{float(ident['marker_noise']) * _MM:.3f} mm"),
                  ('residual RMS', '-' if ident.get('residual_rms') is None else
                   f"{float(ident['residual_rms']) * _MM:.3f} mm"),
                  ('frames', _e(', '.join(f'{str(k).replace("_", " ")} {v}' for k, v in
                                          (ident.get('frames') or {}).items()))),
                  ('solver', _e(f"{ident.get('iterations', '?')} iterations, "
                                + ('converged' if ident.get('converged') else
                                   'NOT converged')))]
    for key, value in (cal.info or {}).items():
        if isinstance(value, (list, tuple)):
            value = ', '.join(str(v) for v in value)
        pairs.append((str(key).replace('_', ' '), _e(value)))
    parts.append(_kv(pairs))
    params = ident.get('parameters') or {}
    undetermined = list(ident.get('undetermined') or [])
    if method == 'motion' and params:
        n = len(params)
        parts.append(f'<p><b>{n - len(undetermined)} of {n}</b> reported parameters were '
                     'determined by the motion (posterior sd below half the prior sd).</p>')
        if undetermined:
            by_hint = {}
            for name in undetermined:
                e = ParameterEstimate(name, 0.0, 0.0, 0.0, math.nan)
                by_hint.setdefault(e.motion_hint(), []).append(name)
            items = ''.join(f'<li><code>{_e(", ".join(v))}</code>: record {_e(k)}</li>'
                            for k, v in by_hint.items())
            parts.append('<div class="note">Not determined by the motion (they stay near '
                         f'their priors):<ul id="undetermined">{items}</ul></div>')
        rows = []
        for name, entry in params.items():
            value, sd, prior = (float(entry['value']), float(entry['sd']),
                                float(entry['prior_sd']))
            scale = _MM if entry.get('unit', 'm') == 'm' else 1.0
            unit = 'mm' if scale == _MM else _e(entry.get('unit', ''))
            ok = name not in undetermined
            rows.append(({'parameter': name, 'value-mm': f'{value * scale:.4f}',
                          'sd-mm': f'{sd * scale:.4f}'},
                         [f'<code>{_e(name)}</code>', f'{value * scale:.2f}',
                          f'{sd * scale:.3f}', f'{prior * scale:.2f}',
                          _num(sd / prior if prior > 0 else math.nan, '.3f'),
                          unit,
                          '<span class="ok">determined</span>' if ok else
                          '<span class="bad">not determined</span>']))
        table = _table('parameter-table', ['parameter', 'value', 'sd', 'prior sd',
                                           'sd / prior sd', 'unit', 'motion'], rows)
        caption = ('Every parameter the identification reports, with its posterior standard '
                   'deviation at the measured marker noise (the inverse of the reduced normal '
                   'matrix, docs/method.md, "Uncertainty and determinability"). Centres are '
                   'in the right-hand-normalised {BH}; <code>.h</code> is the skin offset '
                   '|h|, <code>.d_</code> an out-of-plane hinge offset.')
        parts.append(_details('Identified parameters with their uncertainties',
                              f'<p>{caption}</p>{table}', full))
    else:
        parts.append('<p class="note">Table-based calibration: its bone lengths are the '
                     'anthropometric table &times; hand length and its skin offsets |h| were '
                     'given, so the calibration stores <b>no uncertainty</b> (the '
                     "paper's identification estimates none). The values below are those "
                     'inputs. Identify from motion (docs/protocol.md) to get every parameter '
                     'with its standard deviation and the parameters the motion did not '
                     'determine.</p>')
        rows = []
        for digit in DIGITS:
            dc = cal.digits[digit]
            for b, bone in enumerate(DIGIT_CHAINS[digit].bones):
                rows.append(({'parameter': f'{digit}.l_{bone}',
                              'value-mm': f'{dc.bone_lengths[b] * _MM:.4f}'},
                             [f'<code>{_e(digit)}.l_{_e(bone)}</code>',
                              f'{dc.bone_lengths[b] * _MM:.2f}', 'mm', 'table &times; HL']))
        for cor, value in cal.offsets.items():
            rows.append(({'parameter': f'{cor}.h', 'value-mm': f'{value * _MM:.4f}'},
                         [f'<code>{_e(cor)}.h</code>', f'{value * _MM:.2f}', 'mm', 'given']))
        parts.append(_details('Model parameters (inputs of the table-based identification)',
                              _table('parameter-table', ['parameter', 'value', 'unit',
                                                         'source'], rows), full))
    cmc = cal.cmc_positions()
    parts.append('<p>Ring and little CMC joints (no marker; identified, real {BH}): '
                 + '; '.join(f'{d} ({", ".join(f"{v * _MM:.1f}" for v in p)}) mm'
                             for d, p in cmc.items()) + '.</p>')
    if full:
        uri = parameter_figure(cal)
        parts.append(_figure_html(
            uri, 'bone lengths and skin offsets',
            'Bone lengths l and skin offsets |h| of the calibration'
            + (', with error bars of two posterior standard deviations (hatched: not '
               'determined by the motion)' if params else '')
            + '; diamonds: the anthropometric table &times; the given hand length.'))
    if cal.regression:
        rows = [({'joint': j}, [f'<code>{_e(j)}</code>', f"{r['slope']:.3f}",
                                _signed(r['intercept'] * _DEG, 2), f"{r['r2']:.4f}",
                                str(int(r['n']))])
                for j, r in cal.regression.items()]
        parts.append(_details('q-Q regression stored in the calibration (from its dynamic '
                              'trials, closed form)',
                              _table('stored-regression', ['joint', 'slope',
                                                           'intercept (deg)', 'R\u00b2',
                                                           'frames'], rows), False))
    return '\n'.join(parts)


def _details(summary: str, body: str, open_: bool) -> str:
    return (f'<details{" open" if open_ else ""}><summary>{_e(summary)}</summary>'
            f'{body}</details>')


def joint_angles_section(trials: Sequence[TrialData], missing: str) -> str:
    """Return the joint-angle section (figure and a range table), or ``missing`` text."""
    if not trials:
        return _empty(missing)
    q, _, _ = _stack(trials)
    n = len(q)
    duration = sum(float(t.time[-1] - t.time[0]) for t in trials)
    parts = [f'<p>{n} frames, {duration:.2f} s'
             + (f' in {len(trials)} trials' if len(trials) > 1 else '')
             + '. Angles are zero in the reference posture S1; flexion is positive.</p>']
    parts.append(_figure_html(joint_angle_figure(trials), 'joint angles over time',
                              'Skeletal joint angles q (deg) of each digit over time. '
                              'Gaps: frames where the digit was invalid (markers missing or '
                              'not fitting the hand).'))
    rows = [({'joint': r.joint, 'min-deg': f'{r.minimum:.3f}', 'max-deg': f'{r.maximum:.3f}'},
             [f'<code>{_e(r.joint)}</code>', _num(r.minimum, '.1f'), _num(r.maximum, '.1f'),
              _num(r.maximum - r.minimum, '.1f'), f'{100 * r.valid:.0f} %'])
            for r in joint_ranges(q)]
    parts.append(_details('Range of every joint',
                          _table('joint-angle-table', ['joint', 'min (deg)', 'max (deg)',
                                                       'range (deg)', 'valid frames'], rows),
                          False))
    return '\n'.join(parts)


def marker_error_section(trials: Sequence[TrialData], missing: str) -> str:
    """Return the per-landmark marker error section (Figure 7), or ``missing`` text."""
    if not trials:
        return _empty(missing)
    _, _, errors = _stack(trials)
    stats = landmark_errors(errors)
    fitted = {t.fitted for t in trials}
    estimate = _estimate_text(fitted.pop() if len(fitted) == 1 else None)
    finite = errors[np.isfinite(errors)] * _MM
    if len(finite):
        unit, scale, _ = error_unit(float(finite.max()))
        overall = (f'All landmarks: RMS {np.sqrt((finite ** 2).mean()) * scale:.3f} {unit}, '
                   f'largest {finite.max() * scale:.3f} {unit} over {len(finite)} samples')
    else:
        overall = 'No valid sample'
    parts = [f'<p>Estimate: {estimate}. {overall}.</p>']
    if not len(finite):
        parts.append(_empty('No digit was valid in any frame: no marker error to show.'))
        return '\n'.join(parts)
    parts.append(_figure_html(
        marker_error_figure(stats), 'marker error per landmark',
        "Distance between the measured markers X and the model's reconstructed markers "
        "X&#770; per landmark, as in the paper's Figure 7: bars the RMS over the "
        'frames, ticks and bracketed numbers the largest. Colours: thumb, index, middle, '
        'ring, little. The BH and BT clusters define the frames and are not reconstructed.'))
    rows = [({'landmark': s.landmark, 'rms-mm': f'{s.rms:.6f}', 'max-mm': f'{s.largest:.6f}'},
             [_e(s.landmark), _num(s.mean * scale, '.3f'), _num(s.rms * scale, '.3f'),
              _num(s.largest * scale, '.3f'), str(s.n)]) for s in stats]
    parts.append(_table('marker-error-table', ['landmark', f'mean ({unit})', f'RMS ({unit})',
                                               f'largest ({unit})', 'samples'], rows))
    return '\n'.join(parts)


def qq_section(cal, trials: Sequence[TrialData], missing: str) -> str:
    """Return the q-Q section (Figures 9-10 and a fit table), or what is missing."""
    stored = cal.regression or {}
    if not trials:
        return _empty(missing)
    q, Q, _ = _stack(trials)
    if Q is None:
        text = ('A result CSV has the skeletal angles q but not the surface angles Q: give '
                'the marker trial with <code>--trial</code> to plot q against Q.')
        if stored:
            text += (" The calibration's own regression is in the identification section "
                     '("q-Q regression stored in the calibration").')
        return _empty(text)
    fits = qq_fits(q, Q)
    parts = ['<p>Q: the surface angles, solved in closed form from the markers (the D-H '
             'chains of Table A1, <code>pipeline.surface_pass</code>); q: the skeletal angles '
             'of the chain of joint centres (Table A2, <code>pipeline.skeletal_pass</code>'
             + (', then refined' if any(t.fitted for t in trials) else '')
             + "). Both are zero in S1. As in the paper's Figures 9-10, q is regressed "
             'linearly on Q per joint (docs/method.md).</p>']
    parts.append(_figure_html(
        qq_figure(q, Q, fits, stored), 'q against Q',
        'Skeletal q against surface Q (deg) of the flexion joints; columns: the digits, rows '
        'distal to proximal (DIP, PIP, MCP; thumb IP, MCP, CMC). Solid: the regression of '
        "these frames; dashed orange: the calibration's stored regression (from its dynamic "
        'trials); dotted: q = Q.'))
    rows = []
    for j in JOINTS:
        f, s = fits.get(j), stored.get(j)
        cells = [f'<code>{_e(j)}</code>']
        for r in (f, s):
            cells += (['-'] * 4 if r is None else
                      [f"{r['slope']:.3f}", _signed(r['intercept'] * _DEG, 2), f"{r['r2']:.4f}",
                       str(int(r['n']))])
        attrs = {'joint': j}
        if f is not None:
            attrs.update({'slope': f"{f['slope']:.6f}", 'r2': f"{f['r2']:.6f}"})
        rows.append((attrs, cells))
    parts.append(_details(
        'Regression of every joint (a joint that moved less than 2 deg has none)',
        _table('qq-table', ['joint', 'slope', 'intercept (deg)', 'R\u00b2', 'frames',
                            'stored slope', 'stored intercept (deg)', 'stored R\u00b2',
                            'stored frames'], rows), False))
    return '\n'.join(parts)


def coverage_section(trials: Sequence[TrialData], missing: str, scope: str) -> str:
    """Return the protocol-coverage section, or ``missing`` text."""
    if not trials:
        return _empty(missing)
    q, _, _ = _stack(trials)
    status = protocol_status(q)
    cover = coverage(q)
    verdict = ('<span class="ok">complete</span>' if cover.complete else
               f'<span class="bad">{len(cover.missing)} of {len(status)} checks missing'
               '</span> (record task(s) ' + _e(', '.join(cover.missing_tasks())) + ')')
    parts = [f'<p>{scope} Coverage: {verdict}. Each check needs {MIN_FRAMES} frames '
             '(docs/protocol.md, "Checks the package makes"), judged on the angles q of this '
             'page.</p>']
    parts.append(_figure_html(coverage_figure(status), 'protocol coverage',
                              'How far the recording went toward each check of the protocol: '
                              'the smaller of (frames in the posture / frames needed) and '
                              '(range reached / range needed); 1 is just met.'))
    rows = []
    for s in status:
        spans = ', '.join(f'{n} {s.spans[n] * _DEG:.0f}/{b * _DEG:.0f}\u00b0'
                          for n, b in s.needed_spans.items())
        rows.append(({'task': s.task, 'digit': s.digit, 'met': 'yes' if s.met else 'no'},
                     [_e(s.task), _e(s.digit), _e(s.description),
                      '-' if s.frames is None else f'{s.frames} / {MIN_FRAMES}',
                      _e(spans) or '-',
                      '<span class="ok">met</span>' if s.met else
                      '<span class="bad">missing</span>']))
    parts.append(_table('coverage-table', ['task', 'digit', 'what the subject does',
                                           'frames', 'range reached / needed', 'status'],
                        rows))
    return '\n'.join(parts)


# --------------------------------------------------------------------------- pages

def _page(title: str, subtitle: str, bodies: Sequence[str]) -> str:
    nav = ''.join(f'<a href="#{i}">{_e(h)}</a>' for i, h in SECTIONS)
    sections = ''.join(f'<section id="{i}"><h2>{_e(h)}</h2>\n{b}\n</section>\n'
                       for (i, h), b in zip(SECTIONS, bodies))
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
    return ('<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f'<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n'
            f'<h1>{_e(title)}</h1>\n<p class="sub">{subtitle}</p>\n<nav>{nav}</nav>\n'
            f'{sections}<footer>hand_kinematics {_e(__version__)} &middot; '
            f'hand_kinematics_tool report &middot; {stamp}</footer>\n</body>\n</html>\n')


def calibration_report(cal, source: str, trials: Sequence[TrialData] = ()) -> str:
    """
    Return the HTML page of a calibration.

    Parameters
    ----------
    cal : Calibration
        The calibration.
    source : str
        Its file (shown).
    trials : sequence of TrialData
        Its dynamic trials (the recording it was identified from), processed with it; they
        give the joint angles, marker errors, q-Q regression and protocol coverage. Without
        them those sections say what to give.

    """
    dyn = (cal.info or {}).get('dynamic_files')
    hint = "No dynamic trial given: pass the calibration's dynamic trials with " \
           '<code>--dynamic</code>'
    if dyn:
        hint += (' (it was identified from ' + _e(', '.join(map(str, dyn)) if
                                                  isinstance(dyn, (list, tuple)) else dyn)
                 + ')')
    hint += '.'
    subtitle = (f'{_e(cal.side)} hand, hand length {cal.hand_length * _MM:.1f} mm, '
                f'{_e(cal.method)} identification'
                + (f'; dynamic trials: {_e(", ".join(t.name for t in trials))}'
                   if trials else ''))
    scope = ("The calibration's dynamic trials together, as the identification judges "
             'them.')
    bodies = [identification_section(cal, source, full=True),
              joint_angles_section(trials, hint),
              marker_error_section(trials, hint),
              qq_section(cal, trials, hint),
              coverage_section(trials, hint, scope)]
    return _page(f'Calibration {_basename(source)}', subtitle, bodies)


def trial_report(cal, calibration_source: str, trial: TrialData) -> str:
    """
    Return the HTML page of one processed trial.

    Parameters
    ----------
    cal : Calibration
        The calibration it was processed with.
    calibration_source : str
        The calibration's file (shown).
    trial : TrialData
        The trial.

    """
    subtitle = (f'<code>{_e(trial.source)}</code> processed with '
                f'<code>{_e(calibration_source)}</code> ({_e(cal.side)} hand, '
                f'{_e(cal.method)} identification)')
    scope = ('This trial alone: a protocol task covers its own checks; the calibration page '
             'judges the whole recording.')
    bodies = [identification_section(cal, calibration_source, full=False),
              joint_angles_section([trial], ''),
              marker_error_section([trial], ''),
              qq_section(cal, [trial], ''),
              coverage_section([trial], '', scope)]
    return _page(f'Trial {trial.name}', subtitle, bodies)


def _basename(path: str) -> str:
    import os
    return os.path.basename(os.path.normpath(str(path))) or str(path)


__all__ = ['SECTIONS', 'TrialData', 'calibration_report', 'joint_ranges', 'landmark_errors',
           'protocol_status', 'trial_from_result', 'trial_from_result_table', 'trial_report']
