# mastsim: `make demo` and `make test` each install missing packages, configure, build and run.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=
ifneq ($(CI),)
  # CI treats warnings as errors.
  CMAKE_ARGS += -DMASTSIM_WERROR=ON
endif

.PHONY: all deps configure build demo test test-slurm bench package clean fuzz sanitize tsan

all: build

deps:
	@bash scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_ARGS) > $(BUILD).configure.log 2>&1 \
	  || { cat $(BUILD).configure.log; exit 1; }
	@rm -f $(BUILD).configure.log

build: configure
	@cmake --build $(BUILD) -j $(JOBS)

demo: build
	@bash scripts/demo.sh $(BUILD)

test: build
	@ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# Only the campaign on a real Slurm (tests/slurm/slurm_test.sh; `make test` runs it too).
test-slurm: build
	@ctest --test-dir $(BUILD) --output-on-failure -V -L slurm

# The Debian package (cmake/package.cmake): $(BUILD)/mastsim_<version>_<arch>.deb.
package: build
	@cmake --build $(BUILD) --target package

bench: build
	@cmake --build $(BUILD) -j $(JOBS) --target benchmarks
	@bash scripts/bench.sh $(BUILD)

# Hostile input and memory safety (docs/fuzzing.md), each in its own build folder and none part of
# `make test`: libFuzzer targets (clang 14), the suite under ASan + UBSan, and under TSan.
FUZZ_SECONDS ?= 60
fuzz: deps
	@nice -n 10 bash scripts/fuzz.sh build-fuzz $(FUZZ_SECONDS) $(JOBS)

sanitize: deps
	@nice -n 10 bash scripts/sanitize.sh address build-asan $(JOBS)

tsan: deps
	@nice -n 10 bash scripts/sanitize.sh thread build-tsan $(JOBS)

clean:
	rm -rf $(BUILD) out build-fuzz build-asan build-tsan
