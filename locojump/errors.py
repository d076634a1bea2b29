"""User-facing errors: raised for bad input and caught at the command line as one clear line."""


class LocoJumpError(RuntimeError):
    """An error the user can fix (bad argument, missing file, unavailable device)."""


class SequenceError(LocoJumpError, ValueError):
    """A sequence file or entry the reference generator cannot use; its message is one line that names
    the entry (index, type, line in the file) and the field, and says what is allowed.

    Also a ValueError: it was one before it joined LocoJumpError, and callers catch it as such."""


class TrainingInterrupted(Exception):
    """Raised from an env's step once a stop was requested (SIGINT during training): the rollout stops
    between two policy updates, where the weights are consistent and can be saved."""


EXIT_USAGE = 2   # what a command returns after a user error, as argparse does


def print_error(e: BaseException) -> int:
    """Print `e` as the one line `error: <message>` on stderr and return EXIT_USAGE (for a command's main)."""
    import sys

    print(f"error: {' '.join(str(e).split()) or type(e).__name__}", file=sys.stderr)
    return EXIT_USAGE
