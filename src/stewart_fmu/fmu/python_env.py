"""What a host that is not Python needs to run the FMUs: libpython and where Python's files are.

PythonFMU's binary leaves the Python symbols unresolved and expects the host to have loaded
libpython. The status shim in front of it loads libpython itself (globally, so that C
extensions such as CasADi's find the symbols too) when the host has not, and sets
``PYTHONHOME`` and ``PYTHONPATH`` where the host set none. The defaults are this environment's,
written into the shim when ``make fmus`` builds it; ``stewart-fmu env`` prints them, and
``STEWART_FMU_LIBPYTHON``, ``PYTHONHOME`` and ``PYTHONPATH`` set in the host override them.
"""

from __future__ import annotations

import os
import sys
import sysconfig


def embedding_environment() -> dict[str, str]:
    """``STEWART_FMU_LIBPYTHON``, ``PYTHONHOME`` and ``PYTHONPATH`` for this Python environment.

    ``STEWART_FMU_LIBPYTHON`` is empty where Python was built without a shared libpython.
    """
    library = ""
    if sysconfig.get_config_var("Py_ENABLE_SHARED"):
        candidate = os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME"))
        library = candidate if os.path.exists(candidate) else ""
    paths = sysconfig.get_paths()
    site = list(dict.fromkeys([paths["purelib"], paths["platlib"]]))
    return {
        "STEWART_FMU_LIBPYTHON": library,
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(site),
    }
