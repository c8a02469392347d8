"""``python -m cosim.sweep [--fork-server | cosim sweep's arguments]``: the fork server a
worker starts (:mod:`.isolation`), or the command line."""

import sys

if __name__ == "__main__":
    if len(sys.argv) == 2 and sys.argv[1] == "--fork-server":
        from .isolation import fork_server_main

        sys.exit(fork_server_main())
    from .cli import main

    sys.exit(main(sys.argv[1:]))
