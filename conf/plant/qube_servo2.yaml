# Quanser QUBE-Servo 2 with the rotary pendulum module, from Quanser's public
# parameters (QUBE-Servo 2 User Manual, "System parameters" table, and the
# rotary pendulum courseware parameter script qube2_rotpen_param.m).
# Quanser's model takes the rotary arm's inertia as Mr Lr^2/12 and the pivot
# at Lr from the motor axis; we keep that published model.
name: qube_servo2
g: 9.81                    # Quanser's courseware value (m/s^2)
arm:
  length: 0.085            # Lr, rotary arm length (User Manual)
  # Mr Lr^2/12 with Mr = 0.095 kg, plus the load hub's Jh = 0.6e-6 kg m^2
  # (User Manual); the rotor's Jm is motor.rotor_inertia.
  inertia: 5.7799e-5
  # Quanser's parameter script uses Dr = 0.0015; identifications published
  # for individual units range 3e-4 .. 1.5e-3. We take 1e-3.
  damping: 0.001
  # The MathWorks QUBE swing-up example bounds the arm to +-5pi/8.
  limit: 1.9634954
pendulum:
  mass: 0.024              # mp (User Manual)
  length: 0.129            # Lp (User Manual)
  com: 0.0645              # Lp/2, uniform rod pivoted at one end
  inertia: 3.3282e-5       # mp Lp^2/12 about the centre of mass
  # Quanser's parameter script uses Dp = 0.0005, hardware configs of the
  # quanser-openai-driver use 5e-5; we take 5e-5.
  damping: 0.00005
motor:
  resistance: 8.4          # Rm, terminal resistance (User Manual)
  inductance: 0.00116      # Lm = 1.16 mH (User Manual); L/R = 0.14 ms
  torque_constant: 0.042   # kt (User Manual)
  back_emf_constant: 0.042 # km (User Manual)
  rotor_inertia: 4.0e-6    # Jm (User Manual)
  # The QUBE-Servo 2 amplifier; several Quanser labs saturate at +-10 V.
  max_voltage: 12.0
