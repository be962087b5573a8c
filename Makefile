# vfly — one entry point. See README.md.
#
#   make            build/vfly and build/libvfly.a
#   make check      every Check suite (tests/test_*.c), ends with the summary
#   make sanitize   the suites under ASan+UBSan, then under TSan
#   make demo       the default flythrough
#   make bench      benchmarks (tests/bench_*.c) -> out/bench/
#   make fuzz       libFuzzer targets (tests/fuzz_*.c); FUZZ_SECONDS=N
#   make lint       cppcheck
#   make install    vfly, libvfly.a, vfly.h, assets/ under PREFIX (/usr/local); DESTDIR
#
# Sources are found by wildcard: a module is engine/NAME.c (+ NAME.h), a vfly
# subcommand is tools/cmd_NAME.c, a test suite is tests/test_NAME.c.

CC      ?= cc
BUILD   ?= build
SAN     ?=
OPT     ?= -O2
PKGS    := check sdl2 libpng

WARN    := -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
           -Wpointer-arith -Wvla -Wformat=2 -Wundef
CFLAGS  ?= $(OPT) -g
ALL_CFLAGS := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE $(WARN) $(CFLAGS) \
           -Iengine -Iengine/include -Iplatform -Itools -pthread
ifneq ($(SAN),)
# the sanitizer builds also poison new and rewound arena memory (engine/arena.h)
ALL_CFLAGS += -fsanitize=$(SAN) -fno-omit-frame-pointer -fno-sanitize-recover=all -DVF_POISON
SAN_LD  := -fsanitize=$(SAN)
endif

PKG_CFLAGS = $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   = $(shell pkg-config --libs sdl2 libpng 2>/dev/null)
CHECK_LIBS = $(shell pkg-config --libs check 2>/dev/null)
LDLIBS  := -pthread -lm

# GDAL input (tools/gdal_in.c) when libgdal is installed; without it vfly
# reads its native formats only and says so for the others.
# vfly opens libgdal on first use (dlopen by its soname, read here from the
# library the linker would take), so commands that read no GDAL file do not
# pay its ~110 libraries at start-up; test_gdal, which calls GDAL itself to
# write its files, links it.
ifeq ($(shell pkg-config --exists gdal 2>/dev/null && echo yes),yes)
GDAL_LIBS   := $(shell pkg-config --libs gdal)
GDAL_SONAME := $(shell objdump -p "$$($(CC) -print-file-name=libgdal.so)" 2>/dev/null | \
                 awk '/SONAME/ {print $$2}')
ALL_CFLAGS += -DVF_HAVE_GDAL $(patsubst -I%,-isystem %,$(shell pkg-config --cflags gdal))
$(BUILD)/obj/tools/gdal_in.o: ALL_CFLAGS += -DVF_GDAL_SONAME='"$(or $(GDAL_SONAME),libgdal.so)"'
$(BUILD)/tests/test_gdal: LDLIBS += $(GDAL_LIBS)
LDLIBS  += -ldl
endif

# Open MPI (optional): tools/mpi_job.c is compiled with it (VF_HAVE_MPI) where
# `pkg-config ompi-c` or `mpicc` is found; MPI=0 builds without. The binary
# only initialises MPI under mpirun (docs/scale-out.md).
MPI ?= $(shell (pkg-config --exists ompi-c || command -v mpicc) >/dev/null 2>&1 && echo 1 || echo 0)
ifeq ($(MPI),1)
MPI_CFLAGS := $(shell pkg-config --cflags ompi-c 2>/dev/null || mpicc --showme:compile 2>/dev/null)
MPI_LIBS   := $(shell pkg-config --libs ompi-c 2>/dev/null || mpicc --showme:link 2>/dev/null)
$(BUILD)/obj/tools/mpi_job.o: PKG_CFLAGS += $(patsubst -I%,-isystem %,$(MPI_CFLAGS)) -DVF_HAVE_MPI
LDLIBS  += $(MPI_LIBS)
endif

ENGINE_SRC   := $(wildcard engine/*.c)
PLATFORM_SRC := $(filter-out platform/plat_null.c,$(wildcard platform/*.c))
TOOL_SRC     := $(wildcard tools/*.c)
TEST_SRC     := $(wildcard tests/test_*.c)
BENCH_SRC    := $(wildcard tests/bench_*.c)
FUZZ_SRC     := $(wildcard tests/fuzz_*.c)
TESTLIB_SRC  := $(filter-out $(TEST_SRC) $(BENCH_SRC) $(FUZZ_SRC),$(wildcard tests/*.c))

LIB_OBJ   := $(patsubst %.c,$(BUILD)/obj/%.o,$(ENGINE_SRC) $(PLATFORM_SRC))
TOOL_OBJ  := $(patsubst %.c,$(BUILD)/obj/%.o,$(TOOL_SRC))
CLI_OBJ   := $(filter-out $(BUILD)/obj/tools/vfly.o,$(TOOL_OBJ))
TESTLIB_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(TESTLIB_SRC))
TESTS     := $(patsubst tests/%.c,$(BUILD)/tests/%,$(TEST_SRC))
BENCHES   := $(patsubst tests/%.c,$(BUILD)/tests/%,$(BENCH_SRC))
EXAMPLES  := $(patsubst tools/examples/%.c,$(BUILD)/examples/%,$(wildcard tools/examples/*.c))

# The test binaries count malloc/calloc/realloc through the linker (tests/testutil.c).
WRAP := -Wl,--wrap=malloc -Wl,--wrap=calloc -Wl,--wrap=realloc -Wl,--wrap=free

.PHONY: all check sanitize bench fuzz lint clean bootstrap tests run-tests format demo
.SUFFIXES:
.DELETE_ON_ERROR:
.SECONDARY:

all: bootstrap-quiet $(BUILD)/vfly $(BUILD)/libvfly.a $(EXAMPLES)

bootstrap:
	@sh tools/bootstrap.sh
bootstrap-quiet:
	@sh tools/bootstrap.sh --quiet
.PHONY: bootstrap-quiet

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@echo "  CC    $<"
	@$(CC) $(ALL_CFLAGS) $(PKG_CFLAGS) -MMD -MP -c $< -o $@

$(BUILD)/libvfly.a: $(LIB_OBJ)
	@mkdir -p $(dir $@)
	@echo "  AR    $@"
	@rm -f $@ && ar rcs $@ $^

$(BUILD)/vfly: $(BUILD)/obj/tools/vfly.o $(CLI_OBJ) $(BUILD)/libvfly.a
	@echo "  LD    $@"
	@$(CC) $(SAN_LD) $(WRAP) -o $@ $(BUILD)/obj/tools/vfly.o $(CLI_OBJ) $(BUILD)/libvfly.a $(PKG_LIBS) $(LDLIBS)

$(BUILD)/examples/%: tools/examples/%.c $(BUILD)/libvfly.a
	@mkdir -p $(dir $@)
	$(CC) $(ALL_CFLAGS) $(PKG_CFLAGS) -o $@ $< $(BUILD)/libvfly.a $(PKG_LIBS) $(LDLIBS) $(SAN_LD)

# Test and bench binaries link the CLI objects too, so commands can be tested in-process.
$(BUILD)/tests/%: $(BUILD)/obj/tests/%.o $(TESTLIB_OBJ) $(CLI_OBJ) $(BUILD)/libvfly.a
	@mkdir -p $(dir $@)
	@echo "  LD    $@"
	@$(CC) $(SAN_LD) $(WRAP) -o $@ $< $(NULL_PLAT_OBJ) $(TESTLIB_OBJ) $(CLI_OBJ) $(BUILD)/libvfly.a $(CHECK_LIBS) $(PKG_LIBS) $(LDLIBS)

# Suites on the null platform (platform/plat_null.c: a clock the suite steps,
# files from memory, no window; not in libvfly.a), linked ahead of the library
# in place of the host's clock, files, threads and window, so their timings
# cannot depend on the host's speed or load.
NULL_PLAT_TESTS := $(BUILD)/tests/test_budget
$(NULL_PLAT_TESTS): $(BUILD)/obj/platform/plat_null.o
$(NULL_PLAT_TESTS): NULL_PLAT_OBJ := $(BUILD)/obj/platform/plat_null.o

tests: $(TESTS) $(BUILD)/vfly $(EXAMPLES)

# Runs every suite, prints each suite's Check summary, then one closing line.
ENGINE_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(ENGINE_SRC))
run-tests: tests
	@sh tools/check_nomalloc.sh $(ENGINE_OBJ)
	@sh tools/run_tests.sh $(BUILD) $(TESTS)

# The builds use every CPU; the suites run one at a time (several of them
# measure threads against each other, and one at a time is what they expect).
JOBS ?= $(shell nproc 2>/dev/null || echo 1)

check: bootstrap-quiet
	@$(MAKE) --no-print-directory -j$(JOBS) tests
	@$(MAKE) --no-print-directory run-tests

ASAN_MAKE = $(MAKE) --no-print-directory BUILD=build/asan SAN=address,undefined OPT=-O1
TSAN_MAKE = $(MAKE) --no-print-directory BUILD=build/tsan SAN=thread OPT=-O1 CC=clang
sanitize: bootstrap-quiet
	@$(ASAN_MAKE) -j$(JOBS) tests
	@$(ASAN_MAKE) run-tests
	@$(TSAN_MAKE) -j$(JOBS) tests
	@VF_TSAN=1 TSAN_OPTIONS="suppressions=$(CURDIR)/tests/tsan.supp $(TSAN_OPTIONS)" \
	    $(TSAN_MAKE) run-tests

# The default flythrough: a window when a display exists and SDL opens it,
# else headless frames to out/demo.y4m and one frame to out/demo.png.
DEMO_FRAMES ?= 240
demo: bootstrap-quiet $(BUILD)/vfly
	@mkdir -p out
	@if [ -n "$$DISPLAY" ] && $(BUILD)/vfly fly --window --frames 1 --size 320x180 >/dev/null 2>&1; then \
	    $(BUILD)/vfly fly --window; \
	else \
	    echo "demo: no display; writing out/demo.y4m and out/demo.png"; \
	    $(BUILD)/vfly fly --frames $(DEMO_FRAMES) --dump out/demo.y4m --png out/demo.png \
	        --stats out/demo.csv; \
	fi

bench: bootstrap-quiet $(BENCHES) $(BUILD)/vfly
	@mkdir -p out/bench
	@for b in $(BENCHES); do echo "== $$b"; $$b || exit 1; done
	@echo "== vfly bench (the report's Tables 2.1-2.3 re-measured; then the models fitted)"
	@$(BUILD)/vfly bench --out out/bench $(VFLY_BENCH_FLAGS)
	@$(BUILD)/vfly model out/bench/bench.csv --plot out/bench > out/bench/model.txt && \
	    echo "models: out/bench/model.txt"

# make install: GNU directory variables; DESTDIR for staged installs. The
# binary finds its assets beside itself (PREFIX/bin/../share/vfly) or in the
# datadir it was built for (cli_find_resource in tools/cli.c).
PREFIX      ?= /usr/local
prefix      ?= $(PREFIX)
exec_prefix ?= $(prefix)
bindir      ?= $(exec_prefix)/bin
libdir      ?= $(exec_prefix)/lib
includedir  ?= $(prefix)/include
datarootdir ?= $(prefix)/share
datadir     ?= $(datarootdir)
INSTALL     ?= install
$(BUILD)/obj/tools/cli.o: ALL_CFLAGS += -DVF_DATADIR='"$(datadir)"'
install: $(BUILD)/vfly $(BUILD)/libvfly.a
	$(INSTALL) -d $(DESTDIR)$(bindir) $(DESTDIR)$(libdir) $(DESTDIR)$(includedir) \
	    $(DESTDIR)$(datadir)/vfly/clouds
	$(INSTALL) -m 755 $(BUILD)/vfly $(DESTDIR)$(bindir)/vfly
	$(INSTALL) -m 644 $(BUILD)/libvfly.a $(DESTDIR)$(libdir)/libvfly.a
	$(INSTALL) -m 644 engine/include/vfly.h $(DESTDIR)$(includedir)/vfly.h
	$(INSTALL) -m 644 $(wildcard assets/*.*) $(DESTDIR)$(datadir)/vfly/
	$(INSTALL) -m 644 $(wildcard assets/clouds/*) $(DESTDIR)$(datadir)/vfly/clouds/
uninstall:
	rm -f $(DESTDIR)$(bindir)/vfly $(DESTDIR)$(libdir)/libvfly.a $(DESTDIR)$(includedir)/vfly.h
	rm -rf $(DESTDIR)$(datadir)/vfly
.PHONY: install uninstall

FUZZ_SECONDS ?= 0
FUZZERS := $(patsubst tests/%.c,build/fuzz/%,$(FUZZ_SRC))
build/fuzz/%: tests/%.c $(ENGINE_SRC) $(PLATFORM_SRC)
	@mkdir -p $(dir $@)
	clang -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -g -O1 \
	    -fsanitize=fuzzer,address,undefined -Iengine -Iengine/include -Iplatform -Itools \
	    $(PKG_CFLAGS) -o $@ $< $(ENGINE_SRC) $(PLATFORM_SRC) $(FUZZ_EXTRA) $(PKG_LIBS) $(LDLIBS)
# the PNG target decodes into rasters through the tools' glue
build/fuzz/fuzz_png: tools/png_raster.c
build/fuzz/fuzz_png: FUZZ_EXTRA := tools/png_raster.c
fuzz: bootstrap-quiet $(FUZZERS)
	@sh tools/run_fuzz.sh $(FUZZ_SECONDS) $(FUZZERS)

# lint also compiles the engine's portable paths: every SIMD block has a
# scalar twin for targets without SSE2 (aarch64), built here with the SSE
# macros undefined, so the twins stay warning-free under -Werror.
lint:
	cppcheck --quiet --error-exitcode=1 --std=c11 --enable=warning,performance,portability \
	    --inline-suppr --suppress=missingIncludeSystem -Iengine -Iengine/include -Iplatform \
	    engine platform tools
	@for f in $(ENGINE_SRC); do \
	    $(CC) $(ALL_CFLAGS) -Iengine -Iengine/include -Iplatform -U__SSE__ -U__SSE2__ \
	        -U__SSE3__ -U__SSSE3__ -U__SSE4_1__ -U__SSE4_2__ -U__AVX__ -U__AVX2__ \
	        -fsyntax-only $$f || exit 1; \
	done; echo "  portable engine paths (no SSE macros): clean"

format:
	clang-format -i engine/*.c engine/*.h engine/include/*.h platform/*.c platform/*.h tools/*.c tools/*.h tests/*.c tests/*.h

clean:
	rm -rf build out

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
