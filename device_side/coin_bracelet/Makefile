# Coin-motor bracelet firmware.
#   make host      the core on a POSIX pty (build/host/coin_bracelet), for CI and by hand
#   make test      build and run the core's unit test (build/host/test_core)
#   make avr       the ATmega328P image (build/avr/coin_bracelet.elf/.hex) and its size
#   make simavr    the simavr runner of the image with its UART on a pty (build/sim/coin_simavr)
#   make flash PORT=/dev/ttyUSB0   program an Arduino Uno/Nano through its bootloader (avrdude)
HOST_CC ?= gcc
# EXTRA_CFLAGS: build-time options, e.g. -DCOIN_WATCHDOG_MS=10000 '-DCOIN_SERIAL="CB-0002"' -DCOIN_FAULT_PIN_PD4
EXTRA_CFLAGS ?=
CFLAGS_HOST = -std=c99 -O2 -Wall -Wextra -Werror -pedantic -Isrc $(EXTRA_CFLAGS)
AVR_CC = avr-gcc
AVR_MCU ?= atmega328p
F_CPU ?= 16000000UL
BAUD ?= 115200
AVR_CFLAGS = -std=c99 -Os -Wall -Wextra -Werror -mmcu=$(AVR_MCU) -DF_CPU=$(F_CPU) -DCOIN_BAUD=$(BAUD) \
             -ffunction-sections -fdata-sections -Isrc $(EXTRA_CFLAGS)
AVR_LDFLAGS = -Wl,--gc-sections
PORT ?= /dev/ttyUSB0
# 115200 for an Uno (optiboot), 57600 for an old-bootloader Nano
FLASH_BAUD ?= 115200
PROGRAMMER ?= arduino

CORE = src/coin_core.c src/coin_core.h

.PHONY: all host test avr simavr flash clean
all: host test

host: build/host/coin_bracelet
build/host/coin_bracelet: $(CORE) boards/host/board_host.c
	@mkdir -p $(@D)
	$(HOST_CC) $(CFLAGS_HOST) -o $@ src/coin_core.c boards/host/board_host.c

build/host/test_core: $(CORE) tests/test_core.c
	@mkdir -p $(@D)
	$(HOST_CC) $(CFLAGS_HOST) -o $@ src/coin_core.c tests/test_core.c

test: build/host/test_core
	./build/host/test_core

avr: build/avr/coin_bracelet.hex
build/avr/coin_bracelet.elf: $(CORE) boards/atmega328p/board_avr.c
	@mkdir -p $(@D)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) -o $@ src/coin_core.c boards/atmega328p/board_avr.c
	avr-size --format=avr --mcu=$(AVR_MCU) $@ 2>/dev/null || avr-size $@
build/avr/coin_bracelet.hex: build/avr/coin_bracelet.elf
	avr-objcopy -O ihex -R .eeprom $< $@

simavr: build/sim/coin_simavr
build/sim/coin_simavr: sim/coin_simavr.c
	@mkdir -p $(@D)
	$(HOST_CC) -std=gnu99 -O2 -Wall -Wextra -Werror $(shell pkg-config --cflags simavr simavrparts 2>/dev/null) \
	    -I/usr/include/simavr -I/usr/include/simavr/parts -o $@ sim/coin_simavr.c \
	    $(shell pkg-config --libs simavr simavrparts 2>/dev/null || echo -lsimavr -lsimavrparts) -lpthread -lutil

flash: build/avr/coin_bracelet.hex
	avrdude -p m328p -c $(PROGRAMMER) -P $(PORT) -b $(FLASH_BAUD) -D -U flash:w:$<:i

clean:
	rm -rf build
