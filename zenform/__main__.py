"""``python -m zenform`` and the ``zenform`` console script.

The script imports only this module, and the CLI inside ``main()``: every agent process
that ``multiprocessing`` spawns re-runs the parent's main script as ``__mp_main__``, and
importing the whole CLI there cost each agent 0.23 s of start-up.
"""


def main() -> None:
    from zenform.cli.main import app

    app(prog_name="zenform")


if __name__ == "__main__":
    main()
