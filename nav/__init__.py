"""Navigation: the navigator and its parts, and the navigation simulation.

- :mod:`nav.navigator` — the state machine (:class:`~nav.navigator.NavState`, :class:`~nav.navigator.Navigator`),
  with its parts :mod:`nav.faults`, :mod:`nav.surroundings`, :mod:`nav.goals`, :mod:`nav.maneuvers`,
  :mod:`nav.fallback`;
- :mod:`nav.profiles` — the tracking references the controller follows;
- :mod:`nav.follower` — the path follower (a :class:`planner.interfaces.LocalPlanner`);
- :mod:`nav.config` — :class:`~nav.config.NavigatorConfig`, every threshold with its unit;
- :mod:`nav.world` — world files; :mod:`nav.navsim` — the closed loop in simulation, with
  :mod:`nav.simworld` (the true world), :mod:`nav.localization`, :mod:`nav.metrics`, :mod:`nav.mapping`
  (mapping drives); :mod:`nav.figures` — its figure.
"""
