"""Firmware side of the project: the constants header generator, the serial protocol and its pyserial client,
QEMU boot, the hardware-in-the-loop loop (`rip-hil`), flashing (`rip-flash`) and telemetry (`rip-monitor`)."""
