# Firmware build: `make` builds the QEMU and STM32F4 images and checks their flash/RAM budget;
# `make check` runs the core's unit tests on the host and on QEMU.
#
#   PRECISION=f32|q8         which policy source (rip_policy_f32.c / rip_policy_q8.c) to link
#   POLICY_DIR=<dir>         where rip_policy.h and the sources are (default: ../export/reference if it
#                            holds them, else sources generated from a randomly initialised actor)
#   CONFIG="plant=... ..."   Hydra overrides the constants header is generated from (on top of env=sim2real)
#   ARM_ENCODER_SIGN=-1      stm32f4: count the arm encoder the other way (a reversed channel; docs/hardware.md)
#   PENDULUM_ENCODER_SIGN=-1 stm32f4: the same for the pendulum encoder
PYTHON ?= ../.venv/bin/python
# The generators and the configs they read, watched for changes (rip_torchrl.resources passes both for an
# installed package, whose firmware/ is not beside them).
PACKAGE_DIR ?= ../rip_torchrl
CONFIG_DIR ?= ../conf
PRECISION ?= f32
CONFIG ?=
REFERENCE_DIR := ../export/reference
BUILD ?= build
FLASH_BUDGET ?= 32768
RAM_BUDGET ?= 8192

ifeq ($(PRECISION),f32)
else ifeq ($(PRECISION),q8)
else
$(error PRECISION=$(PRECISION): expected f32 or q8)
endif
ARM_ENCODER_SIGN ?= 1
PENDULUM_ENCODER_SIGN ?= 1
ifeq ($(filter 1 -1,$(ARM_ENCODER_SIGN)),)
$(error ARM_ENCODER_SIGN=$(ARM_ENCODER_SIGN): expected 1 or -1)
endif
ifeq ($(filter 1 -1,$(PENDULUM_ENCODER_SIGN)),)
$(error PENDULUM_ENCODER_SIGN=$(PENDULUM_ENCODER_SIGN): expected 1 or -1)
endif
BOARD_FLAGS := -DRIP_ARM_ENCODER_SIGN=$(ARM_ENCODER_SIGN) -DRIP_PENDULUM_ENCODER_SIGN=$(PENDULUM_ENCODER_SIGN)

ifeq ($(origin POLICY_DIR),undefined)
ifneq ($(wildcard $(REFERENCE_DIR)/rip_policy.h),)
POLICY_DIR := $(REFERENCE_DIR)
else
POLICY_DIR := $(BUILD)/random_policy
endif
endif
POLICY_SOURCE := $(POLICY_DIR)/rip_policy_$(PRECISION).c
CONFIG_KEY := $(shell printf '%s' "$(CONFIG)" | cksum | cut -d' ' -f1)
GENERATED := $(BUILD)/generated/$(CONFIG_KEY)
CONSTANTS := $(GENERATED)/rip_constants.h
MESSAGES := $(GENERATED)/rip_messages.h
GENERATED_HEADERS := $(CONSTANTS) $(MESSAGES)

CORE := core/rip_protocol.c core/rip_control.c core/rip_excitation.c core/rip_app.c core/rip_trace.c
INCLUDES := -Icore -I$(GENERATED) -I$(POLICY_DIR)
POLICY_FLAGS := $(if $(filter q8,$(PRECISION)),-DRIP_POLICY_Q8)
# No FMA contraction: the float32 operations then round exactly like torch's, step by step.
COMMON_FLAGS := -std=c11 -Wall -Wextra -O2 -ffp-contract=off -ffunction-sections -fdata-sections $(POLICY_FLAGS)

ARM_CC ?= arm-none-eabi-gcc
ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 $(COMMON_FLAGS) -Iboards/common
ARM_LINK := -nostartfiles -Wl,--gc-sections -Lboards/common
# The policy's fixed-bound loops pay for unrolling (the export issue's footprint report uses the same flags).
POLICY_OPTIMIZATION ?= -O3 -funroll-loops
HOST_CC ?= cc
QEMU ?= qemu-system-arm
QEMU_TEST_FLAGS := -machine mps2-an386 -nographic -monitor none -serial null \
	-semihosting-config enable=on,target=native -icount shift=0

QEMU_DIR := $(BUILD)/qemu-$(PRECISION)
STM32_DIR := $(BUILD)/stm32f4-$(PRECISION)
HOST_DIR := $(BUILD)/host-$(PRECISION)

.PHONY: all qemu stm32f4 host-test qemu-test check harnesses plugin clean FORCE

# Each build directory remembers what it was built from; a different policy or config rebuilds it. The policy
# by its contents, not only its files' times: a policy set copied in with `cp -a` keeps times older than the
# object it replaces.
POLICY_HASH := $(shell cat $(POLICY_SOURCE) $(POLICY_DIR)/rip_policy.h 2>/dev/null | sha256sum | cut -c1-16)
BUILD_KEY := $(abspath $(POLICY_DIR)) $(POLICY_HASH) $(PRECISION) $(CONFIG) $(BOARD_FLAGS)
.PRECIOUS: %/build.key
%/build.key: FORCE
	@mkdir -p $(@D)
	@echo '$(BUILD_KEY)' | cmp -s - $@ || echo '$(BUILD_KEY)' > $@
all: qemu stm32f4

# The size check runs on every build, so `make` always prints flash/RAM and fails while over budget.
qemu: $(QEMU_DIR)/firmware.elf
	@tools/size_budget.sh $< $(FLASH_BUDGET) $(RAM_BUDGET)
stm32f4: $(STM32_DIR)/firmware.elf $(STM32_DIR)/firmware.hex
	@tools/size_budget.sh $< $(FLASH_BUDGET) $(RAM_BUDGET)
harnesses: $(HOST_DIR)/harness $(HOST_DIR)/fuzz $(QEMU_DIR)/harness.elf
plugin: $(BUILD)/insn_count.so
check: host-test qemu-test

# The plant and sensor constants (from the config) and the protocol table (rip_torchrl/interface), together.
$(GENERATED_HEADERS) &: $(PACKAGE_DIR)/hil/constants.py $(wildcard $(PACKAGE_DIR)/interface/*.py) \
		$(wildcard $(CONFIG_DIR)/plant/*.yaml) $(wildcard $(CONFIG_DIR)/env/*.yaml)
	$(PYTHON) -m rip_torchrl.hil.constants --out $(CONSTANTS) --messages-out $(MESSAGES) $(CONFIG)

# Regenerated when rip-export's generator changes, so the sources always match its current format.
$(BUILD)/random_policy/rip_policy.h $(BUILD)/random_policy/rip_policy_f32.c $(BUILD)/random_policy/rip_policy_q8.c &: \
		$(wildcard $(PACKAGE_DIR)/export/*.py) $(PACKAGE_DIR)/hil/policy_sources.py
	$(PYTHON) -m rip_torchrl.hil.policy_sources --out $(BUILD)/random_policy

# The policy files must be the ones the export's manifest.json lists (never a mixed or edited set), exported
# for the period and the volts per unit action of the constants the firmware flies it with.
POLICY_CHECK = $(PYTHON) -m rip_torchrl.interface.manifest $(POLICY_DIR) rip_policy.h $(notdir $(POLICY_SOURCE)) \
	--constants $(CONSTANTS)

%/rip_policy.o: $(POLICY_SOURCE) $(POLICY_DIR)/rip_policy.h $(wildcard $(POLICY_DIR)/manifest.json) $(CONSTANTS) \
		%/build.key
	@mkdir -p $(@D)
	@$(POLICY_CHECK)
	$(ARM_CC) $(ARM_FLAGS) $(POLICY_OPTIMIZATION) -I$(POLICY_DIR) -c -o $@ $<

$(QEMU_DIR)/firmware.elf: $(CORE) boards/qemu/board.c boards/qemu/clock.c boards/qemu/vectors.c boards/common/startup.c $(QEMU_DIR)/rip_policy.o $(GENERATED_HEADERS) $(QEMU_DIR)/build.key $(wildcard core/*.h boards/common/*)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) $(INCLUDES) $(ARM_LINK) -Tboards/qemu/mps2_an386.ld -o $@ \
		$(CORE) boards/qemu/board.c boards/qemu/clock.c boards/qemu/vectors.c boards/common/startup.c \
		$(QEMU_DIR)/rip_policy.o --specs=nano.specs --specs=nosys.specs -lm -Wl,-Map=$(@:.elf=.map)

$(STM32_DIR)/firmware.elf: $(CORE) boards/stm32f4/board.c boards/common/startup.c $(STM32_DIR)/rip_policy.o $(GENERATED_HEADERS) $(STM32_DIR)/build.key $(wildcard core/*.h boards/common/* boards/stm32f4/*.h)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) $(BOARD_FLAGS) $(INCLUDES) $(ARM_LINK) -Tboards/stm32f4/stm32f446re.ld -o $@ \
		$(CORE) boards/stm32f4/board.c boards/common/startup.c $(STM32_DIR)/rip_policy.o \
		--specs=nano.specs --specs=nosys.specs -lm -Wl,-Map=$(@:.elf=.map)

$(STM32_DIR)/firmware.hex: $(STM32_DIR)/firmware.elf
	arm-none-eabi-objcopy -O ihex $< $@

# The QEMU board's clock against SysTick, on its own (no core, no policy).
$(BUILD)/qemu-clock/test_qemu_clock.elf: $(GENERATED_HEADERS) tests/test_qemu_clock.c boards/qemu/clock.c boards/qemu/clock.h boards/qemu/vectors.c boards/common/startup.c tests/semihosting.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) -Icore -I$(GENERATED) -Iboards/qemu $(ARM_LINK) -Tboards/qemu/mps2_an386.ld \
		-Wl,--defsym=STACK_SIZE=0x8000 -Wl,--defsym=HEAP_SIZE=0x20000 -o $@ \
		tests/test_qemu_clock.c boards/qemu/clock.c boards/qemu/vectors.c boards/common/startup.c tests/semihosting.c \
		--specs=rdimon.specs

# Unit-test and harness images: the host board's memory HAL, printf and files through semihosting.
$(QEMU_DIR)/%.elf: tests/%.c $(CORE) boards/host/board.c boards/qemu/vectors.c boards/common/startup.c $(QEMU_DIR)/rip_policy.o $(GENERATED_HEADERS) $(QEMU_DIR)/build.key $(wildcard core/*.h tests/*.h)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) $(INCLUDES) -Iboards/host -Itests $(ARM_LINK) -Tboards/qemu/mps2_an386.ld \
		-Wl,--defsym=STACK_SIZE=0x8000 -Wl,--defsym=HEAP_SIZE=0x20000 -o $@ \
		$< $(CORE) boards/host/board.c boards/qemu/vectors.c boards/common/startup.c tests/semihosting.c \
		$(QEMU_DIR)/rip_policy.o --specs=rdimon.specs -lm

$(HOST_DIR)/%: tests/%.c $(CORE) boards/host/board.c $(POLICY_SOURCE) $(GENERATED_HEADERS) $(HOST_DIR)/build.key $(wildcard core/*.h tests/*.h)
	@mkdir -p $(@D)
	@$(POLICY_CHECK)
	$(HOST_CC) $(COMMON_FLAGS) $(INCLUDES) -Iboards/host -Itests -o $@ $< $(CORE) boards/host/board.c $(POLICY_SOURCE) -lm

host-test: $(HOST_DIR)/test_core
	$(HOST_DIR)/test_core

qemu-test: $(QEMU_DIR)/test_core.elf $(BUILD)/qemu-clock/test_qemu_clock.elf
	$(QEMU) $(QEMU_TEST_FLAGS) -kernel $<
	$(QEMU) $(QEMU_TEST_FLAGS) -kernel $(BUILD)/qemu-clock/test_qemu_clock.elf

# The instruction-counting TCG plugin (host shared object; QEMU's plugin API declared in the source).
$(BUILD)/insn_count.so: tools/insn_count.c
	@mkdir -p $(@D)
	$(HOST_CC) -shared -fPIC -O2 -Wall -Wextra -o $@ $<

clean:
	rm -rf $(BUILD)
