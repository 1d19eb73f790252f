"""Router security for multi-host runs: mutual TLS and Zenoh access control.

``router_config`` builds a zenohd / ``zenoh.Config`` JSON5 document in which every process
must present a certificate signed by the run's CA (mutual TLS), and access control lets each
agent publish only its own keys (``agent/<i>/...`` and its own liveliness tokens), while the
coordinator may use every key of ``zenform/**``. Subjects are told apart by their
certificate's common name: ``coordinator`` and ``agent-<i>``.
"""

from __future__ import annotations

import json

from zenform.runtime.wire.keys import ROOT

ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def agent_common_name(i: int) -> str:
    return f"agent-{int(i)}"


COORDINATOR_CN = "coordinator"


def host_common_name(name: str) -> str:
    return f"host-{name}"


def host_rules(name: str) -> list[dict]:
    """A ``zenform host`` daemon (``host-<name>``) and the agents it starts (which open their
    sessions with its certificate): its own host-plane keys, and any follower's keys of any
    run, since which followers it runs is decided per run. Not the coordinator's keys
    (``clock/grant``, ``alive/coordinator``) nor another host's: the run secret still
    authenticates every follower's message (``runtime/wire/codec.py``)."""
    return [{"id": f"host-{name}-own", "messages": ["put", "liveliness_token"], "flows": ["ingress"],
             "permission": "allow",
             "key_exprs": [f"{ROOT}/_hosts/{name}/out", f"{ROOT}/_hosts/{name}/alive", f"{ROOT}/*/agent/*/**",
                           f"{ROOT}/*/alive/agent/*", f"{ROOT}/*/alive/control/*", f"{ROOT}/*/ready/agent/*"]},
            # the router's news of subscribers declared after this client's publishers (without
            # it a publisher declared first never learns of them, and its puts stay local)
            {"id": f"host-{name}-learn", "messages": ["declare_subscriber", "declare_liveliness_subscriber"],
             "flows": ["egress"], "permission": "allow", "key_exprs": [f"{ROOT}/**"]}]


def access_control(n_agents: int, hosts=()) -> dict:
    """Zenoh 1.x ``access_control`` section: deny by default, each agent its own keys, each
    host daemon (``hosts``: names) its own (``host_rules``)."""
    rules = [
        {"id": "coordinator-all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"],
         "permission": "allow", "key_exprs": [f"{ROOT}/**"]},
        {"id": "agents-listen", "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                                             "liveliness_query"],
         "flows": ["ingress"], "permission": "allow", "key_exprs": [f"{ROOT}/**"]},
        {"id": "agents-receive", "messages": ["put", "liveliness_token"], "flows": ["egress"],
         "permission": "allow", "key_exprs": [f"{ROOT}/**"]},
    ]
    subjects = [{"id": "coordinator", "cert_common_names": [COORDINATOR_CN]}]
    policies = [{"rules": ["coordinator-all"], "subjects": ["coordinator"]}]
    for i in range(n_agents):
        rules.append({"id": f"agent-{i}-own", "messages": ["put", "liveliness_token"], "flows": ["ingress"],
                      "permission": "allow",
                      "key_exprs": [f"{ROOT}/*/agent/{i}/**", f"{ROOT}/*/alive/agent/{i}",
                                    f"{ROOT}/*/alive/control/{i}", f"{ROOT}/*/ready/agent/{i}"]})
        subjects.append({"id": f"agent-{i}", "cert_common_names": [agent_common_name(i)]})
        policies.append({"rules": [f"agent-{i}-own", "agents-listen", "agents-receive"], "subjects": [f"agent-{i}"]})
    for name in hosts:
        rules += host_rules(name)
        subjects.append({"id": f"host-{name}", "cert_common_names": [host_common_name(name)]})
        policies.append({"rules": [f"host-{name}-own", f"host-{name}-learn", "agents-listen", "agents-receive"],
                         "subjects": [f"host-{name}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_config(n_agents: int, *, listen: str, ca: str, cert: str, key: str, hosts=()) -> dict:
    """A router that requires mutual TLS and enforces ``access_control(n_agents, hosts)``."""
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tls": {"root_ca_certificate": ca, "listen_private_key": key,
                                        "listen_certificate": cert, "enable_mtls": True}}},
        "access_control": access_control(n_agents, hosts),
    }


def client_config(*, connect: str, ca: str, cert: str, key: str) -> dict:
    """A client (coordinator or agent) presenting its own certificate to the router."""
    return {
        "mode": "client",
        "connect": {"endpoints": [connect]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {"root_ca_certificate": ca, "connect_private_key": key,
                                        "connect_certificate": cert, "enable_mtls": True}}},
    }


def dumps(config: dict) -> str:
    """JSON is valid JSON5: what zenohd -c and zenoh.Config.from_file read."""
    return json.dumps(config, indent=2) + "\n"
