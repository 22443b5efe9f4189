"""ABHSMC with Table 2's adaptation rates and with 60× them, sinusoid, 25 kg + disturbance, corrected law:
RMS of the sliding surfaces and the largest position error after 10 s (``docs/paper-reproduction.md``,
point 2).  Prints one line per (mode, rate factor)."""

from __future__ import annotations

import numpy as np

import abhsmc


def main() -> None:
    for mode in ("paper", "realistic"):
        for k in (1, 60):
            r = abhsmc.simulate({
                "trajectory": {"kind": "sine"}, "initial_state": {"x_m": 0.8, "y_m": 1.2},
                "controller": {"id": "abhsmc", "variant": "corrected",
                               "gains": {"gamma1": 1.5 * k, "gamma2": 0.25 * k}},
                "plant": {"mode": mode, "true_params": {"mass_kg": 25.0}}, "disturbance": {"enabled": True},
                "simulation": {"duration_s": 20.0, "record_every": 10 if mode == "paper" else 1, "seed": 2023}})
            tr = r.trace()
            late = r.t_s >= 10.0
            e = np.hypot(r.error[:, 0], r.error[:, 1])

            def rms(name, tr=tr, late=late):
                return float(np.sqrt(np.mean(tr[name][late] ** 2)))

            print(f"{mode:9s} gamma x{k:<2d}: after 10 s RMS S2 {rms('S2_mps'):.2e} m/s, S1 {rms('S1_mps'):.2e}, "
                  f"s2 {rms('s2_mps'):.2e}; max position error {1e3 * e[late].max():.2f} mm; "
                  f"settling {r.metrics['settling_time_s']} s")


if __name__ == "__main__":
    main()
