"""System identification: fit a plant file to a rig's recordings through the project's own simulator.

`data` cuts recordings into windows, `model` is the simulator with some plant parameters free, `fit`
is the windowed prediction-error fit (Levenberg-Marquardt through torch autograd) and its
identifiability analysis, `report` writes what came out, `cli` is `rip-sysid`.
"""
