# The nominal robot (`abhsmc montecarlo --spec examples/montecarlo/nominal_realistic.yaml`): the robot the
# controllers are designed for (10 kg, default friction, nominal wheel radius) in realistic mode, with the
# default disturbance, sensor noise and 5 N m limit; only the start offset and the noise realisation are
# drawn. The companion of uncertain.yaml: what the lumped adaptation costs where there is little to learn.
runs: 200
seed: 19
duration_s: 20.0
mode: realistic
variant: corrected
controllers:
  - bhsmc
  - {id: abhsmc, label: abhsmc_paper}
  - {id: abhsmc, gains: {adaptation: lumped}, label: abhsmc_lumped}
  - {id: abhsmc, gains: {adaptation: lumped, gamma_b2: 2.0}, label: abhsmc_lumped_b2}
  - rbfn_sosmc
trajectories: [line, sine, lemniscate]
distributions:
  mass_kg: {value: 10.0}
  disturbance_scale: {value: 1.0}
  dx_m: {uniform: [-0.3, 0.3]}
  dy_m: {uniform: [-0.3, 0.3]}
  dtheta_rad: {uniform: [-0.5236, 0.5236]}
success: {tol_m: 0.01, window_s: 10.0}
mass_bins_kg: [8, 12]
paired_baseline: bhsmc
