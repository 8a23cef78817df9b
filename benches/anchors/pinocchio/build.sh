#!/usr/bin/env bash
# Builds the Pinocchio C++ anchor against the pip package `pin` (plus cmeel-eigen,
# cmeel-urdfdom-headers) of the virtual environment VENV. Copied from the recipe in
# shared/bench/pinocchio/build.sh; benches/dynamics.rs runs it once and caches the binary.
# Usage: build.sh VENV OUT
set -euo pipefail
P=$(echo "$1"/lib/python3*/site-packages/cmeel.prefix)
g++ -O3 -march=native -DNDEBUG -std=c++17 \
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
  -I"$P/include" -I"$P/include/eigen3" -I"$P/include/urdfdom_headers" -I"$P/include/urdfdom" \
  "$(dirname "$0")/pinbench.cpp" -o "$2" -L"$P/lib" -lboost_serialization -Wl,-rpath,"$P/lib"
