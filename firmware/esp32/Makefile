# The host build of the ESP32 telemetry link (the real board is built by arduino-cli; see docs/esp32.md).
CXX ?= g++
CXXFLAGS ?= -std=c++11 -O2 -Wall -Wextra -Werror -pedantic
OUT ?= build
SRC = abhsmc_esp32/telemetry_link.cpp abhsmc_esp32/map_upload.cpp host/board_host.cpp host/host_main.cpp
INC = -Iabhsmc_esp32 -Ihost -I../common

$(OUT)/abhsmc_esp32_host: $(SRC) abhsmc_esp32/telemetry_link.h abhsmc_esp32/map_upload.h abhsmc_esp32/example_map.h abhsmc_esp32/board.h host/board_host.h ../common/abhsmc_i2c_frame.h
	mkdir -p $(OUT)
	$(CXX) $(CXXFLAGS) $(INC) $(SRC) -o $@ -pthread

clean:
	rm -rf $(OUT)

.PHONY: clean
