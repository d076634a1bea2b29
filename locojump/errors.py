"""User-facing errors: raised for bad input and caught at the command line as one clear line."""


class LocoJumpError(RuntimeError):
    """An error the user can fix (bad argument, missing file, unavailable device)."""
