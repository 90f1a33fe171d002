#!/usr/bin/env bash
# Build the documentation site into out/docs/html with warnings as errors; the literate demos
# (demos/demo_*.py) run during the build and their output is shown in it.
set -euo pipefail
cd "$(dirname "$0")/.."
rm -rf docs/demos out/docs
MPLBACKEND=Agg .venv/bin/python -m sphinx -W --keep-going -q -b html -d out/docs/doctrees \
    docs out/docs/html
echo "docs: out/docs/html/index.html"
