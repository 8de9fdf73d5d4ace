# The seed paper's rig (Table I). Table I gives part masses, materials and the
# motor constants, but no lengths: the geometry below is our estimate, each
# assumption stated. docs/model.md shows that the paper's result (swing-up in
# about 2.24 s at 24 V with the arm inside +-pi/3) is physically possible with
# it, by the classical energy + LQR controller of rip_torchrl.control.
name: seed_rip
g: 9.8665                  # the paper's Simscape gravity (m/s^2)
arm:
  # Assumed: 0.15 m from the motor axis to the pendulum pivot (PLA encoder
  # mounting of 90.53 g, ~73 cm^3 of PLA at 1.24 g/cm^3, a 150 x 25 x 20 mm arm).
  length: 0.15
  # About the motor axis, rotor excluded (kg m^2):
  #   encoder mounting (PLA, 90.53 g) as a uniform bar of 0.15 m:  m r^2/3 = 6.790e-4
  #   pendulum encoder (79.57 g) + bearing (4.61 g) + coupling (8.41 g),
  #   point masses at the pivot, 92.59 g * 0.15^2                 = 2.0833e-3
  #   rigid flange coupling (27.60 g) on the axis, 25 mm dia.:
  #   m R^2/2                                                       = 2.16e-6
  inertia: 2.7645e-3
  damping: 0.001           # Table I, viscous friction of the arm bearing (N m s/rad)
  limit: 1.0471976         # pi/3: the paper constrains the arm to [-pi/3, pi/3]
pendulum:
  mass: 0.05138            # Table I, aluminium pendulum
  # Assumed: a 10 mm diameter aluminium rod (2.70 g/cm^3); 51.38 g of it is
  # 0.2423 m long. Pivot at one end.
  length: 0.2423
  com: 0.12115             # middle of the rod
  inertia: 2.5169e-4       # about the centre of mass: m (L^2/12 + d^2/16)
  damping: 0.001           # Table I, viscous damping of the pendulum (N m s/rad)
motor:
  resistance: 6.8357       # Table I (ohm)
  # Table I gives 0.2509 H. That is large for a motor this size (a few mH is
  # usual; it may be a slip for mH) and delays the torque by L/R = 36.7 ms.
  # Kept as published; docs/model.md checks feasibility with it.
  inductance: 0.2509
  torque_constant: 0.0649  # Table I (N m/A)
  back_emf_constant: 0.06494  # Table I (V s/rad)
  rotor_inertia: 0.00013   # Table I, "shaft inertia" (kg m^2)
  max_voltage: 24.0        # the paper drives the motor with -24 V .. 24 V
