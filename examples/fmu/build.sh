#!/usr/bin/env sh
# Builds the test FMUs of examples/fmu from their C source into FMI 2.0 co-simulation FMUs:
#   examples/fmu/build.sh [OUT_DIR]        (default target/fmu)   → OUT_DIR/sip.fmu, ankle_hip.fmu
# Each is a zip of modelDescription.xml and binaries/linux64/<id>.so. Needs a C compiler (cc)
# and python3 (its zipfile module zips).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-$here/../../target/fmu}
mkdir -p "$out"
out=$(cd "$out" && pwd)
for model in sip ankle_hip; do
  stage="$out/$model.stage"
  rm -rf "$stage" && mkdir -p "$stage/binaries/linux64"
  cc -O2 -std=c11 -Wall -Wextra -Werror -fPIC -shared -I "$here/include" -I "$here" \
     -o "$stage/binaries/linux64/$model.so" "$here/$model/$model.c" -lm
  cp "$here/$model/modelDescription.xml" "$stage/"
  rm -f "$out/$model.fmu"
  (cd "$stage" && python3 -m zipfile -c "$out/$model.fmu" modelDescription.xml binaries)
  rm -rf "$stage"
  echo "$out/$model.fmu"
done
