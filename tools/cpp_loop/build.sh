#!/usr/bin/env bash
# Build the C++ prototype against the Pinocchio of the project's venv (pip's cmeel packages;
# Eigen's headers come from `pip install cmeel-eigen`). Writes libnsmc_loop.so here.
# No -march=native: Eigen objects must have the alignment the Pinocchio wheel was built with.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-../../.venv/bin/python}
PREFIX=$("$PY" -c "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).parent.parent / 'cmeel.prefix')")
g++ -O3 -DNDEBUG -std=c++17 -shared -fPIC loop.cpp -o libnsmc_loop.so \
  -I"$PREFIX/include" -I"$PREFIX/include/eigen3" \
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
  -L"$PREFIX/lib" -Wl,-rpath,"$PREFIX/lib" -lpinocchio_default -lboost_serialization
echo "built $(pwd)/libnsmc_loop.so"
