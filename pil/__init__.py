"""Processor in the loop: the firmware of the Arduino Mega 2560 on a simulated ATmega2560 with our plant.

* :mod:`pil.build`: building the firmware and the simavr runner, with the toolchain checks;
* :mod:`pil.chip`: a driver of the simavr runner (``firmware/simavr/runner.c``): the simulated board;
* :mod:`pil.loop`: a scenario with the plant in Python (:mod:`sim`) and the law on the simulated chip.

The serial frames are those of :mod:`firmware.link`.
"""
