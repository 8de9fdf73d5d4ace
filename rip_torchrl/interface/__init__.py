"""The contracts between training, the exported policy and the firmware, each defined once here.

- `observation`: the policy's input, eq. 16 (keys, order, width).
- `messages`: the serial protocol's message table (types, fields, enumerations); `rip_torchrl.hil.protocol`
  builds the Python codec from it and `c_messages` generates the firmware's `rip_messages.h`.
- `manifest`: the export set's `manifest.json` (files and sha256), which the firmware build checks.

This package imports nothing from the rest of `rip_torchrl`: every other layer may depend on it.
"""
