"""Errors that mean "fix what you gave me", and how they are told to the user.

Every stage raises a subclass of :class:`UserError` when an input file, the config, a
checkpoint or a results folder cannot be used. Its message names the file, says what is
wrong with it and what to do. The ``icon`` command and the workflow's jobs
(:func:`icon.stages.joblog.job_log`) report these in one line, without a traceback. A
traceback is kept for everything else: those are bugs and belong in a bug report.

Failures of the machine rather than of the input (a full disk, a read-only or
unwritable results folder) are told the same way, by :func:`user_message`.
"""

from __future__ import annotations

import errno

#: OSError numbers that are about the machine's disks and permissions, not about a bug
_ENVIRONMENT_ERRNOS = {
    errno.ENOSPC: "the disk is full: free space, or point the results at another disk",
    errno.EDQUOT: "the disk quota is exceeded: free space, or point the results elsewhere",
    errno.EROFS: "the file system is read-only: run from a writable folder",
    errno.EACCES: "permission denied: make it readable (inputs) or writable (results) "
                  "for this user",
    errno.EPERM: "operation not permitted: check the folder's owner and permissions",
}


class UserError(ValueError):
    """Something the user gave cannot be used; the message names the file, the problem
    and the fix."""


def user_message(exc: BaseException) -> str | None:
    """The one-line message to show for ``exc``, or None when it is a bug (show the
    traceback).

    :class:`UserError` gives its own message; an OSError about disk space or permissions
    (:data:`_ENVIRONMENT_ERRNOS`) names its file and what to do.
    """
    if isinstance(exc, UserError):
        return str(exc)
    if isinstance(exc, OSError) and exc.errno in _ENVIRONMENT_ERRNOS:
        what = f"{exc.strerror or exc}; {_ENVIRONMENT_ERRNOS[exc.errno]}"
        return f"{exc.filename}: {what}" if exc.filename is not None else (
            f"writing the job's files: {what}")
    return None
