# The paper's sinusoid q_r2 with ABHSMC (Table 2, 10 RBF neurons) at the
# Arduino Mega 2560's control period of 20 ms (50 Hz): the run of `abhsmc firmware pil`, whose law runs on
# the simulated ATmega2560 (docs/firmware.md); `abhsmc run` gives the same scenario with the Python law.
# The paper's 30 neurons put the torques 11-13 ms after each tick, a delay the 50 Hz loop does not keep
# (docs/firmware.md, "In the loop"); 10 neurons take 6-7 ms.
name: sine_firmware_abhsmc
trajectory:
  kind: sine
initial_state:
  x_m: 0.8
  y_m: 1.2
  theta_rad: 0.0
controller:
  id: abhsmc
  variant: corrected
  gains:
    n_neurons: 10
plant:
  mode: paper
simulation:
  duration_s: 20.0
  plant_dt_s: 0.001
  control_dt_s: 0.02
  record_every: 1
