"""Wire formats shared by the two boards and the host: the I2C telemetry frame (``i2c_frame``), whose C
definition is ``abhsmc_i2c_frame.h`` next to this file."""
