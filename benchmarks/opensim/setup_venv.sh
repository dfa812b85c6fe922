#!/usr/bin/env bash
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
#
# Creates the OpenSim benchmark's own venv, .venv-opensim at the repository root (git-ignored;
# the package and its main .venv never depend on opensim):
#   1. opensim 4.6 from PyPI (a cp311 manylinux wheel, about 72 MB; --no-deps);
#   2. numpy, scipy, PyYAML and numba/llvmlite at the exact pins of requirements/venv.txt
#      (the main lock), so both venvs run the same numeric stack;
#   3. this repository on the venv's path (a .pth file naming the repository root), so
#      `import hand_kinematics` uses the working tree as it is, without an install step.
#
# Idempotent: a stamp holds a hash of this script, the pins it read and the Python used;
# when it matches and the imports work, it exits at once.
#
# Usage: bash benchmarks/opensim/setup_venv.sh [--force]
# Environment: PYTHON (interpreter, default python3; must be 3.11: the opensim wheel is cp311),
#              HK_OPENSIM_VENV (venv location, default <repo>/.venv-opensim).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${HK_OPENSIM_VENV:-$ROOT/.venv-opensim}"
PYTHON="${PYTHON:-python3}"
LOCK="$ROOT/requirements/venv.txt"
STAMP="$VENV/.setup-stamp"
OPENSIM_PIN='opensim==4.6'
# Packages taken from the main lock at its pinned versions (names as they are spelled there).
FROM_LOCK=(numpy scipy PyYAML numba llvmlite)
IMPORT_CHECK='import opensim, numpy, scipy, yaml, hand_kinematics.pipeline'

FORCE=0
for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        -h|--help) sed -n '17,31p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup_venv.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
    esac
done

die() { echo "setup_venv.sh: $*" >&2; exit 1; }

version="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" \
    || die "cannot run $PYTHON"
[ "$version" = "3.11" ] || die "$PYTHON is Python $version; the opensim 4.6 wheel is cp311"
[ -f "$LOCK" ] || die "missing $LOCK"

pins=()
for name in "${FROM_LOCK[@]}"; do
    line="$(grep -E -i "^${name}==" "$LOCK" | head -n 1 || true)"
    [ -n "$line" ] || die "$name has no exact pin in requirements/venv.txt"
    pins+=("$line")
done

stamp_value="$( { cat "${BASH_SOURCE[0]}"; printf '%s\n' "$OPENSIM_PIN" "${pins[@]}";
                  "$PYTHON" -c 'import sys; print(sys.version)'; } | sha256sum | cut -d' ' -f1)"

if [ "$FORCE" = 0 ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$stamp_value" ] \
        && "$VENV/bin/python" -c "$IMPORT_CHECK" 2>/dev/null; then
    echo "setup_venv.sh: $VENV is up to date"
    exit 0
fi

echo "setup_venv.sh: building $VENV ($OPENSIM_PIN, ${pins[*]})"
rm -rf "$VENV"
"$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    "$OPENSIM_PIN" "${pins[@]}"
site="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$ROOT" > "$site/hand_kinematics_repo.pth"
"$VENV/bin/python" -c "$IMPORT_CHECK" || die 'the import check failed'
"$VENV/bin/python" -c 'import opensim; print("setup_venv.sh: opensim", opensim.__version__)'
echo "$stamp_value" > "$STAMP"
echo "setup_venv.sh: done; run $VENV/bin/python benchmarks/bench_opensim.py [--quick]"
