# drill_env — every target sets itself up from nothing: a venv at .venv, the project installed into it.
PY      := .venv/bin/python
PIP     := .venv/bin/pip
STAMP   := .venv/.installed-stamp
# The CPU wheel of torch; pinning it first means the `rl` extra never pulls a multi-GB CUDA build.
TORCH   := torch==2.13.0

.PHONY: help venv demo test test-fast lint bench mutants scoreboard clean

help:
	@echo "make demo       set up .venv, reproduce the paper's cases, compare every policy with the shipped v0 agents (results/)"
	@echo "make test       set up .venv, then lint and run the full test suite"
	@echo "make test-fast  tests without the slow reference-integrator checks"
	@echo "make bench      speed benchmarks (fast kernel vs reference, env throughput, sweeps)"
	@echo "make mutants    planted-bug mutation testing of the physics, metrics and baselines (minutes)"
	@echo "make scoreboard every shipped agent against every baseline: results/scoreboard/scoreboard.md (~7 min)"

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet "$(TORCH)"
	$(PIP) install --quiet -e ".[dev,rl,cluster]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(PY) -m drill_env.paper_cases --out results
	$(PY) evaluate.py --policy fig6 pi dynwob pi-tuned dynwob-tuned softspeed ztorque agents/pretrained/sac agents/pretrained/sac_rop agents/pretrained/cmaes_v0 agents/pretrained/cmaes_v0_rop --out results/eval_demo --report results/report.md
	@echo "main job done: results/paper_cases.md, results/figure6.png, results/report.md"

lint: $(STAMP)
	.venv/bin/ruff check .

test: lint
	$(PY) -m pytest -n 2 --dist loadgroup

test-fast: $(STAMP)
	$(PY) -m pytest -n 2 -m "not slow"

bench: $(STAMP)
	$(PY) benchmarks/bench_simulate.py
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_sweep.py

mutants: $(STAMP)
	$(PY) tools/mutants.py --json results/mutants.json

scoreboard: $(STAMP)
	$(PY) -m evaluation.scoreboard --out results/scoreboard

clean:
	rm -rf .venv results runs .pytest_cache .ruff_cache
