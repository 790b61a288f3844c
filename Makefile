# The two commands of the README: `make demo` and `make test`. Both set up .venv when missing.
PY := .venv/bin/python

.PHONY: setup demo test test-slow test-cache docs
setup:
	@bash scripts/setup.sh

demo: setup
	$(PY) -m atap demo --task mug-pour --seed 0 --out out/demo

test: setup
	$(PY) -m pytest -q -m "not slow" -n auto --dist loadfile --no-loadscope-reorder   # pytest-xdist: a file per worker, longest first (tests/conftest.py)

test-cache: setup   # redraw the fast suite's committed scenes (tests/data/scene_cache) after atap.sim / atap.geometry change
	rm -rf tests/data/scene_cache
	ATAP_TEST_SCENE_CACHE=write $(PY) -m pytest -q -m "not slow" -n auto --dist loadfile --no-loadscope-reorder
	rm -f tests/data/scene_cache/*.lock

test-slow: setup
	$(PY) -m pytest -q -m slow

docs: setup   # the MkDocs site (user pages docs/*.md + the API reference from the docstrings) into site/
	@ATAP_DOCS=1 bash scripts/setup.sh
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict -q
