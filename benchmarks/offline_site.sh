#!/usr/bin/env bash
# Pack what a GPU machine without network access lacks to run the benchmarks (Warp, Pinocchio
# with its cmeel libraries, jsonschema) as one pruned, xz-compressed site folder for another
# CPython, split into parts small enough to carry one per call (headers, static libraries,
# tests, examples and shared libraries that nothing links are left out: 787 MB -> 125 MB).
#
#   benchmarks/offline_site.sh 3.12 /tmp/site312 62000000     # -> /tmp/site312.part_aa, _ab, ...
#
# On the machine: cat the parts in order, check site.sha256, `tar -C /tmp/site -xJf`, then
#   export PYTHONPATH=/tmp/site:/tmp/site/cmeel.prefix/lib/python3.12/site-packages
# (the cmeel libraries' .pth file is not read from PYTHONPATH, hence the second entry). numpy,
# scipy, pandas, pyarrow, scikit-learn, PyYAML and attrs are expected on that machine already.
set -euo pipefail
PY=${1:?python version, e.g. 3.12}; SITE=${2:?target folder}; PART=${3:-62000000}
PIN=$(pip show pin | awk '/^Version/{print $2}')
WARP=$(pip show warp-lang | awk '/^Version/{print $2}')
JS=$(pip show jsonschema | awk '/^Version/{print $2}')
WHEELS=$(mktemp -d)
PLAT=(--platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64)
pip download -q -d "$WHEELS" --only-binary=:all: --python-version "$PY" "${PLAT[@]}" \
  "pin==$PIN" "warp-lang==$WARP" "jsonschema==$JS"
rm -f "$WHEELS"/numpy-*.whl "$WHEELS"/attrs-*.whl "$WHEELS"/typing_extensions-*.whl
rm -rf "$SITE" && pip install -q --no-deps --target "$SITE" --python-version "$PY" \
  --only-binary=:all: "${PLAT[@]}" "$WHEELS"/*.whl
rm -rf "$SITE"/cmeel.prefix/{include,bin} "$SITE"/warp/{tests,examples} "$WHEELS"
find "$SITE" -name "*.a" -delete
lib="$SITE/cmeel.prefix/lib"
rm -rf "$lib"/cmake "$lib"/pkgconfig
names() {  # the sonames that the site's shared libraries link ($1 NEEDED) or carry (SONAME)
  find "$SITE" -name "*.so*" -type f -exec readelf -d {} + 2>/dev/null |
    awk -v tag="$1" '$0 ~ tag {gsub(/[][]/, "", $5); print $5}' | sort -u
}
keep=$(names "NEEDED|SONAME")
for f in "$lib"/*.so*; do  # unversioned and duplicate copies of a library, unless linked
  n=$(basename "$f")
  if ! grep -qx "$n" <<<"$keep" && [ "$(ls "$lib/${n%%.so*}".so* | wc -l)" -gt 1 ]; then rm "$f"; fi
done
keep=$(names NEEDED)
for f in "$lib"/libboost_*; do grep -qx "$(basename "$f")" <<<"$keep" || rm "$f"; done
tar -C "$SITE" -cf - . | xz -T0 -6 >"$SITE.tar.xz"
sha256sum "$SITE.tar.xz" | cut -d' ' -f1 >"$SITE.sha256"
split -b "$PART" "$SITE.tar.xz" "$SITE.part_"
ls -l "$SITE".part_* "$SITE.sha256"
