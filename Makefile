# make setup | make test | make demo | make bench   (all idempotent; each sets up what it needs)
PY := .venv/bin/python

.PHONY: setup test demo bench clean

setup:
	@tools/setup.sh

test: setup
	@tools/run-tests.sh

demo: setup
	.venv/bin/fenics-fiber run scenes/paper.toml --set "load.levels=[0.2, 0.4, 0.6]" --out out/demo/paper
	$(PY) demos/render_network.py out/demo/paper --level 0.6
	$(PY) demos/render_beam.py --out out/demo/cantilever

bench: setup
	$(PY) benchmarks/beam_convergence.py --out out/bench
	$(PY) benchmarks/network_generation.py --out out/bench
	$(PY) benchmarks/inclusion_stiffness.py --out out/bench
	$(PY) benchmarks/network_program.py --out out/bench

clean:
	rm -rf out .pytest_cache
