# Tilde: one entry point for building, testing and benchmarking everything.
#   make test          every test: generated-file check, lint, native, AVR (simavr), M0 (qemu), fuzz, pytest
#   make bench [B=g]   benchmarks, all groups or one (protocol, telehand, deltahand, sdk, policy, world)
#   make demo [TASK=]  the main job on the virtual rig and the MuJoCo world (no hardware): record, train, deploy;
#                      TASK block_slide (default), cap_twist or shape_insert, each with its recipe
#   make demo-fewstep  after make demo: its policy distilled to one pass per chunk, evaluated as make demo evaluates
#   make sim-boards    only the virtual rig's binaries (virtual DeltaHand, simavr harness, Mega image): what demo builds
#   make demo-sdk      the SDK's own job on the virtual rig: teleop, record, dataset, LeRobot export, plots
#   make lerobot-test  the LeRobot export (merge, load) and the LeRobot plugins (robot, teleoperator, env;
#                      lerobot-teleoperate/record/train/eval, async inference) against the real LeRobot, on the
#                      virtual rig; not part of `make test`: it makes LEROBOT_VENV (default .lerobot-venv,
#                      ~5.8 GB) with LEROBOT_PYTHON (3.12+); LEROBOT_TEST_ARGS='-m "not slow"' skips the commands
#   make eval [STUDY=] [TASK=] the evaluation suite (docs/results.md): ablation, efficiency, robustness, dagger,
#                      seeds;
#                      TASK block_slide, cap_twist or shape_insert
#   make generate      re-render protocol/tilde.yaml into C++, Python and docs
#   make golden        rewrite protocol/golden.json after a deliberate wire change
# Every target runs `make setup` first, which installs the Debian packages the job lacks
# (tools/system_deps.sh, through sudo when not root; TILDE_NO_INSTALL=1 only reports them).

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PY := .venv/bin/python
NATIVE := build/native
JOBS ?= $(shell nproc)
B ?= all
TASK ?= block_slide
BENCH_GROUPS := protocol telehand deltahand sdk policy world learning

.PHONY: deps setup generate golden check-generated lint native sim-boards avr avr-images m0 fuzz pytest policy-test hil test bench demo demo-fewstep demo-sdk eval clean \
        lerobot-test \
        $(addprefix bench-,$(BENCH_GROUPS))

# The jobs that need no cross compilers (no M0 image, no fuzzer) install less.
DEPS_JOB ?= test
demo demo-sdk sim-boards eval: DEPS_JOB = demo
deps:
	@tools/system_deps.sh $(DEPS_JOB)

setup: deps .venv/.stamp
.venv/.stamp: requirements-dev.txt sdk/pyproject.toml policy/pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-dev.txt
	$(PY) -m pip install -q --no-deps -e sdk
	$(PY) -m pip install -q --no-deps -e policy
	touch $@

generate: setup
	$(PY) -m tools.protogen

golden: setup
	$(PY) -m tools.protogen --no-golden
	$(PY) tools/make_golden.py
	$(PY) -m tools.protogen

check-generated: setup
	$(PY) -m tools.protogen --check

lint: setup
	$(PY) -m ruff check sdk tools bench hil policy examples integrations
	$(PY) -m mypy

native: setup
	cmake -S . -B $(NATIVE) -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
	ninja -C $(NATIVE)
	ctest --test-dir $(NATIVE) --output-on-failure
	$(PY) tools/check_case_output.py $(NATIVE)/firmware/test/native/tilde_tests_pio_layout --max-kb 100

avr: native
	tools/run_avr_tests.sh --split
	tools/run_avr_tests.sh --split --expect-fail

m0: setup
	tools/run_m0_tests.sh
	tools/run_m0_tests.sh --expect-fail

fuzz: setup
	tools/run_fuzz.sh

# pytest uses the native helper library and the AVR images (the virtual TeleHand).
pytest: native avr-images
	TILDE_PROTO_HOST=$(CURDIR)/$(NATIVE)/firmware/test/native/libtilde_proto_host.so $(PY) -m pytest -q sdk/tests tools/tests

# The policy package's tests (small configurations, CPU).
policy-test: setup
	$(PY) -m pytest -q policy/tests

# Integration tests: the real firmware images on virtual boards (or real boards, see hil/conftest.py).
hil: native avr-images
	$(PY) -m pytest -q hil

avr-images: setup
	cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake -DTILDE_AVR_SPLIT_TESTS=ON > /dev/null
	ninja -C build/avr

# What the virtual rig runs, and nothing else: the virtual DeltaHand, the simavr harness and the
# Mega image (`make native avr-images` builds and runs every test besides; the demo needs neither).
sim-boards: setup
	cmake -S . -B $(NATIVE) -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
	ninja -C $(NATIVE) firmware/sim/deltahand/deltahand_sim firmware/sim/telehand_sim
	cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake -DTILDE_AVR_SPLIT_TESTS=ON > /dev/null
	ninja -C build/avr firmware/telehand_mega/telehand.elf

test: check-generated lint native avr m0 fuzz pytest policy-test hil
	@echo "make test: all suites passed"

bench: $(if $(filter all,$(B)),$(addprefix bench-,$(BENCH_GROUPS)),bench-$(B))

bench-protocol: native
	$(PY) bench/protocol_py.py
	$(NATIVE)/firmware/test/native/tilde_bench_native
	$(PY) tools/m0_count.py

bench-telehand: native avr-images
	$(PY) bench/telehand_sim.py

bench-deltahand: native avr-images
	$(PY) bench/deltahand.py

bench-sdk: native avr-images
	$(PY) bench/sdk.py

bench-policy: setup native
	$(PY) bench/policy.py
	$(PY) bench/policy_busy.py

bench-world: setup native
	$(PY) bench/world.py

# Trains and scores three policies: about 40 min on 2 cores.
bench-learning: setup
	MUJOCO_GL=egl $(PY) bench/learning.py

demo: setup sim-boards
	MUJOCO_GL=egl $(PY) -m tilde_policy.world_demo --task $(TASK)

# The few-step (consistency-distilled) policy of the last `make demo` run (docs/policy.md).
demo-fewstep: setup sim-boards
	@test -d build/world_demo/train || { echo "make demo first: no build/world_demo/train"; exit 1; }
	$(PY) -m tilde_policy.cli distill --teacher build/world_demo/train --out build/world_demo_cp --no-progress
	MUJOCO_GL=egl $(PY) -m tilde_policy.world_demo --checkpoint build/world_demo_cp --out build/world_eval_cp

demo-sdk: native avr-images
	$(PY) -m tilde_sdk.tools.demo

# LeRobot in a venv of its own (Python 3.12+, torch < 2.12): integrations/lerobot/requirements.txt pins it,
# with this checkout's SDK and the three plugins (robot, teleoperator, env) installed editable into it.
# The tests run the project's venv as a subprocess to write the Tilde export they check, and the virtual
# rig (sim-boards) for the plugins. LEROBOT_TEST_ARGS='-m "not slow"' skips LeRobot's commands end to end.
LEROBOT_VENV ?= .lerobot-venv
LEROBOT_PYTHON ?= python3.12
LEROBOT_TEST_ARGS ?=
LEROBOT_PLUGINS := integrations/lerobot/robot integrations/lerobot/teleoperator integrations/lerobot/env
$(LEROBOT_VENV)/.stamp: integrations/lerobot/requirements.txt integrations/lerobot/constraints.txt \
                        sdk/pyproject.toml $(addsuffix /pyproject.toml,$(LEROBOT_PLUGINS))
	$(LEROBOT_PYTHON) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install -q -r integrations/lerobot/requirements.txt
	$(LEROBOT_VENV)/bin/python -m pip install -q -c integrations/lerobot/constraints.txt -e 'sdk[world]' \
		$(addprefix -e ,$(LEROBOT_PLUGINS))
	touch $@

lerobot-test: setup sim-boards $(LEROBOT_VENV)/.stamp
	TILDE_PY=$(CURDIR)/$(PY) $(LEROBOT_VENV)/bin/python -m pytest -q -p no:cacheprovider $(LEROBOT_TEST_ARGS) \
		integrations/lerobot/tests

STUDY ?= all
eval: setup
	MUJOCO_GL=egl $(PY) -m tilde_policy.evaluation $(STUDY) --task $(TASK)

clean:
	rm -rf build .venv
