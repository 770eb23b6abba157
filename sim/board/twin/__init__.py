"""A register-level twin of the STM32F405 on the actuator board: the flight image, built
from the user's board file, on a Cortex-M4 instruction-set emulator (unicorn) with the
part's peripherals and the robot's devices modelled (core.py, peripherals.py, devices.py,
machine.py), closing the loop with the simulated robot in lockstep (link.py)."""
