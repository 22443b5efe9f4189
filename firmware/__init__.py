"""The robot's boards: C firmware (the laws for the Arduino Mega 2560, its sketch, the ESP32 link) and
the Python side of the wire formats the boards speak (``firmware.common``)."""
