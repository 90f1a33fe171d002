#!/usr/bin/env bash
# The test command: ruff, then the suite on the host's dolfinx (every test) and the
# documentation build (its demos run) and, side by side, inside a cached root of the other
# Debian release (dolfinx 0.5.2 <-> 0.9.0) every test but the slow ones (ROOT_MARKERS= for
# all of them: make test-all). The root's first part streams; every other part's log follows
# when all are done. Fails if any part fails or collects no test.
#
# The parts run side by side at one priority, none much longer than the others (their CPU
# time alone, here: 230-260 s, 150-210 s, 30 s for the docs), so the two cores stay busy to
# the end: the host's slow tests in four (the valid-scene fuzzing; the fuzz regressions and
# the mechanisms; the hard cases and the faults; the rest), its other tests in two
# (tests/experiment apart), the documentation build, and the root's tests in two
# (tests/experiment apart).
set -uo pipefail
cd "$(dirname "$0")/.."
suite=$(tools/other-debian-suite.sh) || exit 1
root=${OTHER_ROOT:-/var/cache/fenics_fiber/debian-$suite}
fuzzing='test_fuzz' mechanisms='test_regressions or test_mechanisms'
hard='test_hard_cases or test_faults'

names=() pids=() logs=()
start() {  # start NAME COMMAND...: a part in the background, its output to its own log
    local log
    log=$(mktemp "/tmp/fenics-fiber-tests-${#names[@]}.XXXXXX")
    names+=("$1") logs+=("$log")
    shift
    "$@" >"$log" 2>&1 &
    pids+=($!)
}
trap 'kill "${pids[@]}" 2>/dev/null' EXIT

check() {  # exit code, part name -> ours; 5 (no test collected) is a failure here
    case "$1" in
        0) return 0 ;;
        5) echo "run-tests: $2: pytest collected no test" >&2; return 1 ;;
        *) echo "run-tests: $2: failed (exit $1)" >&2; return 1 ;;
    esac
}

.venv/bin/ruff check --quiet . || { echo "run-tests: ruff found the problems above" >&2; exit 1; }

host="host (Debian $(cat /etc/debian_version))"
host_v=$(.venv/bin/python -c "import dolfinx; print(dolfinx.__version__)")
echo "run-tests: $host suite on dolfinx $host_v runs alongside the root's"
pytest=(.venv/bin/python -m pytest -q)
start "$host, slow tests ($fuzzing)" "${pytest[@]}" -m slow -k "$fuzzing" "$@"
start "$host, slow tests ($mechanisms)" "${pytest[@]}" -m slow -k "$mechanisms" "$@"
start "$host, slow tests ($hard)" "${pytest[@]}" -m slow -k "$hard" "$@"
start "$host, the other slow tests" "${pytest[@]}" -m slow \
    -k "not ($fuzzing or $mechanisms or $hard)" "$@"
start "$host, tests/experiment" "${pytest[@]}" -m "not slow" -k experiment "$@"
start "$host, the other tests" "${pytest[@]}" -m "not slow" -k "not experiment" "$@"
start "the documentation build" tools/build-docs.sh

# the root runs all but the slow tests (ROOT_MARKERS= for everything: make test-all); it
# fuzzes 8 valid scenes and 20 + 20 files (the host 60 and 60 + 60): the budget
markers=${ROOT_MARKERS-'-m "not slow"'}
in_root() {  # in_root KEYWORDS: pytest in the root on the tests that KEYWORDS select
    chroot "$root" /usr/bin/env -i PATH=/usr/bin:/bin HOME=/root PYTHONPATH=/opt/fenics_fiber \
        FENICS_FIBER_NO_PYVISTA=1 OMPI_MCA_plm=isolated \
        OMPI_MCA_btl_vader_single_copy_mechanism=none \
        FENICS_FIBER_FUZZ_VALID=8 FENICS_FIBER_FUZZ_FILES=20 \
        sh -c "cd /opt/fenics_fiber && python3 -m pytest -q -p no:cacheprovider $markers -k '$1' ${*:2}"
}
rc=1
mounted=""
if tools/other-debian-root.sh "$root" "$suite" >/dev/null; then
    src="$root/opt/fenics_fiber"
    rm -rf "$src" && mkdir -p "$src"
    tar --exclude=./.venv --exclude=./.git --exclude=./out -cf - . | tar -xf - -C "$src"
    mount -t proc proc "$root/proc" 2>/dev/null && mounted="$root/proc"
    mount -t sysfs sysfs "$root/sys" 2>/dev/null && mounted="$mounted $root/sys"
    start "Debian $suite root, the other tests" in_root "not experiment" "$@"
    echo "run-tests: Debian $suite root, tests/experiment:"
    in_root experiment "$@"
    rc=$?
    other_v=$(chroot "$root" python3 -c "import dolfinx; print(dolfinx.__version__)" 2>/dev/null | tail -n 1)
else
    echo "run-tests: could not build $root" >&2
fi

codes=()
for pid in "${pids[@]}"; do
    wait "$pid"
    codes+=($?)
done
trap - EXIT
for m in $mounted; do umount "$m"; done
failed=0
check "$rc" "Debian $suite root, tests/experiment" || failed=1
for i in "${!names[@]}"; do
    echo "run-tests: ${names[$i]}:"
    cat "${logs[$i]}"
    check "${codes[$i]}" "${names[$i]}" || failed=1
done
[ "$failed" = 0 ] && [ -n "${other_v:-}" ] || exit 1
rm -f "${logs[@]}"
echo "run-tests: passed on dolfinx $host_v (host) and dolfinx $other_v (Debian $suite root)"
