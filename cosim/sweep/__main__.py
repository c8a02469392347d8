"""``python -m cosim.sweep --fork-server``: the fork server a worker starts (:mod:`.isolation`).
The command line is ``cosim sweep`` (:mod:`cosim.app.sweep`): the library does not import the
application."""

import sys

if __name__ == "__main__":
    if len(sys.argv) == 2 and sys.argv[1] == "--fork-server":
        from .isolation import fork_server_main

        sys.exit(fork_server_main())
    print(
        "python -m cosim.sweep: only --fork-server (a worker's helper); run a study with "
        "'cosim sweep' (python -m cosim sweep)",
        file=sys.stderr,
    )
    sys.exit(2)
