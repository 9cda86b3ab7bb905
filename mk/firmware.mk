# `make firmware` (not part of `make test`): design the nominal controller, cross-compile both
# variants for a Cortex-M4F with Debian's gcc-arm-none-eabi (installed when missing) and print
# flash and RAM from arm-none-eabi-size. Output: build/firmware (design files + firmware/ objects).
FIRMWARE_OUT := build/firmware
ARM_APT := gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi

.PHONY: firmware
firmware: $(STAMP) $(DAQP_STAMP)
	@command -v arm-none-eabi-gcc >/dev/null || { \
	  echo "installing $(ARM_APT) with apt-get"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(ARM_APT); }
	$(BIN)/cwstab design --out $(FIRMWARE_OUT) --target cortex-m4
