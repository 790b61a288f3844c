# The two commands of the README: `make demo` and `make test`. Both set up .venv when missing.
PY := .venv/bin/python

.PHONY: setup demo test test-slow
setup:
	@bash scripts/setup.sh

demo: setup
	$(PY) -m atap demo --task mug-pour --seed 0 --out out/demo

test: setup
	$(PY) -m pytest -q -m "not slow"

test-slow: setup
	$(PY) -m pytest -q -m slow
