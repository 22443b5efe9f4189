"""The control law on the ATmega2560 (16 MHz, simavr): cycles per step, load, flash and SRAM.

Run: ``PYTHONPATH=. .venv/bin/python bench/bench_firmware.py [--cases 12] [--neurons 10 20 30]``

For each law (BHSMC; ABHSMC and RBFN-SOSMC with 10, 20, 30 neurons; corrected variant, Table 2 gains,
heading_velocity RBF inputs, plus ABHSMC with 30 neurons in the literal variant, paper inputs, with eq. 31 as
printed and no projection (the variant's default) and with the normalised layer and projection, and ABHSMC with
30 neurons and the lumped adaptation, b2 adapted, in the corrected variant) the law is
built twice for the chip, the fast path (``firmware/law/law.c`` as shipped) and the peer: the
straightforward float32 port of the Python kernel (``-DLAW_STRAIGHT``: avr-libc ``expf``, one division per
neuron, a normalisation pass, every centre and width multiplied and clipped every step). Both run the same
cases (``scripts/avr_law.py``: operating states plus a quarter of wide ones that take the gate, the
projection rescaling and the clips) on the simulated chip; the cycle counter of simavr gives the cycles of
each step's two halves as the board runs them, ``law_output`` (the torques) and ``law_update`` (the
network's adaptation, after the torques are out). Printed per row: worst and mean cycles of the whole
step, its worst in µs at 16 MHz, the worst forward pass (tick to torques on the board) in µs, the load
(worst step over the period) at 50 Hz and 100 Hz, the law's flash, SRAM (static data with one law_state plus
the measured stack peak), the worst torque difference from the Python kernel in float64 relative to
max(1, |T|) (on the operating cases; the chip's target is 2e-4), and the peer's worst step over ours.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import avr_law as A  # noqa: E402

DT_S = 0.02  # the firmware's control period (50 Hz)


def row(tmp: Path, runner: Path, cid: str, variant: str, m: int, n_cases: int, seed: int,
        adaptation: str = "paper", layer: str = "auto") -> dict:
    from controller.gains import gains_from_dict
    from controller.model import NominalModel

    nom = NominalModel.of(None)
    values = {} if cid == "bhsmc" else {"n_neurons": m}
    if adaptation == "lumped":
        values.update(adaptation="lumped", gamma_b2=5.0)
    if layer != "auto":  # "normalised": the normalised layer with projection (the corrected variant's)
        values.update(rbf_layer=layer, projection="on" if layer == "normalised" else "off")
    G = gains_from_dict(cid, values).to_array(variant)
    cases = A.make_cases(cid, variant, m, n_cases, seed, lumped=adaptation == "lumped")
    n_wide = round(0.25 * n_cases)
    ref = A.reference_outputs(cid, variant, G, nom.b1, nom.b2, DT_S, cases)
    res = {}
    for name, defines in (("fast", ()), ("straight", ("LAW_STRAIGHT",))):
        r = A.measure(tmp / f"{cid}_{variant}_{m}_{adaptation}_{name}", cid, variant, G, nom.b1, nom.b2, DT_S, cases, defines,
                      runner)
        if any(r.codes):
            raise RuntimeError(f"law_step returned {r.codes} for {cid}")
        T, Tp = r.outputs[n_wide:, :2], ref[n_wide:, :2]
        res[name] = {"max": max(r.cycles), "mean": float(np.mean(r.cycles)), "fwd_max": max(r.output_cycles),
                     "flash": r.flash_bytes,
                     "sram": r.sram_bytes, "stack": r.stack_bytes,
                     "err": float(np.max(np.abs(T - Tp) / np.maximum(1.0, np.abs(Tp)))), "f_cpu": r.f_cpu_hz}
    from controller import kernel_abi as K

    law = cid if adaptation == "paper" else f"{cid} ({adaptation})"
    if cid != "bhsmc" and variant == "literal":
        law += " (eq. 31 printed, no projection)" if G[K.G_RBF_LAYER] == K.RBF_LAYER_PRINTED else " (normalised, projection)"
    return {"law": law, "variant": variant, "neurons": m if cid != "bhsmc" else 0, **res}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=12, help="cases per row (a quarter of them wide)")
    ap.add_argument("--neurons", type=int, nargs="+", default=[10, 20, 30])
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    try:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            runner = A.build_runner(tmp)
            plan = [("bhsmc", "corrected", 0, "paper", "auto")]
            plan += [(c, "corrected", m, "paper", "auto") for c in ("abhsmc", "rbfn_sosmc") for m in args.neurons]
            plan += [("abhsmc", "literal", max(args.neurons), "paper", "auto"),
                     ("abhsmc", "literal", max(args.neurons), "paper", "normalised"),
                     ("abhsmc", "corrected", max(args.neurons), "lumped", "auto")]
            rows = []
            for cid, variant, m, adaptation, layer in plan:
                print(f"  measuring {cid} {variant} {m or '-'} neurons {adaptation} {layer} ...", file=sys.stderr, flush=True)
                rows.append(row(tmp, runner, cid, variant, m, args.cases, args.seed, adaptation, layer))
    except A.ToolchainMissing as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    f = rows[0]["fast"]["f_cpu"]
    print(f"ATmega2560 at {f / 1e6:g} MHz (simavr), avr-gcc -O2, float32; {args.cases} cases per row")
    hdr = ("| law | variant | neurons | cycles max | cycles mean | µs max | forward µs max | load 50 Hz | load 100 Hz | "
           "flash B | "
           "SRAM B (stack) | max dT/max(1,T) | straight µs max | straight/fast |")
    print(hdr)
    print("|" + "|".join("---" for _ in range(hdr.count("|") - 1)) + "|")
    for r in rows:
        a, b = r["fast"], r["straight"]
        us = a["max"] / f * 1e6
        print(f"| {r['law']} | {r['variant']} | {r['neurons'] or '-'} | {a['max']} | {a['mean']:.0f} | {us:.0f} | "
              f"{a['fwd_max'] / f * 1e6:.0f} | "
              f"{us / 20000:.2f} | {us / 10000:.2f} | {a['flash']} | {a['sram']} ({a['stack']}) | {a['err']:.1e} | "
              f"{b['max'] / f * 1e6:.0f} | {b['max'] / a['max']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
