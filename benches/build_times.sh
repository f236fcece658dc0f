#!/usr/bin/env bash
# What a newcomer waits for (benches/README.md, "Build"): a fresh clone of HEAD, an empty target
# folder, cargo's registry cache as it is; then the README's two commands, then an edit to one
# metric function and to the CLI. Prints each time in seconds and the release binary's size.
#
#   benches/build_times.sh [--no-nasm] [--timings DIR]
#
# --no-nasm hides nasm from the build (libjpeg-turbo and openh264 then build their C code), as on
# a machine that has not installed it. --timings DIR keeps cargo's --timings reports there.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
no_nasm=0
timings=""
while [ $# -gt 0 ]; do
  case "$1" in
    --no-nasm) no_nasm=1 ;;
    --timings) timings=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
git clone --quiet "$repo" "$work/clone"
cd "$work/clone"
export CARGO_TARGET_DIR="$work/target"
export CARGO_TERM_COLOR=never
if [ $no_nasm = 1 ] && command -v nasm >/dev/null; then
  mkdir -p "$work/bin"
  # Every tool on PATH but nasm.
  for d in $(echo "$PATH" | tr ':' ' '); do
    for t in "$d"/*; do
      n=$(basename "$t")
      [ "$n" = nasm ] || [ -e "$work/bin/$n" ] || ln -s "$t" "$work/bin/$n" 2>/dev/null || true
    done
  done
  export PATH="$work/bin"
fi
extra=()
[ -n "$timings" ] && extra=(--timings)

step() { # name, command...
  local name=$1; shift
  local t0=$(date +%s.%N)
  "$@" > "$work/$name.log" 2>&1 || { tail -30 "$work/$name.log"; echo "$name failed" >&2; exit 1; }
  local t1=$(date +%s.%N)
  printf '%-34s %8.1f s\n' "$name" "$(echo "$t1 - $t0" | bc)"
}

step "cargo run --release -- replay" cargo run --release "${extra[@]}" -- replay recordings/demo.mcap
[ -n "$timings" ] && mkdir -p "$timings" && cp "$CARGO_TARGET_DIR"/cargo-timings/cargo-timing.html "$timings/build.html" 2>/dev/null || true
printf '%-34s %8.1f MB\n' "release binary" "$(echo "$(stat -c %s "$CARGO_TARGET_DIR/release/esd-replay") / 1000000" | bc -l)"
step "cargo test --release (build)" cargo test --release --no-run "${extra[@]}"
[ -n "$timings" ] && cp "$CARGO_TARGET_DIR"/cargo-timings/cargo-timing.html "$timings/test.html" 2>/dev/null || true
step "cargo test --release (run)" cargo test --release

# esd-core's tests alone, once (features resolved for that crate alone may build a few shared
# crates again), then one metric function touched: until they run again.
step "cargo test --release -p esd-core" cargo test --release -p esd-core
# (Found by name: a sed on a file that no longer holds it would time a build with no edit.)
metric_file=$(grep -rl 'pub fn higher_is_worse(self) -> bool {' crates/esd-core/src)
sed -i 's|    pub fn higher_is_worse(self) -> bool {|    pub fn higher_is_worse(self) -> bool {\n        let _touched = ();|' "$metric_file"
step "edit metrics: test -p esd-core" cargo test --release -p esd-core
# The rest of the workspace after that edit (every crate above esd-core and every test binary
# built again), so that the CLI's figure below is of the CLI's edit alone.
step "edit metrics: test --no-run" cargo test --release --no-run
# The CLI touched: until the whole suite starts (every test binary built).
sed -i 's|pub fn main() -> ExitCode {|pub fn main() -> ExitCode {\n    let _touched = ();|' src/cli/mod.rs
step "edit CLI: test --no-run" cargo test --release --no-run
