# The two commands a newcomer needs: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
NPM ?= npm

.PHONY: run test venv dev frontend lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# Runtime install; re-run when pyproject.toml changes.
$(VENV)/.runtime: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e .
	touch $@

$(VENV)/.dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.runtime

frontend/node_modules/.installed: frontend/package.json frontend/package-lock.json
	cd frontend && $(NPM) ci --no-audit --no-fund --loglevel=error
	touch $@

venv: $(VENV)/.runtime
dev: $(VENV)/.dev
frontend: frontend/node_modules/.installed

## make run: set up and serve UI + API on http://127.0.0.1:8000 (SQLite, in-process worker, demo corpus)
run: venv frontend
	$(BIN)/motionstyle serve

## make test: set up and run ruff and the whole pytest suite
test: dev frontend
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

lint: dev
	$(BIN)/ruff check .
	$(BIN)/mypy app worker

bench: dev
	$(BIN)/python -m bench

clean:
	rm -rf $(VENV) frontend/node_modules var .pytest_cache
