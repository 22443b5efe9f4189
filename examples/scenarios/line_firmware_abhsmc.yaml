# The paper's straight line q_r1 = [0.25 t, 0.25 t, pi/4] with ABHSMC (Table 2, the paper's 30 RBF neurons) at the
# firmware's control period for it, 16 ms (62.5 Hz): the run of `abhsmc firmware pil`, whose law runs on the
# simulated ATmega2560 (docs/firmware.md); `abhsmc run` gives the same scenario with the Python law. The
# board writes the torques after the law's forward pass (about 9-10 ms after the tick) and adapts the
# network after; a whole step takes up to 15 ms. At 20 ms (50 Hz) the same delay leaves the path 2.4 mm
# off (the Python law in the same loop too): the sampled law keeps a delay of about 8 ms at 50 Hz.
name: line_firmware_abhsmc
trajectory:
  kind: line
initial_state:
  x_m: -0.2
  y_m: 0.2
  theta_rad: 0.0
controller:
  id: abhsmc
  variant: corrected
  gains:
    n_neurons: 30
plant:
  mode: paper
simulation:
  duration_s: 20.0
  plant_dt_s: 0.001
  control_dt_s: 0.016
  record_every: 1
