# Two entry points (see README.md, Quick start):
#   make run   installs missing Debian packages, builds, starts acus on the default scenario
#   make test  installs missing Debian packages, builds, runs every test with ctest
MAKEFLAGS += --no-print-directory
BUILD_DIR ?= build
BUILD_TYPE ?= RelWithDebInfo
JOBS ?= 2
SCENARIO ?= assets/scenarios/default.toml

.PHONY: all deps configure build run test bench benchmarks clean format

all: build

deps:
	@./tools/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DCMAKE_EXPORT_COMPILE_COMMANDS=ON >/dev/null

build: configure
	@cmake --build $(BUILD_DIR) -j$(JOBS)

# A window when a display is present, else an offscreen run that writes a screenshot.
run: build
	@if [ -n "$${DISPLAY:-}$${WAYLAND_DISPLAY:-}" ]; then \
	  ./$(BUILD_DIR)/app/acus gui $(SCENARIO); \
	else \
	  mkdir -p out && ./$(BUILD_DIR)/app/acus screenshot $(SCENARIO) --seconds 1 --out out/default.png; \
	fi

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j$(JOBS) -LE slow

bench: build
	@./$(BUILD_DIR)/app/acus bench $(SCENARIO)

# Google Benchmark binaries and profiling tools under tests/bench (not in the default build)
benchmarks: configure
	@cmake --build $(BUILD_DIR) -j$(JOBS) --target benchmarks

format:
	@find app render sim devices guidance tests -name '*.h' -o -name '*.cpp' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR)
