"""``python -m mpcfolio ...``: the mpcfolio command line, in this interpreter (it is also how
the package starts its trial workers)."""

import sys

from . import _mpcfolio


def main() -> int:
    return _mpcfolio.main(["mpcfolio", *sys.argv[1:]])


if __name__ == "__main__":
    sys.exit(main())
