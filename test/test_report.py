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
``hand_kinematics_tool report``: the HTML pages, parsed with the standard library.

Every figure must be embedded (no file or network reference), every section present, and
the numbers on the page plausible against the simulator's ground truth (the truth CSV), not
against the estimator's own model. A bad input is a one-line error and leaves existing pages
as they were.
"""

import base64
from html.parser import HTMLParser
from pathlib import Path

from hand_kinematics.io.results_csv import read_truth_csv
from hand_kinematics.model.names import JOINTS
from hand_kinematics.pipeline import RECONSTRUCTED
from hand_kinematics.protocol import coverage, REQUIREMENTS
from hand_kinematics.report import SECTIONS
from hand_kinematics.tools.cli import _COMMANDS, main
import numpy as np
import pytest
from tool_helpers import run_tool
import yaml

HL = '0.1838'
MOTION_CALIBRATION = Path(__file__).resolve().parent / 'data' / 'kernel_motion_calibration.yaml'
PNG_URI = 'data:image/png;base64,'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


class Page(HTMLParser):
    """Everything the tests look at in one page: tags, attributes, tables and text."""

    def __init__(self, text):
        super().__init__(convert_charrefs=True)
        self.tags = []           # (tag, attrs dict)
        self.tables = {}         # id -> list of row attribute dicts
        self.text = []
        self._table = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == 'table':
            self._table = attrs.get('id')
            self.tables[self._table] = []
        elif tag == 'tr' and self._table is not None:
            self.tables[self._table].append(attrs)

    def handle_endtag(self, tag):
        if tag == 'table':
            self._table = None

    def handle_data(self, data):
        self.text.append(data)

    def rows(self, table_id):
        """Return the attribute dicts of the table's data-carrying rows."""
        return [r for r in self.tables[table_id] if r]

    def section_ids(self):
        return [a.get('id') for t, a in self.tags if t == 'section']

    def images(self):
        return [a for t, a in self.tags if t == 'img']

    @property
    def all_text(self):
        return ' '.join(self.text)


def read_page(path):
    return Page(Path(path).read_text(encoding='utf-8'))


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """Simulate S1, a D2 grasp and the MCP task (noise-free, seeded), identify, report."""
    d = tmp_path_factory.mktemp('report')
    sims = [('S1', 's1', ['--duration', '0.5']),
            ('D2', 'd2', ['--duration', '4', '--truth', str(d / 'd2_truth.csv')]),
            ('MCP', 'mcp', ['--truth', str(d / 'mcp_truth.csv')])]
    for task, name, extra in sims:
        assert main(['simulate', '--task', task, '--rate', '50', '--seed', '4',
                     '--output', str(d / f'{name}.csv')] + extra) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length', HL,
                 '--output', str(d / 'cal.yaml')]) == 0
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 'd2.csv'),
                 '--refine-steps', '0', '--output', str(d / 'result.csv')]) == 0
    assert main(['report', '--calibration', str(d / 'cal.yaml'), '--dynamic', str(d / 'mcp.csv'),
                 '--trial', str(d / 'd2.csv'), '--result', str(d / 'result.csv'),
                 '--refine-steps', '0', '--output', str(d / 'out')]) == 0
    return d


def pages(work):
    return sorted((work / 'out').glob('*.html'))


def test_report_is_a_registered_command(capsys):
    assert 'report' in _COMMANDS
    status, out, _ = run_tool(capsys, 'report', '--help')
    assert status == 0 and '--calibration' in out and '--trial' in out


def test_one_page_per_input(work):
    assert [p.name for p in pages(work)] == ['calibration-cal.html', 'result-result.html',
                                             'trial-d2.html']


def test_every_figure_is_embedded_and_nothing_is_fetched(work):
    for path in pages(work):
        page = read_page(path)
        images = page.images()
        assert images, f'{path.name}: no figure'
        for img in images:
            src = img.get('src', '')
            assert src.startswith(PNG_URI), f'{path.name}: figure not embedded: {src[:60]}'
            assert base64.b64decode(src[len(PNG_URI):])[:8] == PNG_MAGIC
            assert img.get('alt')
        for tag, attrs in page.tags:
            assert tag not in ('script', 'link', 'iframe', 'object', 'embed'), (path.name, tag)
            for key in ('src', 'href', 'data', 'srcset', 'poster', 'action'):
                value = attrs.get(key)
                if value is None or (key == 'src' and value.startswith(PNG_URI)):
                    continue
                assert value.startswith('#'), f'{path.name}: <{tag} {key}="{value}">'
        text = path.read_text(encoding='utf-8')
        assert 'url(' not in text and '@import' not in text and 'http://' not in text
        assert 'https://' not in text


def test_every_section_is_present(work):
    for path in pages(work):
        assert read_page(path).section_ids() == [s for s, _ in SECTIONS], path.name
    # A trial page has all five figures; the calibration page also the parameter figure.
    assert len(read_page(work / 'out' / 'trial-d2.html').images()) == 4
    assert len(read_page(work / 'out' / 'calibration-cal.html').images()) == 5


def test_marker_error_is_sub_millimetre_on_a_noise_free_trial(work):
    # docs/method.md, "Accuracy against the simulator": noise-free, matching bones and known
    # offsets, ||X - X-hat|| below 0.5 mm for every marker (closed form).
    rows = read_page(work / 'out' / 'trial-d2.html').rows('marker-error-table')
    assert [r['data-landmark'] for r in rows] == list(RECONSTRUCTED)
    largest = np.array([float(r['data-max-mm']) for r in rows])
    assert np.isfinite(largest).all()
    assert largest.max() < 0.5, dict(zip(RECONSTRUCTED, largest))


def test_joint_angle_ranges_match_the_simulator_truth(work):
    truth = read_truth_csv(work / 'd2_truth.csv')['q']
    rows = read_page(work / 'out' / 'trial-d2.html').rows('joint-angle-table')
    assert [r['data-joint'] for r in rows] == list(JOINTS)
    lo = np.array([float(r['data-min-deg']) for r in rows])
    hi = np.array([float(r['data-max-deg']) for r in rows])
    np.testing.assert_allclose(lo, np.degrees(truth.min(axis=0)), atol=0.5)
    np.testing.assert_allclose(hi, np.degrees(truth.max(axis=0)), atol=0.5)
    assert (hi - lo).max() > 30.0  # the grasp moved


def test_q_Q_regression_is_linear_on_the_grasp(work):
    # The paper (Figures 9-10): q is highly linear in Q for the flexion joints, R^2 >= 0.94.
    rows = {r['data-joint']: r for r in read_page(work / 'out' / 'trial-d2.html').rows('qq-table')}
    flex = [j for j in JOINTS if j.endswith(('_mcp_flex', '_pip_flex', '_dip_flex'))
            and not j.startswith('thumb')]
    for j in flex:
        assert float(rows[j]['data-r2']) > 0.94, j
        assert 0.8 < float(rows[j]['data-slope']) < 1.3, j


def test_protocol_coverage_matches_the_truth(work):
    # The calibration page judges its dynamic trial (the MCP task); which checks it meets must
    # be those the simulator's true angles meet.
    truth = read_truth_csv(work / 'mcp_truth.csv')['q']
    expected = coverage(truth)
    rows = read_page(work / 'out' / 'calibration-cal.html').rows('coverage-table')
    assert len(rows) == len(REQUIREMENTS)
    met = {(r['data-task'], r['data-digit']) for r in rows if r['data-met'] == 'yes'}
    assert met == {(r.task, r.digit) for r in expected.met}
    assert {('MCP', d) for d in ('index', 'middle', 'ring', 'little')} <= met
    assert not any(task == 'CURL' for task, _ in met)


def test_table_calibration_says_it_has_no_uncertainty(work):
    page = read_page(work / 'out' / 'calibration-cal.html')
    assert 'no uncertainty' in page.all_text
    params = {r['data-parameter']: float(r['data-value-mm'])
              for r in page.rows('parameter-table')}
    assert params['thumb_cmc.h'] == pytest.approx(12.0)   # the packaged default offset
    assert len(params) == 17 + 15                         # bones and skin offsets


def test_motion_calibration_lists_parameters_with_sd(tmp_path, capsys):
    status, _, err = run_tool(capsys, 'report', '--calibration', MOTION_CALIBRATION,
                              '--output', tmp_path)
    assert status == 0, err
    page = read_page(tmp_path / 'calibration-kernel_motion_calibration.html')
    stored = yaml.safe_load(MOTION_CALIBRATION.read_text())['identification']
    rows = {r['data-parameter']: r for r in page.rows('parameter-table')}
    assert set(rows) == set(stored['parameters'])
    for name, entry in stored['parameters'].items():
        assert float(rows[name]['data-value-mm']) == pytest.approx(entry['value'] * 1e3,
                                                                   abs=1e-4)
        assert float(rows[name]['data-sd-mm']) == pytest.approx(entry['sd'] * 1e3, abs=1e-4)
    for name in stored['undetermined']:
        assert name in page.all_text
    # Without trials the trial sections say what to give.
    assert page.all_text.count('No dynamic trial given') == 4
    assert len(page.images()) == 1


def test_result_csv_page_has_no_qq_plot_but_the_same_errors(work):
    result = read_page(work / 'out' / 'result-result.html')
    trial = read_page(work / 'out' / 'trial-d2.html')
    assert 'qq-table' not in result.tables and 'surface angles Q' in result.all_text
    a = [float(r['data-rms-mm']) for r in result.rows('marker-error-table')]
    b = [float(r['data-rms-mm']) for r in trial.rows('marker-error-table')]
    np.testing.assert_allclose(a, b, atol=1e-4)


def _existing_pages(folder):
    folder.mkdir()
    old = {name: f'old {name}' for name in ('calibration-cal.html', 'trial-d2.html')}
    for name, text in old.items():
        (folder / name).write_text(text)
    return old


def _unchanged(folder, old):
    return {p.name: p.read_text() for p in folder.iterdir()} == old


def test_corrupt_calibration_is_one_line_and_overwrites_nothing(work, tmp_path, capsys):
    out = tmp_path / 'out'
    old = _existing_pages(out)
    bad = tmp_path / 'cal.yaml'
    bad.write_text((work / 'cal.yaml').read_text()[:400] + '\n  ]: [oops\n')
    status, _, err = run_tool(capsys, 'report', '--calibration', bad, '--trial',
                              work / 'd2.csv', '--output', out)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and 'report: error:' in err
    assert _unchanged(out, old)


@pytest.mark.parametrize('problem', ['missing trial', 'corrupt result', 'same page name'])
def test_bad_trial_input_overwrites_nothing(work, tmp_path, capsys, problem):
    out = tmp_path / 'out'
    old = _existing_pages(out)
    argv = ['report', '--calibration', work / 'cal.yaml', '--output', out]
    if problem == 'missing trial':
        argv += ['--trial', work / 'd2.csv', tmp_path / 'absent.csv']
    elif problem == 'corrupt result':
        bad = tmp_path / 'broken.csv'
        bad.write_text('time,index_mcp_flex\n0.0,abc\n')
        argv += ['--trial', work / 'd2.csv', '--result', bad]
    else:
        copy = tmp_path / 'other' / 'd2.csv'
        copy.parent.mkdir()
        copy.write_text((work / 'd2.csv').read_text())
        argv += ['--trial', work / 'd2.csv', copy]
    status, _, err = run_tool(capsys, *argv)
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1 and 'report: error:' in err
    assert _unchanged(out, old)


def test_markers_that_do_not_fit_the_hand_are_refused(work, tmp_path, capsys):
    # Labels swapped between the index and little fingers: every frame implausible, refused
    # as `process` refuses it, and no page is written.
    swap = tmp_path / 'swap.yaml'
    swap.write_text('Tip2: MCP5\nMCP5: Tip2\n')
    status, _, err = run_tool(capsys, 'report', '--calibration', work / 'cal.yaml', '--trial',
                              work / 'd2.csv', '--label-map', swap, '--output', tmp_path / 'out')
    assert status == 2 and 'do not fit this hand' in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'out').exists()


def test_a_digit_missing_throughout_is_reported_not_fatal(work, tmp_path, capsys):
    # Tip5 absent from the file: the little finger is invalid in every frame (a warning), the
    # other digits are reported as before.
    lines = (work / 'd2.csv').read_text().splitlines()
    header = lines[0].split(',')
    keep = [i for i, c in enumerate(header) if not c.startswith('Tip5')]
    trial = tmp_path / 'no_tip5.csv'
    trial.write_text('\n'.join(','.join(line.split(',')[i] for i in keep) for line in lines)
                     + '\n')
    status, _, err = run_tool(capsys, 'report', '--calibration', work / 'cal.yaml', '--trial',
                              trial, '--refine-steps', '0', '--output', tmp_path / 'out')
    assert status == 0, err
    page = read_page(tmp_path / 'out' / 'trial-no_tip5.html')
    errors = {r['data-landmark']: float(r['data-max-mm'])
              for r in page.rows('marker-error-table')}
    assert all(np.isnan(errors[m]) for m in ('MCP5', 'PIP5', 'DIP5', 'Tip5'))
    assert max(v for k, v in errors.items() if not k.endswith('5')) < 0.5
    assert len(page.images()) == 4
