"""``python -m mpcfolio ...``: the mpcfolio command line, in this interpreter (it is also how
the package starts its trial workers)."""

import signal
import sys

from . import _mpcfolio


def main() -> int:
    # Ctrl-C ends the command as it ends the binary (Python's handler would only set a flag
    # that the command never reads). A worker ends with its parent in any case.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    return _mpcfolio.main(["mpcfolio", *sys.argv[1:]])


if __name__ == "__main__":
    sys.exit(main())
