#!/usr/bin/env bash
# Build the documentation with warnings as errors:
#   bash docs/build.sh            -> docs/build/html/index.html
# Needs the docs extra: pip install -e ".[docs]". The build runs the paper's
# reproductions and one design (docs/out/, ignored by git) for the gallery.
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
python -m sphinx -W --keep-going -b html -q docs docs/build/html
echo "docs: docs/build/html/index.html"
