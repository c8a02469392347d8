"""``python -m cosim``: the ``cosim`` command line (:func:`cosim.app.cli.main`)."""

import sys

from cosim.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
