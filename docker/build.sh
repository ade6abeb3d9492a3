#!/usr/bin/env bash
# Build the GLMAV image offline: wheels on the host, `pip install --no-index` inside.
#
#   docker/build.sh [--base-image TAG] [--image NAME:TAG] [--python PY]
#
# 1. asks the base image for its Python version and machine,
# 2. fills docker/wheels/deps with wheels of the project's dependencies for that Python (skipped
#    when docker/wheels/deps/.stamp says they are already there for the same list and Python),
# 3. builds docker/wheels/project/glmav_sitl-*.whl from the working tree (a temporary copy of
#    the tracked and untracked-but-not-ignored files, so the checkout is not touched),
# 4. `docker build` with the build context docker/ (see docker/.dockerignore).
# Prints "build: ..." progress lines and the seconds each step took; exit 2 on bad arguments,
# 1 when a step fails.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
base=${GLMAV_BASE_IMAGE:-python:3.12-slim}
image=${GLMAV_IMAGE:-glmav-sitl:latest}
py=${PYTHON:-}
while (($#)); do
  case "$1" in
    --base-image) base=${2:?--base-image needs a tag}; shift 2 ;;
    --image) image=${2:?--image needs a name}; shift 2 ;;
    --python) py=${2:?--python needs an interpreter}; shift 2 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
if [ -z "$py" ]; then
  if [ -x "$root/.venv/bin/python" ]; then py=$root/.venv/bin/python; else py=python3; fi
fi
say() { echo "build: $*"; }
t0=$(date +%s.%N)
secs() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}'; }

docker image inspect "$base" >/dev/null 2>&1 || {
  echo "build.sh: base image $base is not on this machine (pull it, or use" \
       "/work/shared/ci/docker-engine.sh / --base-image)" >&2; exit 1; }
target=$(docker run --rm --network none "$base" python3 -c \
  'import platform,sys;print(f"{sys.version_info[0]}.{sys.version_info[1]} {platform.machine()}")')
read -r tver tarch <<<"$target"
hver=$("$py" -c 'import sys;print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
harch=$(uname -m)
say "base $base: python $tver on $tarch (host $hver on $harch)"

mkdir -p "$here/wheels/deps" "$here/wheels/project"
reqs=$("$py" - "$root/pyproject.toml" <<'EOF'
import sys, tomllib
with open(sys.argv[1], "rb") as f:
    print("\n".join(tomllib.load(f)["project"]["dependencies"]))
EOF
)
stamp="python $tver $tarch
$reqs"
if [ "$(cat "$here/wheels/deps/.stamp" 2>/dev/null)" = "$stamp" ]; then
  say "dependency wheels up to date ($(ls "$here/wheels/deps" | grep -c '\.whl$') wheels)"
else
  t=$(date +%s.%N)
  rm -f "$here/wheels/deps/"*.whl "$here/wheels/deps/.stamp"
  req=$(mktemp); echo "$reqs" >"$req"
  if [ "$tver" = "$hver" ] && [ "$tarch" = "$harch" ]; then
    # same interpreter line: pip wheel also builds any dependency that ships only an sdist
    cmd=(wheel -w "$here/wheels/deps" -r "$req")
  else
    cmd=(download --only-binary=:all: -d "$here/wheels/deps" --python-version "$tver"
         --implementation cp --abi "cp${tver/./}" --abi abi3 --abi none
         --platform "manylinux2014_$tarch" --platform "manylinux_2_17_$tarch"
         --platform "manylinux_2_28_$tarch" --platform any -r "$req")
  fi
  "$py" -m pip "${cmd[@]}" >"$req.log" 2>&1 \
    || { cat "$req.log" >&2; rm -f "$req" "$req.log"; echo "build.sh: pip ${cmd[0]} failed" >&2
         exit 1; }
  rm -f "$req" "$req.log"
  echo "$stamp" >"$here/wheels/deps/.stamp"
  say "dependency wheels: $(ls "$here/wheels/deps" | grep -c '\.whl$') in $(secs "$t") s"
fi

t=$(date +%s.%N)
src=$(mktemp -d)
trap 'rm -rf "$src"' EXIT
(cd "$root" && git ls-files -co --exclude-standard -z \
  | while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done \
  | tar --null -T - -cf -) | tar -xf - -C "$src"
rm -f "$here/wheels/project/"*.whl
# a fixed timestamp makes the wheel byte-identical for identical sources (cached docker layer)
SOURCE_DATE_EPOCH=315532800 "$py" -m pip wheel --quiet --no-deps -w "$here/wheels/project" "$src" >"$src.log" 2>&1 \
  || { cat "$src.log" >&2; rm -f "$src.log"; echo "build.sh: project wheel failed" >&2; exit 1; }
rm -f "$src.log"
# entries in a fixed order too (setuptools follows the directory order of the temporary copy)
"$py" - "$here"/wheels/project/*.whl <<'PY'
import sys, zipfile
path = sys.argv[1]
with zipfile.ZipFile(path) as z:
    entries = sorted(((i, z.read(i)) for i in z.infolist()), key=lambda e: e[0].filename)
with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
    for info, data in entries:
        fixed = zipfile.ZipInfo(info.filename, (1980, 1, 1, 0, 0, 0))
        fixed.external_attr, fixed.compress_type = info.external_attr, zipfile.ZIP_DEFLATED
        z.writestr(fixed, data)
PY
say "project wheel $(cd "$here/wheels/project" && ls *.whl) in $(secs "$t") s"

t=$(date +%s.%N)
blog=$(mktemp)
docker build --build-arg "BASE_IMAGE=$base" -t "$image" "$here" >"$blog" 2>&1 \
  || { cat "$blog" >&2; rm -f "$blog"; echo "build.sh: docker build failed" >&2; exit 1; }
cached=$(grep -c 'Using cache' "$blog" || true)
rm -f "$blog"
size=$(docker image inspect -f '{{.Size}}' "$image")
say "image $image: $((size / 1000000)) MB, docker build $(secs "$t") s ($cached cached steps), total $(secs "$t0") s"
