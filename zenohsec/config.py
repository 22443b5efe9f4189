"""Zenoh session configuration shared by the robot process and the service.

Two deployments:

* **peer** (default, tests and the demo): sessions talk directly over explicit TCP endpoints on
  loopback; multicast scouting is off so nothing on the LAN is discovered by accident and runs are
  deterministic. Typically the service listens on :data:`DEFAULT_ENDPOINT` and each robot connects
  to it.
* **client**: every process connects to a ``zenohd`` router (``tls/<host>:7447``); use this when
  robots and service run on different machines.

Security (:class:`ZenohSecurity`, docs/zenoh.md): zenoh's own user/password authentication
(``transport/auth/usrpwd``), TLS (``tls/`` endpoints, ``transport/link/tls``) and access control
(``access_control``). :func:`check_endpoints` refuses any endpoint that is not on loopback unless the
session has credentials and the endpoint is TLS; loopback without credentials stays the zero-config
default. The access-control rules are built by :func:`service_access_control` (a service listening in
peer mode), :func:`robot_access_control` (every robot) and :func:`router_access_control` (a router).

Example
-------
>>> from zenohsec.config import make_config
>>> cfg = make_config("peer", listen=["tcp/127.0.0.1:7447"])          # the service
>>> cfg = make_config("peer", connect=["tcp/127.0.0.1:7447"])         # a robot
"""

from __future__ import annotations

import ipaddress
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
MODES = ("peer", "client")
#: the zenoh user name the service authenticates with unless told otherwise (ABHSMC_ZENOH_USER)
DEFAULT_SERVICE_USER = "abhsmc-service"
#: link protocols whose traffic is encrypted and whose listener is authenticated by a certificate
SECURE_PROTOCOLS = ("tls", "quic")
#: where the settings come from, named in every refusal so the message says how to fix it
ENV_USER = "ABHSMC_ZENOH_USER"
ENV_PASSWORD = "ABHSMC_ZENOH_PASSWORD"
ENV_PASSWORD_FILE = "ABHSMC_ZENOH_PASSWORD_FILE"
ENV_USERS_FILE = "ABHSMC_ZENOH_USERS_FILE"
ENV_TLS_ROOT_CA = "ABHSMC_ZENOH_TLS_ROOT_CA"
ENV_TLS_CERT = "ABHSMC_ZENOH_TLS_CERT"
ENV_TLS_KEY = "ABHSMC_ZENOH_TLS_KEY"
_DOCS = "see docs/zenoh.md"

_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s]+\Z")
#: a zenoh user name: no ':' (the users file separates user and password with it), no blanks
_USER_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}\Z")
#: largest password file accepted [bytes]; anything bigger is the wrong file (a key, a log)
_MAX_SECRET_BYTES = 4096


def validate_endpoint(endpoint: str) -> str:
    """Check the ``<proto>/<address>`` form of a zenoh endpoint, e.g. ``tcp/127.0.0.1:7447``."""
    if not isinstance(endpoint, str) or not _ENDPOINT_RE.match(endpoint):
        raise ValueError(
            f"invalid zenoh endpoint {endpoint!r}: expected '<proto>/<host>:<port>', e.g. 'tcp/127.0.0.1:7447'"
        )
    return endpoint


def parse_endpoints(text: str | Sequence[str] | None) -> list[str]:
    """Endpoints from a comma-separated string (``ABHSMC_ZENOH_CONNECT=tcp/a:7447,tcp/b:7447``) or list."""
    if text is None:
        return []
    items = text.split(",") if isinstance(text, str) else list(text)
    return [validate_endpoint(e.strip()) for e in items if e and e.strip()]


def endpoint_host(endpoint: str) -> str:
    """The host part of ``<proto>/<host>:<port>[?…][#…]`` (IPv6 without brackets)."""
    address = validate_endpoint(endpoint).split("/", 1)[1]
    address = re.split(r"[?#]", address, maxsplit=1)[0]
    if address.startswith("["):
        return address[1:address.find("]")] if "]" in address else address[1:]
    return address.rsplit(":", 1)[0] if ":" in address else address


def is_loopback_endpoint(endpoint: str) -> bool:
    """True if only processes on this host can reach ``endpoint``.

    ``127.0.0.0/8``, ``::1``, ``localhost`` and Unix sockets are local; every other address, a host
    name such as ``zenoh`` or ``router.lan`` and the wildcard ``0.0.0.0`` / ``[::]`` are not.
    """
    if validate_endpoint(endpoint).startswith("unixsock-stream/"):
        return True
    host = endpoint_host(endpoint)
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


# ---------------------------------------------------------------------------------------------- secrets


def read_secret_file(path: str | Path, what: str = "password") -> str:
    """The secret in a file (one line; the trailing newline is not part of it).

    Raises
    ------
    ValueError
        The file is missing, unreadable, empty, larger than 4 KiB or spans several lines.
    """
    p = Path(path).expanduser()
    try:
        with p.open("rb") as f:
            data = f.read(_MAX_SECRET_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"cannot read the zenoh {what} file {p}: {exc.strerror or exc}") from None
    if len(data) > _MAX_SECRET_BYTES:
        raise ValueError(f"zenoh {what} file {p} is larger than {_MAX_SECRET_BYTES} bytes: is it the right file?")
    try:
        text = data.decode("utf-8").rstrip("\r\n")
    except UnicodeDecodeError:
        raise ValueError(f"zenoh {what} file {p} is not UTF-8 text") from None
    if not text.strip():
        raise ValueError(f"zenoh {what} file {p} is empty; put the {what} on its first line")
    if "\n" in text:
        raise ValueError(f"zenoh {what} file {p} has several lines; it must hold the {what} alone")
    if text != text.strip():
        raise ValueError(f"zenoh {what} file {p}: the {what} starts or ends with blanks, which zenoh drops; "
                         "remove them")
    return text


def validate_user(user: str) -> str:
    """A zenoh user name: 1..64 of ``A-Z a-z 0-9 _ . @ -``, starting with a letter or digit."""
    if not isinstance(user, str) or not _USER_RE.match(user):
        raise ValueError(f"invalid zenoh user {user!r}: use 1 to 64 letters, digits, '_', '.', '@' or '-', "
                         "starting with a letter or digit (a robot's user is its robot id)")
    return user


def read_users_file(path: str | Path) -> dict[str, str]:
    """The ``user:password`` lines of a zenoh users file (``transport/auth/usrpwd/dictionary_file``).

    Parsed as zenoh parses it (one entry per line, blank lines skipped, split at the first ``:``,
    both parts trimmed), but stricter: a malformed line, a duplicate user or an invalid user name is
    an error with its line number instead of being skipped or silently overwritten.

    Raises
    ------
    ValueError
        With the file, the line number and what is wrong.
    """
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read the zenoh users file {p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"zenoh users file {p} is not UTF-8 text") from None
    users: dict[str, str] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        user, sep, password = line.partition(":")
        user, password = user.strip(), password.strip()
        where = f"zenoh users file {p} line {number}"
        if not sep or not password:
            raise ValueError(f"{where}: expected 'user:password' (one user per line)")
        try:
            validate_user(user)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if user in users:
            raise ValueError(f"{where}: user {user!r} is listed twice; keep one line per user")
        users[user] = password
    if not users:
        raise ValueError(f"zenoh users file {p} lists no user; add one 'user:password' line per robot and "
                         "one for the service")
    return users


def robot_ids_of_users(users: Sequence[str], service_user: str) -> list[str]:
    """The robots of a users file: every user but the service's; each must be a valid robot id.

    A robot's zenoh user is its robot id: the access-control rules give user ``robot1`` the keys
    ``robots/robot1/**`` and nothing else.
    """
    from protocol.keys import validate_robot_id

    ids = []
    for user in users:
        if user == service_user:
            continue
        try:
            ids.append(validate_robot_id(user))
        except ValueError:
            raise ValueError(f"zenoh user {user!r} is neither the service ({service_user!r}) nor a valid robot id; "
                             "a robot's user is its robot id (letters, digits, '_' or '-')") from None
    return ids


@dataclass(frozen=True)
class ZenohSecurity:
    """Authentication, TLS and access control of one zenoh session (zenoh's own mechanisms).

    Parameters
    ----------
    user, password : str, optional
        The credentials this session presents when it *opens* a connection (``transport/auth/usrpwd``).
        zenoh checks them on the accepting side only: a listener learns who connected, the one that
        connected learns nothing about the listener from them (TLS's certificate does that).
    users_file : str, optional
        ``user:password`` lines of the peers allowed to connect to this session's listeners
        (``dictionary_file``). A session with credentials that listens without one refuses everybody.
    tls_root_ca : str, optional
        CA certificate (PEM) that verifies the certificate of the TLS endpoints this session connects to
        (and, with ``mtls``, the certificates of the peers that connect to it).
    tls_cert, tls_key : str, optional
        Certificate and private key (PEM) this session presents: the listening side's certificate, and
        the client certificate when it connects to an mTLS listener.
    mtls : bool
        Listeners require a client certificate signed by ``tls_root_ca`` (``enable_mtls``).
    access_control : dict, optional
        The session's ``access_control`` section (:func:`service_access_control`, :func:`robot_access_control`).
    """

    user: str | None = None
    password: str | None = field(default=None, repr=False)
    users_file: str | None = None
    tls_root_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    mtls: bool = False
    access_control: dict | None = field(default=None, repr=False)

    @property
    def has_credentials(self) -> bool:
        return self.user is not None and self.password is not None

    def with_access_control(self, access_control: dict | None) -> ZenohSecurity:
        """A copy with another ``access_control`` section."""
        from dataclasses import replace

        return replace(self, access_control=access_control)


def _existing_file(path: str | Path | None, what: str, env: str) -> str | None:
    if path is None or str(path) == "":
        return None
    p = Path(path).expanduser()
    if not p.is_file():
        raise ValueError(f"zenoh {what} {p} does not exist or is not a file; fix {env} ({_DOCS})")
    try:
        with p.open("rb"):
            pass
    except OSError as exc:
        raise ValueError(f"cannot read the zenoh {what} {p}: {exc.strerror or exc}; fix {env}") from None
    return str(p.resolve())


def load_security(
    *,
    user: str | None = None,
    password: str | None = None,
    password_file: str | Path | None = None,
    users_file: str | Path | None = None,
    tls_root_ca: str | Path | None = None,
    tls_cert: str | Path | None = None,
    tls_key: str | Path | None = None,
    mtls: bool = False,
) -> ZenohSecurity | None:
    """Check and gather a session's security settings; None if none is set (the loopback default).

    Every file must exist and be readable; the password comes from ``password`` or from the first line
    of ``password_file`` (never both). The returned object has no access control yet: the caller adds
    the rules of its role (:meth:`ZenohSecurity.with_access_control`).

    Raises
    ------
    ValueError
        Saying which setting is wrong and how to fix it.
    """
    user = user or None
    password = password or None
    if password is not None and password_file:
        raise ValueError(f"the zenoh password is given twice: set {ENV_PASSWORD} or {ENV_PASSWORD_FILE}, not both")
    if password_file:
        password = read_secret_file(password_file)
    if password is not None and user is None:
        raise ValueError(f"a zenoh password is set but no user: set {ENV_USER} as well ({_DOCS})")
    if user is not None:
        validate_user(user)
        if password is None:
            raise ValueError(f"zenoh user {user!r} has no password: set {ENV_PASSWORD_FILE} to a file holding it "
                             f"({_DOCS})")
    users = _existing_file(users_file, "users file", ENV_USERS_FILE)
    if users is not None:
        read_users_file(users)  # refuse a malformed file now rather than at the first connection
    ca = _existing_file(tls_root_ca, "TLS root CA certificate", ENV_TLS_ROOT_CA)
    cert = _existing_file(tls_cert, "TLS certificate", ENV_TLS_CERT)
    key = _existing_file(tls_key, "TLS private key", ENV_TLS_KEY)
    if (cert is None) != (key is None):
        raise ValueError(f"a TLS certificate needs its private key and the other way round: set both {ENV_TLS_CERT} "
                         f"and {ENV_TLS_KEY}")
    if mtls and (cert is None or ca is None):
        raise ValueError(f"mutual TLS needs this session's certificate and key ({ENV_TLS_CERT}, {ENV_TLS_KEY}) and "
                         f"the CA that signed the peers' certificates ({ENV_TLS_ROOT_CA})")
    if user is None and users is None and ca is None and cert is None:
        return None
    return ZenohSecurity(user=user, password=password, users_file=users, tls_root_ca=ca, tls_cert=cert,
                         tls_key=key, mtls=bool(mtls))


# ---------------------------------------------------------------------------------------- access control

#: what a robot sends: its telemetry, plans, scans, status and gains (put), its queryables and replies
_ROBOT_SENDS = ("put", "declare_queryable", "reply")


def _rule(rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict:
    return {"id": rule_id, "flows": [flow], "messages": list(messages), "key_exprs": list(key_exprs),
            "permission": "allow"}


def _robot_rules(robot_id: str, prefix: str) -> list[dict]:
    """Allowed on a transport to robot ``robot_id``, seen from the service or a router."""
    from protocol import keys

    own = keys.robot_prefix(robot_id)
    return [
        _rule(f"{prefix}{robot_id}-sends", "ingress", _ROBOT_SENDS, [own]),
        # only queries on its own keys reach it; the subscriber on robots/** must reach it, or it would
        # not send its samples
        _rule(f"{prefix}{robot_id}-receives-queries", "egress", ["query"], [own]),
        _rule(f"{prefix}{robot_id}-receives-subscribers", "egress", ["declare_subscriber"], [keys.ALL]),
    ]


def _acl(rules: list[dict], subjects: list[dict], policies: list[dict]) -> dict:
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def _robot_policies(robot_ids: Sequence[str], prefix: str) -> tuple[list[dict], list[dict], list[dict]]:
    rules, subjects, policies = [], [], []
    for rid in robot_ids:
        robot_rules = _robot_rules(rid, prefix)
        rules += robot_rules
        subjects.append({"id": f"{prefix}{rid}", "usernames": [rid]})
        policies.append({"id": f"{prefix}{rid}", "rules": [r["id"] for r in robot_rules],
                         "subjects": [f"{prefix}{rid}"]})
    return rules, subjects, policies


def service_access_control(robot_ids: Sequence[str]) -> dict:
    """ACL of the service's session when it listens (peer mode); every other peer is denied everything.

    On the transport of a peer that authenticated as robot ``R`` (its zenoh user is its robot id):

    * ingress: ``put``, ``declare_queryable`` and ``reply`` only under ``robots/R/**``, so a robot can
      neither publish telemetry as another robot, nor answer (or even offer to answer) another robot's
      commands;
    * egress: the service's queries go to ``R`` only on ``robots/R/**``, and its subscriber on
      ``robots/**`` is declared to it.

    Nothing is allowed from a peer that matches no robot (``default_permission: deny``), and no peer may
    send the service a query or declare a subscriber to it.
    """
    from protocol.keys import validate_robot_id

    rules, subjects, policies = _robot_policies([validate_robot_id(r) for r in robot_ids], "robot-")
    if not rules:
        raise ValueError("the service's access control needs at least one robot user in the users file "
                         f"({ENV_USERS_FILE})")
    return _acl(rules, subjects, policies)


def robot_access_control(robot_id: str) -> dict:
    """ACL of a robot's own session: it sends and answers only under ``robots/<id>/**``.

    Whoever is at the other end (the service in peer mode, the router in client mode; a robot with
    credentials accepts no connection):

    * ingress: queries only on ``robots/<id>/cmd/**`` and ``robots/<id>/map``; subscribers on ``robots/**``
      (the service's) are learnt so the robot sends its samples;
    * egress: ``put``, ``declare_queryable`` and ``reply`` only under ``robots/<id>/**``.
    """
    from protocol import keys

    own = keys.robot_prefix(robot_id)
    rules = [
        _rule("commands-in", "ingress", ["query"], [f"{keys.PREFIX}/{robot_id}/cmd/**", keys.map(robot_id)]),
        _rule("subscribers-in", "ingress", ["declare_subscriber"], [keys.ALL]),
        _rule("own-keys-out", "egress", _ROBOT_SENDS, [own]),
    ]
    return _acl(rules, [{"id": "upstream"}],
                [{"id": "upstream", "rules": [r["id"] for r in rules], "subjects": ["upstream"]}])


def router_access_control(robot_ids: Sequence[str], service_user: str = DEFAULT_SERVICE_USER) -> dict:
    """ACL of a ``zenohd`` router between the service and the robots (client mode).

    * the service's user may query ``robots/*/cmd/**`` and ``robots/*/map`` and subscribe to
      ``robots/**``; it receives the robots' samples and replies;
    * robot ``R`` (user ``R``) may put, declare queryables and reply only under ``robots/R/**`` and
      receives only queries on those keys;
    * any other user, and anybody without credentials, gets nothing (``default_permission: deny``;
      without a valid user/password the router does not even open the connection).
    """
    from protocol import keys
    from protocol.keys import validate_robot_id

    validate_user(service_user)
    rules, subjects, policies = _robot_policies([validate_robot_id(r) for r in robot_ids], "robot-")
    service_rules = [
        _rule("service-commands", "ingress", ["query"], [f"{keys.PREFIX}/*/cmd/**", keys.wildcard(keys.MAP)]),
        _rule("service-subscribes", "ingress", ["declare_subscriber"], [keys.ALL]),
        _rule("service-receives", "egress", ["put", "reply", "declare_queryable"], [keys.ALL]),
    ]
    rules += service_rules
    subjects.append({"id": "service", "usernames": [service_user]})
    policies.append({"id": "service", "rules": [r["id"] for r in service_rules], "subjects": ["service"]})
    return _acl(rules, subjects, policies)


def router_config(
    robot_ids: Sequence[str],
    *,
    listen: Sequence[str] = ("tls/0.0.0.0:7447",),
    users_file: str,
    tls_root_ca: str,
    tls_cert: str,
    tls_key: str,
    service_user: str = DEFAULT_SERVICE_USER,
) -> dict[str, Any]:
    """A complete ``zenohd`` configuration: TLS listener, user/password check, :func:`router_access_control`.

    The file paths are those the router sees (in docker-compose.yml: ``/run/secrets/...``).
    """
    listen_l = parse_endpoints(list(listen))
    for endpoint in listen_l:
        if endpoint.split("/", 1)[0] not in SECURE_PROTOCOLS and not is_loopback_endpoint(endpoint):
            raise ValueError(f"router endpoint {endpoint} is not on loopback: use tls/… ({_DOCS})")
    return {
        "mode": "router",
        "listen": {"endpoints": listen_l},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "auth": {"usrpwd": {"dictionary_file": users_file}},
            "link": {"tls": {"root_ca_certificate": tls_root_ca, "listen_certificate": tls_cert,
                             "listen_private_key": tls_key}},
        },
        "access_control": router_access_control(robot_ids, service_user),
    }


# ------------------------------------------------------------------------------------ endpoint checks


def check_endpoints(
    mode: str,
    listen: Sequence[str],
    connect: Sequence[str],
    security: ZenohSecurity | None,
) -> None:
    """Refuse endpoints this session cannot use safely, with the setting that fixes it.

    * an endpoint that is not on loopback (:func:`is_loopback_endpoint`) must be ``tls/`` (or ``quic/``):
      plain TCP there can be read and forged by anybody on the network;
    * connecting to it needs credentials (``ABHSMC_ZENOH_USER`` + ``ABHSMC_ZENOH_PASSWORD_FILE``);
      listening on it needs a users file, so only the listed users get in;
    * a ``tls/`` endpoint needs the CA certificate (connect) or the certificate and key (listen), on
      loopback too;
    * a session with credentials that listens needs a users file (zenoh would refuse every peer).

    Raises
    ------
    ValueError
        The first problem found, in one line.
    """
    sec = security or ZenohSecurity()
    for role, endpoints in (("listen", listen), ("connect", connect)):
        for endpoint in endpoints:
            proto = endpoint.split("/", 1)[0]
            secure = proto in SECURE_PROTOCOLS
            if not is_loopback_endpoint(endpoint):
                where = f"zenoh endpoint {endpoint} ({role}) is not on loopback"
                if not secure:
                    host = endpoint.split("/", 1)[1]
                    files = ENV_TLS_ROOT_CA if role == "connect" else f"{ENV_TLS_CERT} and {ENV_TLS_KEY}"
                    raise ValueError(f"{where}: plain {proto} there can be read and forged by anybody on the "
                                     f"network; use tls/{host} with {files} ({_DOCS})")
                if role == "connect" and not sec.has_credentials:
                    raise ValueError(f"{where} and no zenoh credentials are set: set {ENV_USER} and "
                                     f"{ENV_PASSWORD_FILE} ({_DOCS})")
                if role == "listen" and sec.users_file is None:
                    raise ValueError(f"{where} and no zenoh users file says who may connect: set {ENV_USERS_FILE} "
                                     f"to a file of 'user:password' lines ({_DOCS})")
            if secure and role == "connect" and sec.tls_root_ca is None:
                raise ValueError(f"zenoh endpoint {endpoint} is TLS: set {ENV_TLS_ROOT_CA} to the CA certificate "
                                 f"that signed its certificate ({_DOCS})")
            if secure and role == "listen" and sec.tls_cert is None:
                raise ValueError(f"zenoh endpoint {endpoint} is TLS: set {ENV_TLS_CERT} and {ENV_TLS_KEY} to this "
                                 f"session's certificate and private key ({_DOCS})")
    if mode == "peer" and listen and sec.has_credentials and sec.users_file is None:
        raise ValueError(f"this zenoh session has credentials and listens on {', '.join(listen)} but has no users "
                         f"file, so zenoh would refuse every peer: set {ENV_USERS_FILE}, or do not listen "
                         "(a robot only connects)")


def make_config_dict(
    mode: str = "peer",
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    multicast_scouting: bool = False,
    security: ZenohSecurity | None = None,
) -> dict[str, Any]:
    """The settings :func:`make_config` inserts, as a plain dict (key path -> JSON value).

    With ``security`` the session also gets zenoh's user/password, TLS and access-control settings,
    gossip scouting is off (a peer connects only where it was told to, never to an address another peer
    advertised) and a peer without listen endpoints listens nowhere.
    """
    if mode not in MODES:
        raise ValueError(f"zenoh mode {mode!r} is not supported; use one of {', '.join(MODES)}")
    listen_l = parse_endpoints(listen)
    connect_l = parse_endpoints(connect)
    if mode == "client":
        if not connect_l:
            raise ValueError(
                "zenoh client mode needs at least one router endpoint to connect to, "
                "e.g. connect=['tls/router.lan:7447'] (ABHSMC_ZENOH_CONNECT)"
            )
        if listen_l:
            raise ValueError("zenoh client mode does not listen; remove the listen endpoints or use peer mode")
    elif not listen_l and security is None:
        # never listen on every interface by accident: a loopback port chosen by the OS
        listen_l = ["tcp/127.0.0.1:0"]
    check_endpoints(mode, listen_l, connect_l, security)
    cfg: dict[str, Any] = {
        "mode": mode,
        "connect/endpoints": connect_l,
        "scouting/multicast/enabled": bool(multicast_scouting),
    }
    if mode == "peer":
        cfg["listen/endpoints"] = listen_l
    if security is not None:
        cfg.update(_security_dict(security, listening=bool(listen_l) and mode == "peer"))
    return cfg


def _security_dict(sec: ZenohSecurity, listening: bool) -> dict[str, Any]:
    cfg: dict[str, Any] = {"scouting/gossip/enabled": False}
    if sec.has_credentials:
        cfg["transport/auth/usrpwd/user"] = sec.user
        cfg["transport/auth/usrpwd/password"] = sec.password
    if sec.users_file is not None:
        cfg["transport/auth/usrpwd/dictionary_file"] = sec.users_file
    tls = "transport/link/tls/"
    if sec.tls_root_ca is not None:
        cfg[tls + "root_ca_certificate"] = sec.tls_root_ca
    if sec.tls_cert is not None:
        cfg[tls + "listen_certificate"] = sec.tls_cert
        cfg[tls + "listen_private_key"] = sec.tls_key
        cfg[tls + "connect_certificate"] = sec.tls_cert
        cfg[tls + "connect_private_key"] = sec.tls_key
    # zenoh's TLS client presents its certificate only with enable_mtls; a session that does not listen has
    # its certificate for nothing else
    if sec.mtls or (sec.tls_cert is not None and not listening):
        cfg[tls + "enable_mtls"] = True
    if sec.access_control is not None:
        cfg["access_control"] = sec.access_control
    return cfg


def describe(config: Mapping[str, Any]) -> str:
    """One line saying how a :func:`make_config_dict` session is protected (never the password)."""
    parts = []
    if "transport/auth/usrpwd/user" in config:
        parts.append(f"user {config['transport/auth/usrpwd/user']}")
    if "transport/auth/usrpwd/dictionary_file" in config:
        parts.append("users file")
    if any(k.startswith("transport/link/tls/") for k in config):
        parts.append("TLS" + (" (mutual)" if config.get("transport/link/tls/enable_mtls") else ""))
    if "access_control" in config:
        parts.append(f"access control ({len(config['access_control']['rules'])} rules)")
    return ", ".join(parts) if parts else "no authentication (loopback only)"


def make_config(
    mode: str = "peer",
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    multicast_scouting: bool = False,
    security: ZenohSecurity | None = None,
):
    """Build a :class:`zenoh.Config`.

    Parameters
    ----------
    mode : {"peer", "client"}
        Peer-to-peer over explicit endpoints, or client of a ``zenohd`` router.
    listen : list of str, optional
        Endpoints to listen on (peer mode only), e.g. ``["tcp/127.0.0.1:7447"]``. Default in peer
        mode: ``tcp/127.0.0.1:0`` (an OS-chosen loopback port), never all interfaces; with ``security``:
        none.
    connect : list of str, optional
        Endpoints to connect to; required in client mode (the router).
    multicast_scouting : bool
        Off by default so only the explicit endpoints are used.
    security : ZenohSecurity, optional
        Credentials, TLS files and access control (:func:`load_security`); required for any endpoint
        that is not on loopback (:func:`check_endpoints`).

    Raises
    ------
    ValueError
        For an unknown mode, a malformed endpoint, client mode without a router endpoint, or an
        endpoint refused by :func:`check_endpoints`.
    """
    import zenoh

    conf = zenoh.Config()
    for key, value in make_config_dict(mode, listen, connect, multicast_scouting, security).items():
        conf.insert_json5(key, json.dumps(value))
    return conf
