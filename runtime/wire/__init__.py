"""The wire room: what goes on the wire of a distributed run, as bytes and rules.

Messages and their tags (``codec``), every key expression (``keys``), the lock-step
protocol's pure rules and timeouts (``protocol``) and the run secret (``secret``). It
imports only ``runtime/errors.py`` and ``zenform.agents``; every other room may import it.
docs/architecture.md.
"""

# The face: written by .ci/faces.py (python .ci/faces.py --write).

from .codec import MAC_SIZE as MAC_SIZE
from .codec import SCHEMA_VERSION as SCHEMA_VERSION
from .codec import Ack as Ack
from .codec import Codec as Codec
from .codec import Fault as Fault
from .codec import Grant as Grant
from .codec import Rejected as Rejected
from .codec import Result as Result
from .codec import State as State
from .codec import Stop as Stop
from .codec import encode_body as encode_body
from .keys import ROOT as ROOT
from .keys import Keys as Keys
from .keys import check_run_id as check_run_id
from .protocol import DEFAULT_SYNC as DEFAULT_SYNC
from .protocol import PROGRESS_EVERY as PROGRESS_EVERY
from .protocol import STOP_POLL_EVERY as STOP_POLL_EVERY
from .protocol import check_sync as check_sync
from .secret import new_secret as new_secret
from .secret import write_secret_file as write_secret_file
