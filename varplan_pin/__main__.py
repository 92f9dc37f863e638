"""``python -m varplan_pin``: the ``varplan`` command line."""

from varplan_pin.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
