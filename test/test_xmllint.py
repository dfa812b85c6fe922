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
XML checks: ament_xmllint (the xmllint tool) and an lxml schema check that always runs.

package.xml names its schema by URL (REP 149, format 3). Both checks resolve it offline:
ament_xmllint through the XML catalog in scripts/xmlcatalog (XML_CATALOG_FILES, set in
conftest.py), the lxml check by loading the same local schema files directly.
"""

import os
import shutil

from conftest import repo_files, REPO_ROOT
import pytest

XML_SUFFIXES = ('.xml', '.urdf', '.xacro', '.sdf')
SCHEMA_DIR = REPO_ROOT / 'scripts' / 'xmlcatalog'
PACKAGE_SCHEMA_URL = 'http://download.ros.org/schema/package_format3.xsd'


def xml_files():
    """Return every XML file of the repository (package.xml first)."""
    files = repo_files(XML_SUFFIXES)
    return sorted(files, key=lambda p: (p.name != 'package.xml', str(p)))


@pytest.mark.linter
@pytest.mark.xmllint
@pytest.mark.skipif(not shutil.which('xmllint') and os.environ.get('HK_REQUIRE_XMLLINT') != '1',
                    reason='xmllint is not installed (Debian: apt-get install libxml2-utils)')
def test_xmllint(monkeypatch):
    # CI sets HK_REQUIRE_XMLLINT=1 (and installs it), so there this cannot pass silently.
    assert shutil.which('xmllint'), 'xmllint is not installed (apt-get install libxml2-utils)'
    from ament_xmllint.main import main

    monkeypatch.chdir(REPO_ROOT)
    files = [str(p.relative_to(REPO_ROOT)) for p in xml_files()]
    assert 'package.xml' in files
    rc = main(argv=files)
    assert rc == 0, 'Found errors'


@pytest.mark.linter
@pytest.mark.xmllint
def test_xml_well_formed_and_package_xml_schema():
    etree = pytest.importorskip('lxml.etree')

    schema = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / 'package_format3.xsd')))
    errors = []
    package_files = 0
    for path in xml_files():
        rel = path.relative_to(REPO_ROOT)
        try:
            doc = etree.parse(str(path), etree.XMLParser(no_network=True, resolve_entities=False))
        except etree.XMLSyntaxError as e:
            errors.append('%s: not well-formed: %s' % (rel, e))
            continue
        if path.name == 'package.xml':
            package_files += 1
            hrefs = [pi.get('href') for pi in doc.xpath('/processing-instruction("xml-model")')]
            if PACKAGE_SCHEMA_URL not in hrefs:
                errors.append('%s: does not name the schema %s' % (rel, PACKAGE_SCHEMA_URL))
            if not schema.validate(doc):
                errors.extend('%s:%d: %s' % (rel, e.line, e.message) for e in schema.error_log)
    assert package_files >= 1, 'package.xml not found: the file discovery is broken'
    assert not errors, '\n'.join(errors)
