# The two set-up commands of the README: `make demo` (the main job) and
# `make test` (the test suite). Both fetch MuJoCo first if it is missing.
CARGO ?= cargo

.PHONY: demo test mujoco render-deps bench lint

# The renderer's system packages (EGL, Mesa) are checked every time: a quick
# dpkg query; installed as root when missing, else the command is printed.
mujoco: .mujoco/lib/libmujoco.so render-deps

render-deps:
	./scripts/setup-render.sh

.mujoco/lib/libmujoco.so:
	./scripts/setup-mujoco.sh

demo: mujoco
	$(CARGO) run --release -- demo

test: mujoco
	$(CARGO) test --release --workspace --all-targets

lint: mujoco
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --no-deps --workspace
