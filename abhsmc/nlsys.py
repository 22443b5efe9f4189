"""The plant, and the closed loop with a static law, as python-control ``NonlinearIOSystem`` objects.

python-control is optional (``pip install abhsmc[research]``); this module imports it only when called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

STATES = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps")
TORQUES = ("torque_right_nm", "torque_left_nm")
REFERENCE = ("x_r_m", "y_r_m", "theta_r_rad", "dx_r_mps", "dy_r_mps", "dtheta_r_radps", "ddx_r_mps2", "ddy_r_mps2",
             "ddtheta_r_radps2")


def _control():
    try:
        import control
    except ImportError:
        raise ImportError("to_nlsys() needs python-control: pip install 'abhsmc[research]' (or pip install control)"
                          ) from None
    return control


def to_nlsys(controller: str | None = None, variant: str = "corrected", gains: Any = None,
             robot_params: Any = None, nominal_params: Any = None, realistic: bool = False, name: str | None = None):
    """The plant (paper eqs. 1-2), or the closed loop with a law, as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    controller : {None, "bhsmc"}
        None: the plant alone, inputs the wheel torques ``[T1, T2]`` [N m], outputs the state.  ``"bhsmc"``:
        the closed loop with the BHSMC law (static: no adaptive or integrator state, so the loop is the
        continuous-time system ``x' = f(x, law(x, r))``), inputs the reference
        ``[q_r, q_r', q_r'']`` (9), outputs the state.  The adaptive laws (ABHSMC, RBFN-SOSMC) carry state
        that the compiled law integrates by Euler steps at its control period; they are refused here
        (simulate them with :func:`abhsmc.simulate`).
    variant : {"corrected", "literal"}
        Law variant (closed loop only).
    gains : dict or gains model, optional
        Gains of the law (Table 2 by default).
    robot_params : sim.dynamics.RobotParams, optional
        The true plant (Table 1 by default).
    nominal_params : sim.dynamics.RobotParams, optional
        The robot the law is designed for (default: ``robot_params``).
    realistic : bool
        Add the viscous and Coulomb wheel friction of the realistic mode (not its torque limit).
    name : str, optional
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        States ``x_m, y_m, theta_rad, v_mps, omega_radps``; ``control.linearize``, ``input_output_response``,
        ``step_info`` of its responses etc. apply.
    """
    ct = _control()
    from sim.dynamics import RobotParams, dynamics

    p = robot_params if robot_params is not None else RobotParams()
    if controller is None:
        def upd(t, x, u, params):
            return dynamics(t, x, u, p, realistic)

        return ct.nlsys(upd, lambda t, x, u, params: x, inputs=list(TORQUES), outputs=list(STATES),
                        states=list(STATES), name=name or "abhsmc_plant")
    if controller != "bhsmc":
        raise ValueError(f"to_nlsys(controller={controller!r}): only the static law 'bhsmc' closes a "
                         "continuous-time loop; the adaptive laws (abhsmc, rbfn_sosmc) integrate their state at the "
                         "control period, simulate them with abhsmc.simulate (or use controller=None for the plant)")
    from controller import make_controller

    law = make_controller("bhsmc", gains, variant, nominal_params if nominal_params is not None else p, 1e-3)

    def upd_cl(t, x, r, params):
        T = law.step(np.asarray(x, dtype=float), np.asarray(r, dtype=float), 1e-3)
        return dynamics(t, x, T, p, realistic)

    return ct.nlsys(upd_cl, lambda t, x, r, params: x, inputs=list(REFERENCE), outputs=list(STATES),
                    states=list(STATES), name=name or f"abhsmc_closed_loop_bhsmc_{variant}")
