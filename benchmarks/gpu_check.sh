#!/usr/bin/env bash
# The GPU checks of this project in one short run (for a machine with a CUDA device):
# the CUDA-only tests (every test parametrised over the `device` fixture runs its "cuda" case,
# plus the tests marked "needs a CUDA device"), then the GPU rows of the batched-warping benchmark.
# Results go to $OUT (default ./gpu_check) as text files.
#   bash benchmarks/gpu_check.sh            (~3-5 minutes; setup with `bash .ci/setup` first)
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out="${OUT:-gpu_check}"
mkdir -p "$out"
nvidia-smi > "$out/nvidia-smi.txt" 2>&1 || echo "no nvidia-smi" > "$out/nvidia-smi.txt"
python -c 'import torch; assert torch.cuda.is_available(), "no CUDA device"; print(torch.cuda.get_device_name(0))' \
    | tee "$out/device.txt" || exit 1
python -m pytest -q -p no:cacheprovider tests -k "cuda or CUDA" -rs 2>&1 | tail -40 | tee "$out/cuda_tests.txt"
tests_rc=${PIPESTATUS[0]}
python benchmarks/bench_batch_warp.py --device cuda --clock wall --repeat 10 --batch 16 2>&1 | tee "$out/bench_batch_warp_cuda.txt"
python benchmarks/bench_batch_warp.py --device cpu --clock wall --repeat 10 --batch 16 --threads 4 2>&1 \
    | tee "$out/bench_batch_warp_cpu.txt"
exit "$tests_rc"
