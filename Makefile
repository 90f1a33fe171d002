# make setup | make test | make demo | make bench   (all idempotent; each sets up what it needs)
PY := .venv/bin/python
OTHER_ROOT ?= /var/cache/fenics_fiber/debian-$(shell tools/other-debian-suite.sh)

.PHONY: setup test test-host test-other demo bench clean

setup:
	@tools/setup.sh

test: setup
	@tools/run-tests.sh

demo: setup
	$(PY) demos/render_beam.py --out out/demo

bench: setup
	$(PY) benchmarks/beam_convergence.py --out out/bench
	$(PY) benchmarks/network_generation.py --out out/bench

clean:
	rm -rf out .pytest_cache
