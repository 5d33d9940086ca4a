#!/usr/bin/env bash
# Set up (or refresh) the project's virtual environment in .venv.
# torch is installed first at a pinned CPU build (a plain `torch` requirement would pull a CUDA
# build of several GB on a machine without one); the package itself declares torch>=2.2,<3.
# The optional libraries the tests run (TorchRL, BenchMARL, SB3, RLlib, TensorBoard: docs/libraries.md) are
# installed too; `pip install -e .` alone needs none of them.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -c "import torch" 2>/dev/null || .venv/bin/python -m pip install --quiet "torch==${TORCH_VERSION:-2.13.0}"
.venv/bin/python -m pip install --quiet -e ".[dev,ray,docs,torchrl,benchmarl,sb3,rllib,tensorboard]"
# BenchMARL without its torchvision requirement (the benchmarl extra holds its other ones):
# torchvision pins one exact torch and would swap the CPU build above for a CUDA one (several
# GB); nothing BenchMARL runs here imports it.
.venv/bin/python -m pip install --quiet --no-deps "benchmarl>=1.5,<1.6"
echo "marl_aris environment ready in .venv"
