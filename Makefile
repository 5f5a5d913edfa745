# femdem: header-only FEMxDEM library. See README.md.
CC       ?= cc
CFLAGS   ?= -O2
CFLAGS   += -std=c11 -Wall -Wextra -ffp-contract=off -fopenmp
SANFLAGS  = -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=undefined,float-cast-overflow
LDLIBS    = -llapacke -lm
HEADERS   = rve.h up_fem.h femdem.h

EXAMPLES = $(patsubst examples/%.c,build/%,$(wildcard examples/*.c))
BENCHES  = $(patsubst bench/%.c,build/bench_%,$(wildcard bench/*.c))
TESTSRC  = tests/run.c $(wildcard tests/test_*.c) tests/check.h

.PHONY: all deps examples test test-fast test-san bench run fuzz clean check-headers mpi

all: examples

deps:
	@bash tools/deps.sh

examples: deps $(EXAMPLES)

build/%: examples/%.c examples/example_util.h examples/scene_flags.h $(HEADERS) | build
	$(CC) $(CFLAGS) -I. $< -o $@ $(LDLIBS)

build/bench_%: bench/%.c $(HEADERS) | build
	$(CC) $(CFLAGS) -I. $< -o $@ $(LDLIBS)

build/run_tests: $(TESTSRC) $(HEADERS) | build
	$(CC) $(CFLAGS) -Werror -I. tests/run.c -o $@ $(LDLIBS)

build/run_tests_san: $(TESTSRC) $(HEADERS) | build
	$(CC) $(filter-out -O%,$(CFLAGS)) $(SANFLAGS) -I. tests/run.c -o $@ $(LDLIBS)

# The three implementations in a file of their own (no POSIX feature macro), strict C11.
build/link_test: tests/link_impl.c tests/link_user.c $(HEADERS) | build
	$(CC) $(CFLAGS) -pedantic -Werror -I. tests/link_impl.c tests/link_user.c -o $@ $(LDLIBS)

# All three static and without stdio (tests/static_build.c says what it checks).
build/static_build: tests/static_build.c $(HEADERS) | build
	$(CC) $(CFLAGS) -pedantic -Werror -I. $< -o $@ $(LDLIBS)

# The README's coupling program, taken from the README itself, built without stdio.
build/readme_coupling: README.md $(HEADERS) | build
	awk '/^<!-- the coupling program/ { on = 1; next } on && /^```c/ { code = 1; next } code && /^```/ { exit } code' README.md > build/readme_coupling.c
	$(CC) $(CFLAGS) -pedantic -Werror -DFEMDEM_NO_STDIO -I. build/readme_coupling.c -o $@ $(LDLIBS)

# No header runs a program, makes a folder or needs a POSIX header.
check-headers:
	@! grep -n 'system(\|mkdir\|<sys/' $(HEADERS) || { echo "a header calls system(), mkdir or includes <sys/...>"; exit 1; }
	@echo "check-headers: no system(, mkdir or <sys/ in $(HEADERS)"

build:
	@mkdir -p build

# The MPI variants (femdem.h's FEMDEM_MPI) of the scene program, same names under build/mpi/:
# mpirun -np N build/mpi/biaxial ... with build/biaxial's flags (tools/deps.sh mpi installs
# Open MPI). MPICC may name another wrapper.
MPICC ?= mpicc
MPI_PROGRAMS = build/mpi/biaxial
mpi: deps $(MPI_PROGRAMS) build/mpi/bench_mpi

build/mpi/bench_mpi: bench/mpi/mpi.c examples/example_util.h $(HEADERS)
	@bash tools/deps.sh mpi
	@mkdir -p build/mpi
	$(MPICC) $(CFLAGS) -DFEMDEM_MPI -I. $< -o $@ $(LDLIBS)

build/mpi/%: examples/%.c examples/example_util.h examples/scene_flags.h $(HEADERS)
	@bash tools/deps.sh mpi
	@mkdir -p build/mpi
	$(MPICC) $(CFLAGS) -DFEMDEM_MPI -I. $< -o $@ $(LDLIBS)

# The example programs that tests/programs.sh and tests/pictures.sh run (flags, messages, files).
PROGRAM_TESTS = build/terzaghi build/mandel build/rve_ucs build/rve_biaxial build/biaxial build/drained_vs_dry \
                build/mesh_dependency build/peer_scene

# The whole suite: the build checks, the optimised build, then again under AddressSanitizer
# and UBSan, then the example programs as a user runs them (tests/programs.sh), their
# pictures (tests/pictures.sh) and, when Open MPI is installed, the MPI build against the
# plain one (tests/mpi.sh; it says it skipped otherwise); the last line counts every case.
MPI_TEST_PROGRAMS = $(if $(shell command -v $(MPICC) 2> /dev/null),$(MPI_PROGRAMS))
test: deps check-headers build/run_tests build/run_tests_san build/link_test build/static_build build/readme_coupling $(PROGRAM_TESTS) $(MPI_TEST_PROGRAMS)
	./build/link_test
	./build/static_build
	./build/readme_coupling
	@bash tests/total.sh ./build/run_tests -- env ASAN_OPTIONS=detect_leaks=1 ./build/run_tests_san -- bash tests/programs.sh -- bash tests/pictures.sh build -- bash tests/mpi.sh build

test-fast: deps build/run_tests
	./build/run_tests $(T)

# With Open MPI installed, also the MPI build's exchange and its -np 2 overhead (bench/mpi/mpi.c).
MPI_BENCH = $(if $(shell command -v $(MPICC) 2> /dev/null),build/mpi/bench_mpi)
MPIRUN_FLAGS = --oversubscribe $(if $(filter 0,$(shell id -u)),--allow-run-as-root)
bench: deps $(BENCHES) build/peer_scene $(MPI_BENCH)
	@for b in $(BENCHES); do echo "== $$b"; ./$$b || exit 1; done
	@echo "== build/peer_scene"; ./build/peer_scene --out build/peer_scene_out
	@if [ -n "$(MPI_BENCH)" ]; then echo "== mpirun -np 2 build/mpi/bench_mpi"; \
	  OMP_NUM_THREADS=1 mpirun $(MPIRUN_FLAGS) -np 2 ./build/mpi/bench_mpi || exit 1; \
	else echo "== bench_mpi skipped: no $(MPICC) (bash tools/deps.sh mpi as root, then make mpi)"; fi

# The README's main job: a default scene that finishes in minutes and leaves plots in out/.
run: deps examples
	./build/terzaghi --out out/terzaghi
	./build/mandel --out out/mandel
	./build/biaxial --mesh 6x10 --condition undrained --sigma3 40e6 --strain 0.0028 --snapshots 0.0026,0.0028 --out out/biaxial

# Fuzz the file readers and the flag parsers with libFuzzer (clang), FUZZ_SECONDS each.
FUZZ_SECONDS ?= 600
FUZZERS = rve_image rve_import upfem_state checkpoint flags
fuzz: | build
	@bash tools/deps.sh fuzz
	@mkdir -p build/fuzz
	$(CC) $(CFLAGS) -I. fuzz/make_seeds.c -o build/fuzz/make_seeds $(LDLIBS)
	./build/fuzz/make_seeds build/fuzz/seeds
	@for f in $(FUZZERS); do \
	  clang -g -O1 -std=c11 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I. fuzz/fuzz_$$f.c \
	    -o build/fuzz/$$f $(LDLIBS) || exit 1; \
	  mkdir -p build/fuzz/corpus_$$f build/fuzz/seeds/$$f; \
	  echo "== fuzz $$f for $(FUZZ_SECONDS) s"; \
	  ./build/fuzz/$$f -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -artifact_prefix=build/fuzz/$$f- \
	    build/fuzz/corpus_$$f build/fuzz/seeds/$$f 2>&1 | grep -E "stat::|ERROR|SUMMARY|Done" || exit 1; \
	done

clean:
	rm -rf build
