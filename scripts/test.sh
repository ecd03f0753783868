#!/usr/bin/env bash
# Run the test suite (sets up .venv first when needed). Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
wisar_env
cd "$WISAR_ROOT"
# numpy without its AVX-512 paths, whose exp/log/atan2 differ in the last bit from the C
# library's that the compiled kernels call (see tests/conftest.py)
export NPY_DISABLE_CPU_FEATURES="${NPY_DISABLE_CPU_FEATURES-X86_V4 AVX512_ICL AVX512_SPR}"
exec python -m pytest "$@"
