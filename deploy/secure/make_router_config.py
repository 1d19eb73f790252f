"""Write a mutual-TLS, access-controlled router configuration for zenohd or zenoh.Config.

    python deploy/secure/make_router_config.py CERT_DIR N_AGENTS [--listen tls/0.0.0.0:7447] [--hosts a,b]

writes CERT_DIR/router.json5 and CERT_DIR/{coordinator,agent-<i>,host-<name>}.json5 (client
configs for `--zenoh-config`; set --connect to the router's address). See deploy/README.md,
"Security", and docs/multi-host.md.
"""

import argparse
from pathlib import Path

from zenform.runtime.transport.security import client_config, dumps, router_config

ap = argparse.ArgumentParser()
ap.add_argument("cert_dir", type=Path)
ap.add_argument("n_agents", type=int)
ap.add_argument("--listen", default="tls/0.0.0.0:7447")
ap.add_argument("--connect", default="tls/localhost:7447")
ap.add_argument("--hosts", default="", help="comma-separated `zenform host --name`s (make_certs.sh's HOST_NAMES)")
args = ap.parse_args()
d = args.cert_dir.resolve()
hosts = [h for h in args.hosts.split(",") if h]
(d / "router.json5").write_text(dumps(router_config(args.n_agents, listen=args.listen, ca=str(d / "ca.pem"),
                                                   cert=str(d / "router.pem"), key=str(d / "router.key"),
                                                   hosts=hosts)))
for name in ["coordinator"] + [f"agent-{i}" for i in range(args.n_agents)] + [f"host-{h}" for h in hosts]:
    (d / f"{name}.json5").write_text(dumps(client_config(connect=args.connect, ca=str(d / "ca.pem"),
                                                         cert=str(d / f"{name}.pem"), key=str(d / f"{name}.key"))))
print(f"router.json5 and {args.n_agents + 1 + len(hosts)} client configurations in {d}")
