# The Mega 2560 firmware on avr-gcc + avr-libc (Debian: apt-get install gcc-avr avr-libc binutils-avr).
#   make            build/abhsmc_mega2560.elf and .hex
#   make flash PORT=/dev/ttyACM0      program a board over its USB bootloader with avrdude
MCU ?= atmega2560
F_CPU ?= 16000000UL
NEURONS ?= 30
# extra law options, e.g. LAWFLAGS=-DLAW_FLOAT_DIST (float distances: 720 B less SRAM, 0.7 ms more to the torques)
LAWFLAGS ?=
BUILD ?= build
CC = avr-gcc
OBJCOPY = avr-objcopy
CFLAGS = -std=gnu99 -mmcu=$(MCU) -DF_CPU=$(F_CPU) -O2 -Wall -Wextra \
         -ffunction-sections -fdata-sections -DLAW_FLOAT32 -DLAW_M_CAP=$(NEURONS) $(LAWFLAGS) -I../law -I../common
LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections -lm
SRC = main.c link.c ../law/law.c
ELF = $(BUILD)/abhsmc_mega2560.elf

all: $(ELF) $(BUILD)/abhsmc_mega2560.hex

$(ELF): $(SRC) link.h ../law/law.h ../law/law_layout.h ../law/law_gains.h ../common/abhsmc_i2c_frame.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(SRC) -o $@ $(LDFLAGS)
	avr-size $@

$(BUILD)/abhsmc_mega2560.hex: $(ELF)
	$(OBJCOPY) -O ihex -R .eeprom -R .mmcu $< $@

flash: $(BUILD)/abhsmc_mega2560.hex
	avrdude -p m2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)

.PHONY: all flash clean
