# The two set-up commands of the README: `make demo` (the main job) and
# `make test` (the test suite). Both fetch MuJoCo first if it is missing.
CARGO ?= cargo

.PHONY: demo install test examples test-rust test-python python mujoco system-deps render-deps bench lint

# The Python package (python/, docs/python.md): a venv made from pinned PyPI
# packages, into which `make python` builds and installs the wheel.
PYTHON ?= python3
VENV ?= .venv-py
WHEELS := target/wheels

# The system packages (the build's pkg-config and fontconfig, the plots'
# monospace font, ffmpeg for MP4; the renderer's EGL and Mesa) are checked
# every time: quick queries; installed as root when missing, else the
# command is printed (and a missing build package stops here).
mujoco: .mujoco/lib/libmujoco.so system-deps render-deps

system-deps:
	./scripts/setup-system.sh

render-deps:
	./scripts/setup-render.sh

.mujoco/lib/libmujoco.so:
	./scripts/setup-mujoco.sh

demo: mujoco
	$(CARGO) run --release -- demo

# A relocatable install (scripts/install.sh): PREFIX/bin/robocraft runs from
# any folder, MuJoCo and the assets beside the binary in PREFIX/lib/robocraft.
PREFIX ?= $(HOME)/.local
install: mujoco
	$(CARGO) build --release --bin robocraft
	./scripts/install.sh $(PREFIX)

test: test-rust examples test-python

# The examples as the programs `cargo run --example` runs (`cargo test
# --all-targets` builds them as test harnesses), each smoke-run on a
# short budget by scripts/run-examples.sh.
examples: mujoco
	$(CARGO) build --release --examples
	./scripts/run-examples.sh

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
