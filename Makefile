# The two set-up commands of the README: `make demo` (the main job) and
# `make test` (the test suite). Both fetch MuJoCo first if it is missing.
CARGO ?= cargo

.PHONY: demo test test-rust test-python python mujoco render-deps bench lint

# The Python package (python/, docs/python.md): a venv made from pinned PyPI
# packages, into which `make python` builds and installs the wheel.
PYTHON ?= python3
VENV ?= .venv-py
WHEELS := target/wheels

# The renderer's system packages (EGL, Mesa) are checked every time: a quick
# dpkg query; installed as root when missing, else the command is printed.
mujoco: .mujoco/lib/libmujoco.so render-deps

render-deps:
	./scripts/setup-render.sh

.mujoco/lib/libmujoco.so:
	./scripts/setup-mujoco.sh

demo: mujoco
	$(CARGO) run --release -- demo

test: test-rust test-python

test-rust: mujoco
	$(CARGO) test --release --workspace --all-targets

$(VENV)/.installed: python/requirements-test.txt
	PYTHON=$(PYTHON) VENV=$(VENV) ./scripts/setup-python-venv.sh
	touch $@

# Builds the robocraft wheel (abi3, release) and installs it into $(VENV).
python: mujoco $(VENV)/.installed
	rm -f $(WHEELS)/robocraft-*.whl
	$(VENV)/bin/maturin build --release -m python/Cargo.toml -o $(WHEELS) -i $(VENV)/bin/python
	$(VENV)/bin/pip install -q --force-reinstall --no-deps $(WHEELS)/robocraft-*.whl

# The tests import the installed wheel (not python/robocraft): run from python/tests.
test-python: python
	cd python/tests && $(abspath $(VENV))/bin/python -m pytest -q -rs -p no:cacheprovider .

lint: mujoco
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --no-deps --workspace
