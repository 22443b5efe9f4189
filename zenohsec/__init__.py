"""Zenoh session configuration and security for the robot process and the service.

* :mod:`zenohsec.config` — ``make_config(mode="peer"|"client", listen=[...], connect=[...])`` and the
  dictionary it is built from (:func:`~zenohsec.config.make_config_dict`), endpoint checks, users and
  passwords (:class:`~zenohsec.config.ZenohSecurity`, :func:`~zenohsec.config.load_security`), TLS and
  the access-control rules of the service, a robot and a router.

It sits beside the wire contract (:mod:`protocol`, keys and messages), which it reads for the key
expressions the access-control rules name; see docs/zenoh.md.
"""
