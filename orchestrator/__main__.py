"""``python -m orchestrator``: see :mod:`orchestrator.cli`.

The process ends with ``os._exit`` once the command has finished and flushed its output:
pythonfmu 0.7's native layer can leave the heap in a state that glibc rejects during the
interpreter's teardown (an abort *after* all results are written), which would turn a
successful command into a crash (see the README's "Known limits").
"""

import os
import sys

from .cli import main

code = main()
sys.stdout.flush()
sys.stderr.flush()
os._exit(code)
