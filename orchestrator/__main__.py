"""``python -m orchestrator``: the command line of the robot application (:mod:`robot_cosim.cli`).

The generic master has no command line of its own; this hands over to the application that
is installed with it. This file is the one place in ``orchestrator/`` that imports another
package of the project. Ctrl-C while its modules are imported ends it as it ends the command:
one line and exit code 130, not a traceback.
"""

import sys

try:
    from robot_cosim.cli import run_and_exit
except KeyboardInterrupt:
    print("error: interrupted", file=sys.stderr)
    sys.exit(130)

run_and_exit()
