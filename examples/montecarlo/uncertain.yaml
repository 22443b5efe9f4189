# What a 10 kg robot's controller does not know (`abhsmc montecarlo --spec examples/montecarlo/uncertain.yaml`):
# the true mass 8-30 kg (J scaled with it), viscous and Coulomb wheel friction 0-10x the defaults, the wheel
# radius +-5 %, the multisine wheel-torque disturbance at scale 0-2, the default sensor noise and the 5 N m
# torque limit (realistic mode). Every controller runs on the same draws (paired), on three references;
# the paired table compares each with BHSMC. docs/paper-reproduction.md, "What the adaptation buys".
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
  mass_kg: {uniform: [8.0, 30.0]}
  disturbance_scale: {uniform: [0.0, 2.0]}
  dx_m: {uniform: [-0.3, 0.3]}
  dy_m: {uniform: [-0.3, 0.3]}
  dtheta_rad: {uniform: [-0.5236, 0.5236]}
  noise_scale: {value: 1.0}
  viscous_scale: {uniform: [0.0, 10.0]}
  coulomb_scale: {uniform: [0.0, 10.0]}
  wheel_radius_scale: {uniform: [0.95, 1.05]}
success: {tol_m: 0.01, window_s: 10.0}
mass_bins_kg: [8, 12, 18, 24, 30]
paired_baseline: bhsmc
