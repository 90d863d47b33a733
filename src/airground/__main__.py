"""The `airground` command (and `python -m airground`): the command line of airground.cli, imported inside a
guard. Importing it loads numpy, scipy and numba, about a second. Ctrl-C (or SIGTERM) in that second is
noted rather than raised into the imports, and once they are done the command ends as it does later: one
line and exit code 130, nothing written, no traceback."""

import signal
import sys

INTERRUPTED = 130  # the command line's exit code for Ctrl-C (airground.cli.main)


def main(argv=None) -> int:
    asked = []
    signals = (signal.SIGINT, signal.SIGTERM)
    try:
        previous = [signal.signal(s, lambda signum, frame: asked.append(signum)) for s in signals]
    except ValueError:  # not the main thread: no handlers of ours
        previous = []
    try:
        from .cli import main as command
    finally:
        for s, handler in zip(signals, previous):
            signal.signal(s, handler)
    try:
        if asked:
            raise KeyboardInterrupt
        return command(argv)
    except KeyboardInterrupt:  # during the imports, or in the moment before the command's own guard
        print("airground: interrupted.", file=sys.stderr)
        return INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
