#!/usr/bin/env bash
# One short GPU check of marl_aris (< 5 minutes): the CUDA simulator against the CPU on identical
# random draws (rates within float tolerance), the trainer's tensors staying on the GPU, and
# env-steps/s of the batched simulator and of training on the GPU and, as the baseline, on the
# CPU of the same machine. Details: benchmarks/gpu_check.py. Exit status 0 when every check
# passes, 1 when one fails, 2 when there is no usable CUDA device or a package is missing.
#
# Usage, from anywhere:  benchmarks/gpu_check.sh [--json FILE] [--quick]
#
# It runs from the source tree (PYTHONPATH), so it needs no install: a Python with a CUDA build
# of torch ($PYTHON, else .venv/bin/python when its torch sees a GPU, else python3), numpy,
# pyyaml, tqdm, gymnasium and pettingzoo. Where the last ones are missing (a GPU image without
# network) it installs them from wheels in .whl/, made beforehand on a machine with network:
#   echo /.whl/ >> .git/info/exclude
#   python3 -m pip download --no-deps --only-binary=:all: -d .whl \
#       gymnasium==1.4.0 pettingzoo==1.27.0 farama-notifications==0.0.6
set -euo pipefail
cd "$(dirname "$0")/.."

has_cuda() { "$1" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)" 2>/dev/null; }
if [ -n "${PYTHON:-}" ]; then
    PY=$PYTHON
elif [ -x .venv/bin/python ] && has_cuda .venv/bin/python; then
    PY=.venv/bin/python
else
    PY=python3
fi

if ! "$PY" -c "import torch" 2>/dev/null; then
    echo "gpu_check.sh: $PY has no torch (set PYTHON to a Python with a CUDA build of torch)" >&2
    exit 2
fi
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
"$PY" -c "import torch; print('python', __import__('sys').version.split()[0], '| torch', torch.__version__, '| CUDA', torch.version.cuda, '| GPU visible:', torch.cuda.is_available())"
if ! has_cuda "$PY"; then
    echo "gpu_check.sh: torch in $PY sees no CUDA device" >&2
    exit 2
fi

if ! "$PY" -c "import numpy, yaml, tqdm, gymnasium, pettingzoo" 2>/dev/null; then
    if compgen -G ".whl/*.whl" >/dev/null; then
        "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
            --target /tmp/marl-aris-site .whl/*.whl
        export PYTHONPATH="/tmp/marl-aris-site${PYTHONPATH:+:$PYTHONPATH}"
    fi
    if ! "$PY" -c "import numpy, yaml, tqdm, gymnasium, pettingzoo"; then
        echo "gpu_check.sh: packages missing (see the wheel recipe at the top of this script)" >&2
        exit 2
    fi
fi

export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
exec timeout 300 "$PY" benchmarks/gpu_check.py "$@"
