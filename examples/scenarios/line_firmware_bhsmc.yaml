# The paper's straight line q_r1 = [0.25 t, 0.25 t, pi/4] with BHSMC (Table 2) at 10 ms (100 Hz), a period the
# Arduino Mega 2560 keeps with BHSMC: the run of `abhsmc firmware pil` (docs/firmware.md).
name: line_firmware_bhsmc
trajectory:
  kind: line
initial_state:
  x_m: -0.2
  y_m: 0.2
  theta_rad: 0.0
controller:
  id: bhsmc
  variant: corrected
plant:
  mode: paper
simulation:
  duration_s: 20.0
  plant_dt_s: 0.001
  control_dt_s: 0.01
  record_every: 1
