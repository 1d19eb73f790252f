"""The launch room: starting a distributed run on this machine and collecting what it produced.

``launcher`` (routers, the coordinator, the agents), ``children``, ``spawn``,
``agent_process``, ``agent_server`` and ``agent_preload`` (the agent processes and their
fork server), ``outcome`` and ``live`` (the run directory and the live recording),
``in_process`` (the same parts on in-process transports), ``standalone`` (the processes of
a swarm across machines) and ``options``. It imports ``lockstep`` and the rooms below it.
docs/runtime.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).
# Lazy (PEP 562): a name's module is imported on first use, so importing one module of
# the room never imports another's heavy packages.
from typing import TYPE_CHECKING

from zenform.runtime.faces import lazy_face

if TYPE_CHECKING:
    from .agent_process import agent_main as agent_main
    from .agent_process import code_refusal as code_refusal
    from .agent_process import run_agent as run_agent
    from .agent_server import main_left_out as main_left_out
    from .agent_server import prestart as prestart
    from .children import TERMINATE_GRACE as TERMINATE_GRACE
    from .children import AgentProcesses as AgentProcesses
    from .children import reap_processes as reap_processes
    from .in_process import run_in_process as run_in_process
    from .launcher import LOCAL_CLOCK as LOCAL_CLOCK
    from .launcher import QUIET as QUIET
    from .launcher import Sessions as Sessions
    from .launcher import check_agents_per_process as check_agents_per_process
    from .launcher import check_launch as check_launch
    from .launcher import per_process_note as per_process_note
    from .launcher import run_distributed as run_distributed
    from .options import AUTO as AUTO
    from .options import NEW_RUN as NEW_RUN
    from .options import NO_RUN_DIR as NO_RUN_DIR
    from .options import THIS_MACHINE as THIS_MACHINE
    from .options import Credentials as Credentials
    from .options import Hosts as Hosts
    from .options import OptionError as OptionError
    from .options import Output as Output
    from .options import Topology as Topology
    from .options import agents_per_process as agents_per_process
    from .options import auto_per_process as auto_per_process
    from .options import new_run_id as new_run_id
    from .options import usable_cores as usable_cores
    from .outcome import DISTRIBUTED as DISTRIBUTED
    from .outcome import DistributedRun as DistributedRun
    from .outcome import RunFrame as RunFrame
    from .outcome import assemble_run as assemble_run
    from .spawn import NodeSpec as NodeSpec
    from .spawn import ProcessSpec as ProcessSpec
    from .spawn import die_with_parent as die_with_parent
    from .spawn import run_nodes as run_nodes
    from .spawn import shared_endpoints as shared_endpoints
    from .standalone import coordinate as coordinate
    from .standalone import run_coordinator as run_coordinator
    from .standalone import run_router as run_router

_MODULE_OF = {
    "AUTO": "options",
    "AgentProcesses": "children",
    "Credentials": "options",
    "DISTRIBUTED": "outcome",
    "DistributedRun": "outcome",
    "Hosts": "options",
    "LOCAL_CLOCK": "launcher",
    "NEW_RUN": "options",
    "NO_RUN_DIR": "options",
    "NodeSpec": "spawn",
    "OptionError": "options",
    "Output": "options",
    "ProcessSpec": "spawn",
    "QUIET": "launcher",
    "RunFrame": "outcome",
    "Sessions": "launcher",
    "TERMINATE_GRACE": "children",
    "THIS_MACHINE": "options",
    "Topology": "options",
    "agent_main": "agent_process",
    "agents_per_process": "options",
    "assemble_run": "outcome",
    "auto_per_process": "options",
    "check_agents_per_process": "launcher",
    "check_launch": "launcher",
    "code_refusal": "agent_process",
    "coordinate": "standalone",
    "die_with_parent": "spawn",
    "main_left_out": "agent_server",
    "new_run_id": "options",
    "per_process_note": "launcher",
    "prestart": "agent_server",
    "reap_processes": "children",
    "run_agent": "agent_process",
    "run_coordinator": "standalone",
    "run_distributed": "launcher",
    "run_in_process": "in_process",
    "run_nodes": "spawn",
    "run_router": "standalone",
    "shared_endpoints": "spawn",
    "usable_cores": "options",
}
__all__ = [
    "AUTO", "DISTRIBUTED", "LOCAL_CLOCK", "NEW_RUN", "NO_RUN_DIR", "QUIET", "TERMINATE_GRACE", "THIS_MACHINE",
    "AgentProcesses", "Credentials", "DistributedRun", "Hosts", "NodeSpec", "OptionError", "Output", "ProcessSpec",
    "RunFrame", "Sessions", "Topology", "agent_main", "agents_per_process", "assemble_run", "auto_per_process",
    "check_agents_per_process", "check_launch", "code_refusal", "coordinate", "die_with_parent", "main_left_out",
    "new_run_id", "per_process_note", "prestart", "reap_processes", "run_agent", "run_coordinator", "run_distributed",
    "run_in_process", "run_nodes", "run_router", "shared_endpoints", "usable_cores",
]
__getattr__, __dir__ = lazy_face(__name__, _MODULE_OF, __all__)
