#!/usr/bin/env bash
# Build the documentation with warnings as errors:
#   bash docs/build.sh            -> docs/build/html/index.html
# Needs the docs extra: pip install -e ".[docs]". The build runs the paper's
# reproductions and one design (docs/out/, ignored by git) for the gallery.
#
# The interpreter is the venv's, whether or not the venv is activated:
# $PYTHON if set, else the active venv ($VIRTUAL_ENV), else .venv or
# .ci-venv in the repository, else the python3 that has Sphinx. A bare
# `python` is never assumed.
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
if [ -n "${PYTHON:-}" ]; then
    py="$PYTHON"
elif [ -n "${VIRTUAL_ENV:-}" ] && [ -x "$VIRTUAL_ENV/bin/python" ]; then
    py="$VIRTUAL_ENV/bin/python"
elif [ -x .venv/bin/python ]; then
    py=.venv/bin/python
elif [ -x .ci-venv/bin/python ]; then
    py=.ci-venv/bin/python
else
    py="$(command -v python3 || true)"
fi
if [ -z "$py" ] || ! "$py" -c "import sphinx, robustpi" 2>/dev/null; then
    echo "docs/build.sh: no interpreter with Sphinx and robustpi (tried ${py:-none});" \
         "set PYTHON=/path/to/venv/bin/python or pip install -e '.[docs]'" >&2
    exit 2
fi
"$py" -m sphinx -W --keep-going -b html -q docs docs/build/html
echo "docs: docs/build/html/index.html"
