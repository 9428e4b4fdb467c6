"""``python -m orchestrator``: the command line of the robot application (:mod:`robot_cosim.cli`).

The generic master has no command line of its own; this hands over to the application that
is installed with it. This file is the one place in ``orchestrator/`` that imports another
package of the project.
"""

from robot_cosim.cli import run_and_exit

run_and_exit()
