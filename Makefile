# Two commands for a newcomer: `make demo` and `make test`.
# Both build the virtual environment first when it is missing or stale.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench venv clean

venv: $(STAMP)

# Debian packages: Aravis for GigE Vision (with what PyGObject's build needs), iproute2 for the
# private network namespaces the GigE tests run in.
DEBIAN_PACKAGES := gir1.2-aravis-0.8 libgirepository1.0-dev libcairo2-dev pkg-config gcc iproute2

# ur-rtde 1.6.5, the UR client, ships wheels for CPython 3.11 and 3.12 on x86_64 Linux only (of the Pythons
# the project supports): on another, pip would try to build it from source and fail deep in cmake's output.
UR_RTDE_PYTHONS := 3.11 3.12

$(STAMP): pyproject.toml constraints.txt
	@$(PYTHON) -c 'import platform, sys; v = "%d.%d" % sys.version_info[:2]; sys.exit(v not in "$(UR_RTDE_PYTHONS)".split() or platform.machine() != "x86_64")' || \
		{ echo "$(PYTHON) is Python $$($(PYTHON) -c 'import platform; print(platform.python_version(), "on", platform.machine())'):"; \
		  echo "ur-rtde 1.6.5 (the UR client) ships wheels for CPython $(UR_RTDE_PYTHONS) on x86_64 Linux only."; \
		  echo "Run make with one of those, e.g. 'make test PYTHON=python3.11' (Debian 12's python3 is 3.11)."; exit 1; }
	@$(PYTHON) -m venv --help >/dev/null 2>&1 && $(PYTHON) -c "import ensurepip" 2>/dev/null || \
		{ echo "installing python3-venv with apt-get"; apt-get update -q && apt-get install -y -q python3-venv python3-pip; }
	@dpkg -s $(DEBIAN_PACKAGES) >/dev/null 2>&1 || \
		{ echo "installing $(DEBIAN_PACKAGES) with apt-get"; apt-get update -q && apt-get install -y -q $(DEBIAN_PACKAGES); }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -c constraints.txt --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/wicket-cell demo

# Debian's chromium: the operator's page is loaded in it by the tests (tests/page_watch.py; playwright
# drives it, no browser is downloaded). Only `make test` needs it.
TEST_DEBIAN_PACKAGES := chromium

# The layers, the lint and the types first: they take seconds, the suite minutes.
test: $(STAMP)
	@dpkg -s $(TEST_DEBIAN_PACKAGES) >/dev/null 2>&1 || \
		{ echo "installing $(TEST_DEBIAN_PACKAGES) with apt-get"; apt-get update -q && apt-get install -y -q $(TEST_DEBIAN_PACKAGES); }
	$(BIN)/lint-imports
	$(BIN)/ruff check
	$(BIN)/mypy
	$(BIN)/python -m pytest

# Every bench on its documented seeds, rewriting docs/benchmarks.md (an hour or two; not part of the tests).
bench: $(STAMP)
	$(BIN)/wicket-cell bench all

clean:
	rm -rf $(VENV) build *.egg-info
