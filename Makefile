# make setup | make test | make demo | make study | make bench   (idempotent; each sets up what
# it needs). Runs are resumable: rerunning skips what is finished.
PY := .venv/bin/python
FF := .venv/bin/fenics-fiber
MPIRUN := mpirun $(if $(filter 0,$(shell id -u)),--allow-run-as-root,) -n 2

.PHONY: setup test test-fast test-all demo docs study bench fuzz clean

setup:
	@tools/setup.sh

# everything on the host (and the docs build), all but the slow tests in the other release;
# seven parts side by side (tools/run-tests.sh)
test: setup
	@tools/run-tests.sh

# the edit loop: this machine's dolfinx only; no slow, MPI, fault-injection or network-solving
# test (< 3 min)
test-fast: setup
	.venv/bin/ruff check --quiet .
	.venv/bin/python -m pytest -q -m "not slow and not mpi and not faults and not network"

# everything on both releases
test-all: setup
	@ROOT_MARKERS= tools/run-tests.sh

# the paper's study, reduced: 2 networks x 3 levels on 2 MPI ranks, then its figures and a movie
demo: setup
	$(MPIRUN) $(FF) study scenes/paper.toml --set "study.seeds=[1, 2]" \
	    --set "load.levels=[0.2, 0.4, 0.6]" --out out/demo/study
	$(FF) figures out/demo/study
	$(FF) movie out/demo/study/seed_1
	$(PY) demos/render_network.py out/demo/study/seed_1 --level 0.6
	$(PY) demos/render_beam.py --out out/demo/cantilever

# the documentation site (Sphinx, MyST; the demos run): out/docs/html/index.html
docs: setup
	@tools/build-docs.sh

# the full study: 8 networks x 13 levels (about 2.5 min on 2 ranks here), then its figures
study: setup
	$(MPIRUN) $(FF) study scenes/paper.toml --out out/study
	$(FF) figures out/study

# the long fuzzing campaign (random, not derandomised): 1,000 valid scenes, 5,000 invalid
# values, 500 mutated files of each kind; tallies in out/fuzz/report.jsonl
fuzz: setup
	mkdir -p out/fuzz && rm -f out/fuzz/report.jsonl
	FENICS_FIBER_FUZZ=campaign FENICS_FIBER_FUZZ_VALID=$${VALID:-1000} \
	    FENICS_FIBER_FUZZ_INVALID=$${INVALID:-5000} FENICS_FIBER_FUZZ_FILES=$${FILES:-500} \
	    FENICS_FIBER_FUZZ_REPORT=$(CURDIR)/out/fuzz/report.jsonl \
	    $(PY) -m pytest -q -p no:cacheprovider tests/fuzz

bench: setup
	$(PY) benchmarks/beam_convergence.py --out out/bench
	$(PY) benchmarks/network_generation.py --out out/bench
	$(PY) benchmarks/inclusion_stiffness.py --out out/bench
	$(PY) benchmarks/network_program.py --out out/bench
	$(PY) benchmarks/accuracy_cost.py --out out/bench

clean:
	rm -rf out .pytest_cache
