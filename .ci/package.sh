#!/usr/bin/env bash
# Issue #29: every published crate packages and builds from its tarball (`cargo package`
# with verification), and the tests shipped in each tarball pass when run from the unpacked
# tarballs alone (the sibling crates patched to their unpacked tarballs, as crates.io would
# serve them; nothing from the repository's tree but the lock file).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
crates=(control-core rov-model rov-alloc rov-mpc event-trigger nn-infer state-estimation dual-loop rov-control)

# cargo package verifies each crate against its siblings' tarballs through a local registry
# in target/package. Cargo treats registry crates as immutable: it extracts such a source
# once per registry path and version under CARGO_HOME (registry/src/-<hash of the path>/)
# and keeps its compiled artifacts by version. A later run at the same path (a re-run in
# this checkout, or CI's next clean clone at the same path with the same CARGO_HOME) would
# then build against an earlier run's tarballs: stop 36's CI verified rov-model against a
# control-core extracted by an earlier CI run. So both are removed before every run, not
# only when target/package exists (they are re-made from the new tarballs).
cargo_home="${CARGO_HOME:-$HOME/.cargo}"
for c in "${crates[@]}"; do
  rm -rf "$cargo_home"/registry/src/*/"$c-0.1.0" target/debug/.fingerprint/"$c"-*
done

# Packages every workspace crate but the unpublished rov-paper, each verified by building it
# from its tarball against the others' tarballs (cargo's local overlay for unpublished
# versions). --allow-dirty so that a local run packages the tree as it is; CI's clone is clean.
# The workspace's dev profile (dependencies at opt-level 3, its own code at 1) is passed on,
# so the verification reuses the dependencies the other steps compiled.
profile=(--config 'profile.dev.package."*".opt-level=3' --config 'profile.dev.opt-level=1')
cargo package "${profile[@]}" --workspace --exclude rov-paper --allow-dirty 2>&1 | grep -v '^warning: ignoring example'

work="$root/target/package-test"
rm -rf "$work"
mkdir -p "$work"
members=""
patches=""
for c in "${crates[@]}"; do
  tar -xzf "target/package/$c-0.1.0.crate" -C "$work"
  members="$members\"$c-0.1.0\", "
  patches="$patches$c = { path = \"$c-0.1.0\" }"$'\n'
done
cat > "$work/Cargo.toml" <<TOML
# Written by .ci/package.sh: the unpacked tarballs as one workspace, each sibling dependency
# resolved to its tarball (a path patch of the crates.io name), as after publishing.
[workspace]
resolver = "3"
members = [$members]

[patch.crates-io]
$patches
[profile.dev.package."*"]
opt-level = 3

[profile.dev]
opt-level = 1
TOML
cp Cargo.lock "$work/Cargo.lock"

# Each tarball is tested with all its features (serde, train, ...). Same dependency versions
# as the repository's lock; the shared target directory keeps the
# optimised dependencies compiled once.
export PROPTEST_RNG_SEED="${PROPTEST_RNG_SEED:-20261213}"
for c in "${crates[@]}"; do
  if [ -d "$work/$c-0.1.0/tests" ] || grep -rq '#\[test\]' "$work/$c-0.1.0/src"; then
    printf '\n--> cargo test from the %s tarball\n' "$c"
    log="$work/test-$c.txt"
    if ! CARGO_TARGET_DIR="$root/target" cargo test -q --manifest-path "$work/Cargo.toml" -p "$c" --all-features > "$log" 2>&1; then
      tail -40 "$log"
      echo "the tests of the $c tarball failed"
      exit 1
    fi
    grep -E '^test result' "$log" | awk '{p += $4; f += $6} END {printf "%d passed, %d failed\n", p, f}'
  fi
done
echo "every published crate builds from its tarball, and its shipped tests pass from it"
