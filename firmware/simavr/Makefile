# The simavr runner (Debian: apt-get install simavr libsimavr-dev libsimavrparts1)
BUILD ?= build
CFLAGS = -std=gnu99 -O2 -Wall -Wextra -I/usr/include/simavr
LDLIBS = -lsimavr -lm

all: $(BUILD)/abhsmc_simavr

$(BUILD)/abhsmc_simavr: runner.c ../common/abhsmc_i2c_frame.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) runner.c -o $@ $(LDLIBS)

clean:
	rm -rf $(BUILD)

.PHONY: all clean
