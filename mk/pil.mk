# Processor-in-the-loop (docs/pil.md). `make pil` is `cwstab design --out build/pil --target cortex-m4`:
# the nominal design's controller cross-compiled for a Cortex-M4F (-Os, hard float), run in QEMU's
# mps2-an386 in closed loop with the Python plant on step_15lb, step_30lb and step_15lb_faults (NaN
# burst + 1e30 spike), both builds (float32); prints the equivalence to the Python controller and the
# per-step instruction counts (exit 1 beyond 1e-3 tau_max), and writes build/pil/embedded.json,
# build/pil/pil/pil.json and design.md. `make test` runs the same check (tests/test_pil.py) after PIL_TOOLS.
#
# PIL_TOOLS installs the Debian packages when they are missing (as `make firmware` does; needs root
# and apt-get). Without them and without apt it says so in one line and the PIL tests fail with the
# same message: never a silent pass.
PIL_OUT := build/pil
PIL_APT := qemu-system-arm gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi
PIL_TOOLS := build/.pil-tools
TEST_PREREQS += $(PIL_TOOLS)

.PHONY: pil pil-tools
pil-tools: $(PIL_TOOLS)

$(PIL_TOOLS):
	@mkdir -p build
	@if command -v qemu-system-arm >/dev/null && command -v arm-none-eabi-gcc >/dev/null \
	    && [ -f /usr/lib/arm-none-eabi/newlib/libc.a -o -d /usr/lib/arm-none-eabi/newlib ]; then \
	  touch $@; \
	elif command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
	  echo "installing $(PIL_APT) with apt-get (PIL and firmware tests)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(PIL_APT) && touch $@; \
	else \
	  echo "cwstab: warning: qemu-system-arm / gcc-arm-none-eabi missing and apt-get unavailable (or not root):" \
	       "install $(PIL_APT); tests/test_pil.py will fail"; \
	fi

pil: $(STAMP) $(DAQP_STAMP) $(PIL_TOOLS)
	@command -v qemu-system-arm >/dev/null || { echo "cwstab: error: qemu-system-arm not found: install $(PIL_APT)" >&2; exit 2; }
	$(BIN)/cwstab design --out $(PIL_OUT) --target cortex-m4
