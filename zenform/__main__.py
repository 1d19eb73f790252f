"""``python -m zenform`` and the ``zenform`` console script.

The script imports only this module, and the CLI inside ``main()``: every agent process that
``multiprocessing`` spawns runs the parent's main script again as ``__mp_main__``, and there
it needs none of the CLI (docs/performance.md, "The command's own start and exit").
"""


def main() -> None:
    import atexit
    import gc

    from zenform.cli.main import app

    # registered first, so run last at exit: the interpreter's final collection then skips the
    # objects numpy, numba and the CLI leave (docs/performance.md, "The command's own start and exit")
    atexit.register(gc.freeze)
    app(prog_name="zenform")


if __name__ == "__main__":
    main()
