"""The exit codes of every flap_ros process (the ``flap-ros`` command and the node executables).

======  ==============================================================================================
code    meaning
======  ==============================================================================================
0       done
1       a run or a process failed, or nothing readable (a bag, a CFD case)
2       bad arguments or configuration (the message names the option, the file and the key)
3       the simulated insect diverged: the physics stopped with the reason, the bag is closed
130     interrupted (Ctrl-C / SIGINT); what was recorded is closed and readable
======  ==============================================================================================
"""
from __future__ import annotations

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_DIVERGED", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130
