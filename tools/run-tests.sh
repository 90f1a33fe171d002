#!/usr/bin/env bash
# The test command: ruff, then the suite on the host's dolfinx (every test) and the
# documentation build (its demos run) and, side by side, inside a cached root of the other
# Debian release (dolfinx 0.5.2 <-> 0.9.0) every test but the slow ones (ROOT_MARKERS= for
# all of them: make test-all). The root's output streams; the host's follows when both are done.
# Fails if either half fails or collects no test.
set -uo pipefail
cd "$(dirname "$0")/.."
suite=$(tools/other-debian-suite.sh) || exit 1
root=${OTHER_ROOT:-/var/cache/fenics_fiber/debian-$suite}
host_log=$(mktemp /tmp/fenics-fiber-host-tests.XXXXXX)
slow_log=$(mktemp /tmp/fenics-fiber-host-slow-tests.XXXXXX)
slow2_log=$(mktemp /tmp/fenics-fiber-host-slow2-tests.XXXXXX)
docs_log=$(mktemp /tmp/fenics-fiber-docs.XXXXXX)

check() {  # pytest exit code -> ours; 5 (no test collected) is a failure here
    case "$1" in
        0) return 0 ;;
        5) echo "run-tests: $2: pytest collected no test" >&2; return 1 ;;
        *) echo "run-tests: $2: tests failed (pytest exit $1)" >&2; return 1 ;;
    esac
}

.venv/bin/ruff check --quiet . || { echo "run-tests: ruff found the problems above" >&2; exit 1; }

host="host (Debian $(cat /etc/debian_version))"
host_v=$(.venv/bin/python -c "import dolfinx; print(dolfinx.__version__)")
echo "run-tests: $host suite on dolfinx $host_v runs alongside the root's (logs: $host_log,"\
     "$slow_log, $slow2_log, $docs_log)"
# the host in four processes: its slow tests in two halves (the longest files, fuzzing and
# the mechanisms, apart from the rest), its other tests, and the documentation build (its
# literate demos run there); the root's suite is the fifth. No one of them is more than a
# third of the work, so all run at one priority and the two cores stay busy to the end.
apart='test_fuzz or test_regressions or test_mechanisms'
.venv/bin/python -m pytest -q -m slow -k "$apart" "$@" >"$slow_log" 2>&1 &
slow_pid=$!
.venv/bin/python -m pytest -q -m slow -k "not ($apart)" "$@" >"$slow2_log" 2>&1 &
slow2_pid=$!
.venv/bin/python -m pytest -q -m "not slow" "$@" >"$host_log" 2>&1 &
host_pid=$!
tools/build-docs.sh >"$docs_log" 2>&1 &
docs_pid=$!
trap 'kill "$host_pid" "$slow_pid" "$slow2_pid" "$docs_pid" 2>/dev/null' EXIT

# the root runs all but the slow tests (ROOT_MARKERS= for everything: make test-all)
markers=${ROOT_MARKERS-'-m "not slow"'}
rc=1
mounted=""
if tools/other-debian-root.sh "$root" "$suite" >/dev/null; then
    src="$root/opt/fenics_fiber"
    rm -rf "$src" && mkdir -p "$src"
    tar --exclude=./.venv --exclude=./.git --exclude=./out -cf - . | tar -xf - -C "$src"
    mount -t proc proc "$root/proc" 2>/dev/null && mounted="$root/proc"
    mount -t sysfs sysfs "$root/sys" 2>/dev/null && mounted="$mounted $root/sys"
    # the root fuzzes 8 valid scenes and 20 + 20 files (the host 60 and 60 + 60): the budget
    chroot "$root" /usr/bin/env -i PATH=/usr/bin:/bin HOME=/root PYTHONPATH=/opt/fenics_fiber \
        FENICS_FIBER_NO_PYVISTA=1 OMPI_MCA_plm=isolated OMPI_MCA_btl_vader_single_copy_mechanism=none \
        FENICS_FIBER_FUZZ_VALID=8 FENICS_FIBER_FUZZ_FILES=20 \
        sh -c "cd /opt/fenics_fiber && python3 -m pytest -q -p no:cacheprovider $markers $*"
    rc=$?
    other_v=$(chroot "$root" python3 -c "import dolfinx; print(dolfinx.__version__)" 2>/dev/null | tail -n 1)
    for m in $mounted; do umount "$m"; done
else
    echo "run-tests: could not build $root" >&2
fi

wait "$slow_pid"
slow_rc=$?
wait "$slow2_pid"
slow2_rc=$?
wait "$host_pid"
host_rc=$?
wait "$docs_pid"
docs_rc=$?
trap - EXIT
echo "run-tests: the $host suite, slow tests ($apart):"
cat "$slow_log"
echo "run-tests: the $host suite, the other slow tests:"
cat "$slow2_log"
echo "run-tests: the $host suite, the other tests:"
cat "$host_log"
echo "run-tests: the documentation build:"
cat "$docs_log"
check $slow_rc "$host, slow tests ($apart)" || exit 1
check $slow2_rc "$host, the other slow tests" || exit 1
check $host_rc "$host" || exit 1
[ "$docs_rc" = 0 ] || { echo "run-tests: the documentation build (make docs) failed" >&2; exit 1; }
[ -n "${other_v:-}" ] || exit 1
check $rc "Debian $suite root" || exit 1
rm -f "$host_log" "$slow_log" "$slow2_log" "$docs_log"
echo "run-tests: passed on dolfinx $host_v (host) and dolfinx $other_v (Debian $suite root)"
