"""Every use of libcosimpy beyond its documented API, in one place, each saying why.

libcosimpy 0.0.6 is pinned (pyproject.toml); a new libcosimpy version is checked here first:
`tests/test_hosts.py` runs `hosts.run_libcosim`, which uses every function below, on the
system file and on a broken one.
"""
from __future__ import annotations


def last_error_message() -> str:
    """libcosim's message for the last call that failed (libcosimc's cosim_last_error_message).

    libcosimpy 0.0.6 has no public way to it: `CosimExecution.step` returns only False, and
    `from_ssp_file` only asserts. Its own modules read it through the private
    `libcosimpy._internal.get_last_error_message`, which this calls. Imported here, when
    called, so that this module loads without libcosimpy.
    """
    from libcosimpy._internal import get_last_error_message
    return get_last_error_message()
